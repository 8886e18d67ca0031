"""The VAE latents of the training windows: encoded once into a safetensors cache, or at each step.

Frames whose size the model cannot take (the paper's 180x320 views are no multiple of 16)
are resized first to the size generation takes them at (:meth:`CosmosBackbone._check_size`
with ``resize``, the same bilinear resize), real video and render alike, so the model trains
at the size it generates at.

A window's latent is not a slice of its episode's latent: the Wan VAE encodes the first frame
it is given on its own and each later group of 4 frames through causal temporal convolutions
that carry the frames before it, so the same frames encode differently at a window's start
than inside the episode, wherever the window starts. The cache therefore holds the latent of
every window a step can draw, one per (episode, start): the starts are the multiples of
``window_stride`` that leave a whole window (an episode shorter than the window has the one
start 0, padded with its last frame as the backbone pads), and encoding a window once gives
what encoding it at every step gives, so the losses do not change.

Each episode's latents (real video and, for an anchored model, render) are one safetensors
file under ``train.output/latents/``, named by a fingerprint of the VAE, the window, the
stride, the model size and the episode's frames, so another VAE or other frames never read
it; a step opens it with ``safe_open`` and reads only the rows it draws. The cache is built
episode by episode (its frames read, its windows encoded, its frames let go), so host memory
holds one episode's pixels at a time. With several processes each encodes its share of the
episodes (every ``num_processes``-th), so no file has two writers; the file names are then
summed across the processes (a collective, which no process leaves before every file is in
place), so every process reads every file only once it is whole. A file that cannot be read
is encoded again.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np
import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file

from anchordream import atomic
from anchordream.errors import AnchorDreamError
from anchordream.generation import pad_frames
from anchordream.stages.training_data import EpisodeSummary, TrainingEpisode

from ..backbone import _resized

#: hex digits of an episode's fingerprint in its cache file's name
KEY_LENGTH = 32


def summaries(episodes) -> list[EpisodeSummary]:
    """What sampling needs of each episode, without its frames (read from a list's frames)."""
    if hasattr(episodes, "summaries"):
        return list(episodes.summaries)
    return [EpisodeSummary(e.id, len(e.real), e.features, e.prompt, e.fps) for e in episodes]


def read_episodes(episodes, indices: Sequence[int]) -> Iterator[TrainingEpisode]:
    """The episodes at ``indices``: read as reached from :class:`TrainingPairs`, or a list's own."""
    if hasattr(episodes, "read"):
        return episodes.read(indices)
    return (episodes[i] for i in indices)


def window_starts(length: int, window: int, stride: int) -> range:
    """The starts a step may draw in an episode of ``length`` frames."""
    return range(0, max(1, length - window + 1), stride)


class WindowEncoder:
    """An episode's frames at the model's size and its windows' normalised latents."""

    def __init__(self, backbone, window: int, anchored: bool):
        self.backbone, self.window, self.anchored = backbone, window, anchored

    def model_shape(self, episode: TrainingEpisode, summary: EpisodeSummary) -> tuple[int, int]:
        """The size the model takes the episode's frames at (generation's); what it cannot take, an error."""
        if len(episode.real) != summary.length or episode.render.shape != episode.real.shape:
            raise AnchorDreamError(
                f"episode {episode.id}: {len(episode.real)} real frames of {episode.real.shape[1:3]}, render "
                f"{episode.render.shape[:3]}, trajectory {summary.length} steps; they must agree")
        return self.backbone._check_size(episode.real.shape[1:3], self.window, resize=True)

    def model_frames(self, episode: TrainingEpisode, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray | None]:
        """The episode's real frames and render (None unanchored) resized to ``shape`` as generation resizes."""
        return _resized(episode.real, shape), _resized(episode.render, shape) if self.anchored else None

    @torch.no_grad()
    def encode(self, frames: np.ndarray, start: int) -> torch.Tensor:
        """(1, C, f, h, w) normalised latent of the window at ``start`` (padded with the last frame)."""
        video = self.backbone._to_video(pad_frames(frames[start:], self.window))
        return self.backbone.pipe.encode_render(video).cpu()


class EncodedWindows:
    """The episodes' frames (at the model's size) kept in memory and each drawn window encoded when drawn."""

    def __init__(self, backbone, episodes, window: int, anchored: bool):
        self.encoder = WindowEncoder(backbone, window, anchored)
        infos = summaries(episodes)
        self.frames = [self.encoder.model_frames(e, self.encoder.model_shape(e, s)) for e, s in zip(episodes, infos)]

    def latents(self, index: int, start: int) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(1, C, f, h, w) normalised latents of the window's real video and render (None unanchored)."""
        real, render = self.frames[index]
        return self.encoder.encode(real, start), None if render is None else self.encoder.encode(render, start)


class CachedWindows:
    """Every drawable window encoded once into ``folder``; a step reads only the rows it draws."""

    def __init__(self, folder: Path, backbone, episodes, window: int, stride: int, anchored: bool,
                 accelerator=None):
        encoder = WindowEncoder(backbone, window, anchored)
        infos = summaries(episodes)
        vae = vae_fingerprint(backbone.pipe.vae)
        rank, processes = (0, 1) if accelerator is None else (accelerator.process_index, accelerator.num_processes)
        self.stride = stride
        names = torch.zeros(len(infos), KEY_LENGTH, dtype=torch.int32)
        own = range(rank, len(infos), processes)
        reading = read_episodes(episodes, own)
        for index in own:
            episode = next(reading)
            shape = encoder.model_shape(episode, infos[index])
            key = _episode_key(vae, episode, shape, window, stride, anchored)[:KEY_LENGTH]
            starts = window_starts(infos[index].length, window, stride)
            path = folder / f"{key}.safetensors"
            if not _complete(path, len(starts), anchored):
                _write(path, encoder, *encoder.model_frames(episode, shape), starts, infos[index].id)
            del episode
            names[index] = torch.tensor([ord(c) for c in key], dtype=torch.int32)
        reading.close()   # the renderer with it
        if processes > 1:
            names = accelerator.reduce(names.to(accelerator.device), reduction="sum").cpu()
        self.paths = [folder / f"{''.join(map(chr, row.tolist()))}.safetensors" for row in names]
        shapes = {}
        for info, path in zip(infos, self.paths):
            with safe_open(str(path), framework="pt") as f:
                shapes.setdefault(tuple(f.get_slice("real").get_shape()[1:]), info.id)
        if len(shapes) > 1:
            (a, first), (b, second) = list(shapes.items())[:2]
            raise AnchorDreamError(f"episodes {first} and {second} have latents of other sizes ({a} and {b}): "
                                   "their videos differ in size; record (or resize) every episode alike")

    def latents(self, index: int, start: int) -> tuple[torch.Tensor, torch.Tensor | None]:
        row = start // self.stride
        with safe_open(str(self.paths[index]), framework="pt") as f:
            real = f.get_slice("real")[row:row + 1]
            render = f.get_slice("render")[row:row + 1] if "render" in f.keys() else None  # noqa: SIM118 (a handle, no `in`)
        return real, render


def vae_fingerprint(vae) -> str:
    """sha256 of the VAE's config, tiling and the leading values of every weight.

    The config's private entries (diffusers' ``_name_or_path``, ``_diffusers_version``, ...) are
    left out: the same autoencoder copied into another model folder (every model a full training
    writes carries its own copy) encodes the same latents, and its cache stays valid."""
    public = {k: v for k, v in dict(vae.config).items() if not k.startswith("_")}
    digest = hashlib.sha256(json.dumps(public, sort_keys=True, default=str).encode())
    digest.update(str(getattr(vae, "use_tiling", False)).encode())
    for name, weight in vae.state_dict().items():
        digest.update(name.encode())
        digest.update(weight.detach().flatten()[:4096].float().cpu().numpy().tobytes())
    return digest.hexdigest()


def _episode_key(vae: str, episode: TrainingEpisode, model_shape: tuple[int, int], window: int, stride: int,
                 anchored: bool) -> str:
    digest = hashlib.sha256(f"{vae}\0{window}\0{stride}\0{anchored}\0{episode.real.shape}\0{tuple(model_shape)}"
                            .encode())
    digest.update(np.ascontiguousarray(episode.real).tobytes())
    if anchored:
        digest.update(np.ascontiguousarray(episode.render).tobytes())
    return digest.hexdigest()


def _complete(path: Path, rows: int, anchored: bool) -> bool:
    try:
        with safe_open(str(path), framework="pt") as f:
            names = {"real", "render"} if anchored else {"real"}
            return names <= set(f.keys()) and all(f.get_slice(n).get_shape()[0] == rows for n in names)
    except (SafetensorError, OSError):
        return False


def _write(path: Path, encoder: WindowEncoder, real: np.ndarray, render: np.ndarray | None, starts: Iterable[int],
           episode_id: str) -> None:
    starts = list(starts)
    tensors = {"real": torch.cat([encoder.encode(real, s) for s in starts])}
    if render is not None:
        tensors["render"] = torch.cat([encoder.encode(render, s) for s in starts])
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic.replacing(path) as tmp:
        save_file(tensors, str(tmp), metadata={"episode": episode_id, "starts": json.dumps(starts)})
