"""A Cosmos-Predict2 model folder read from its JSON files only: its shape, and the frame sizes
and window lengths it takes.

Light (no torch), so that ``anchordream validate`` finds a damaged folder or a render size the
model cannot take in milliseconds, where loading the model takes minutes at 2B. Loading and
the backbone use the same arithmetic (:meth:`ModelGeometry.problems`, and
:meth:`ModelGeometry.model_shape` for the size a render is resized to and back).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from anchordream.errors import AnchorDreamError

#: component folder -> the file that must be in it
COMPONENTS = {
    "text_encoder": "config.json",
    "tokenizer": "tokenizer_config.json",
    "transformer": "config.json",
    "vae": "config.json",
    "scheduler": "scheduler_config.json",
}
TRANSFORMER_CLASSES = ("CosmosTransformer3DModel", "AnchoredCosmosTransformer3DModel")
#: the autoencoders a folder's ``vae`` may hold: Cosmos-Predict2's Wan VAE, or the patch PCA of a
#: model trained from scratch (patch_autoencoder.py)
VAE_CLASSES = ("AutoencoderKLWan", "PatchAutoencoder")
#: the integer config entries the components are matched by
SIZES = {"transformer": ("in_channels", "out_channels", "text_embed_dim"), "vae": ("z_dim",),
         "text_encoder": ("d_model",)}

# what diffusers uses when a config leaves these out (the defaults of its constructors)
DEFAULT_PATCH_SIZE = (1, 2, 2)
DEFAULT_MAX_SIZE = (128, 240, 240)
DEFAULT_TEMPORAL_DOWNSAMPLE = (False, True, True)


def vae_scale_factors(vae: Mapping[str, Any]) -> tuple[int, int]:
    """(pixels per latent pixel, frames per latent frame) of a VAE config (a dict or diffusers'
    config object): diffusers' ``spatial_compression_ratio`` / ``temporal_compression_ratio`` where
    the config names them (``AutoencoderKLCosmos``, our ``PatchAutoencoder``), else the Wan VAE's,
    which halves space at each ``temperal_downsample`` entry and time where it is true."""
    if "spatial_compression_ratio" in vae:
        spatial, temporal = int(vae["spatial_compression_ratio"]), int(vae.get("temporal_compression_ratio", 1))
        if spatial < 1 or temporal < 1:
            raise ValueError(f"compression ratios {spatial} and {temporal} must be positive")
        return spatial, temporal
    downsample = [bool(v) for v in vae.get("temperal_downsample", DEFAULT_TEMPORAL_DOWNSAMPLE)]
    return 2 ** len(downsample), 2 ** sum(downsample)


@dataclass(frozen=True)
class ModelGeometry:
    """How the VAE and the transformer cut a video: the frame sizes and windows they take."""

    spatial: int      # pixels per latent pixel (the VAE's spatial compression)
    temporal: int     # frames per latent frame (the VAE's temporal compression)
    patch: int        # latent pixels per transformer patch side
    max_size: tuple[int, int, int]   # (frames, height, width) in latents, the transformer's reach
    temporal_patch: int = 1   # latent frames per transformer token

    @classmethod
    def from_configs(cls, transformer: Mapping[str, Any], vae: Mapping[str, Any]) -> ModelGeometry:
        """From the transformer's and the VAE's configs (dicts, or diffusers' config objects)."""
        spatial, temporal = vae_scale_factors(vae)
        patch = [int(v) for v in transformer.get("patch_size", DEFAULT_PATCH_SIZE)]
        max_size = tuple(int(v) for v in transformer.get("max_size", DEFAULT_MAX_SIZE))
        if len(patch) != 3 or len(max_size) != 3:
            raise ValueError(f"patch_size {patch} and max_size {list(max_size)} need 3 values each")
        return cls(spatial=spatial, temporal=temporal, patch=patch[1], max_size=max_size, temporal_patch=patch[0])

    @property
    def divisor(self) -> int:
        """Pixels per transformer patch side: frame sides the model takes are multiples of it."""
        return self.spatial * self.patch

    @property
    def max_pixels(self) -> tuple[int, int]:
        """The largest frame (height, width) the transformer reaches."""
        return self.max_size[1] * self.spatial, self.max_size[2] * self.spatial

    def model_shape(self, frame_shape: tuple[int, int]) -> tuple[int, int]:
        """The size frames (height, width) are generated at: each side rounded to the nearest
        multiple of :attr:`divisor`, at least one, at most the model's reach."""
        return tuple(min(max(1, (side + self.divisor // 2) // self.divisor), reach // self.divisor) * self.divisor
                     for side, reach in zip(frame_shape, self.max_pixels))

    def problems(self, frame_shape: tuple[int, int], window: int) -> list[str]:
        """What this model cannot take of frames (height, width) in windows of ``window`` frames;
        sides that are no multiple of :attr:`divisor` are resized, so they are none."""
        height, width = frame_shape
        max_t, max_h, max_w = self.max_size
        found = []
        if height // self.spatial > max_h or width // self.spatial > max_w:
            found.append(f"the (tiled) render is {height}x{width}; this model takes at most "
                         f"{'x'.join(map(str, self.max_pixels))}: render the cameras smaller")
        if (window - 1) % self.temporal:
            found.append(f"window {window} does not fit the VAE: use {self.temporal}k+1 frames "
                         f"(e.g. {window - (window - 1) % self.temporal})")
        latent_frames = (window - 1) // self.temporal + 1
        if not (window - 1) % self.temporal and latent_frames % self.temporal_patch:
            fit = next(w for w in range(window, window + self.temporal * self.temporal_patch + 1)
                       if not (w - 1) % self.temporal and not ((w - 1) // self.temporal + 1) % self.temporal_patch)
            found.append(f"window {window} makes {latent_frames} latent frames, which the transformer's temporal "
                         f"patch of {self.temporal_patch} does not divide: use e.g. {fit} frames")
        if (window - 1) // self.temporal + 1 > max_t:
            found.append(f"window {window} is longer than this model's {(max_t - 1) * self.temporal + 1} frames")
        return found


@dataclass(frozen=True)
class ModelFolder:
    """The configs of a model folder whose five components are there and fit together."""

    path: Path
    transformer: dict
    vae: dict
    text_encoder: dict

    @classmethod
    def read(cls, folder: str | Path) -> ModelFolder:
        """Check the folder's shape from its JSON files; the first problem is an error, one line."""
        folder = Path(folder)
        if not folder.is_dir():
            raise AnchorDreamError(f"model folder not found: {folder}; give a local diffusers-format "
                                   "Cosmos-Predict2 Video2World folder")
        required = ["model_index.json", *(f"{name}/{marker}" for name, marker in COMPONENTS.items())]
        missing = [name for name in required if not (folder / name).is_file()]
        if missing:
            raise AnchorDreamError(f"model folder {folder} is missing {', '.join(missing)}; "
                                   "copy the complete checkpoint (model_index.json and all five components)")
        _config(folder / "model_index.json")  # diffusers reads it first: damaged is as bad as missing
        configs = {name: _config(folder / name / COMPONENTS[name]) for name in SIZES}
        for name, keys in SIZES.items():
            for key in keys:
                value = configs[name].get(key)
                if type(value) is not int or value <= 0:
                    found = "has no" if value is None else f"has {value!r} as"
                    raise AnchorDreamError(f"{folder}/{name}/config.json {found} {key}, which must be a positive "
                                           "whole number; copy the config from the checkpoint again")
        model = cls(folder, **configs)
        model._check_fit()
        return model

    @property
    def geometry(self) -> ModelGeometry:
        try:
            return ModelGeometry.from_configs(self.transformer, self.vae)
        except (TypeError, ValueError) as exc:
            raise AnchorDreamError(f"{self.path}: the transformer's patch_size or max_size, or the VAE's "
                                   f"compression factors, are malformed ({exc}); the model folder is damaged") from None

    def _check_fit(self) -> None:
        tcfg, z_dim = self.transformer, self.vae["z_dim"]
        vae_cls = self.vae.get("_class_name")
        if vae_cls not in VAE_CLASSES:
            raise AnchorDreamError(f"{self.path}/vae/config.json names the class {vae_cls!r}, not one of "
                                   f"{', '.join(VAE_CLASSES)}")
        cls = tcfg.get("_class_name")
        if cls not in TRANSFORMER_CLASSES:
            raise AnchorDreamError(f"{self.path}/transformer/config.json names the class {cls!r}, not one of "
                                   f"{', '.join(TRANSFORMER_CLASSES)}")
        anchor = tcfg.get("anchor_channels", 0)
        latent = tcfg["in_channels"] - 1 - anchor if isinstance(anchor, int) else None
        if latent != z_dim or tcfg["out_channels"] != z_dim or anchor not in (0, z_dim):
            raise AnchorDreamError(
                f"{self.path}: channels do not match: transformer takes {latent} latent + {anchor} render "
                f"channels (in_channels {tcfg['in_channels']}) and gives {tcfg['out_channels']}, but the VAE "
                f"has z_dim {z_dim}; use a transformer and VAE from the same model")
        if tcfg["text_embed_dim"] != self.text_encoder["d_model"]:
            raise AnchorDreamError(
                f"{self.path}: the transformer expects text width {tcfg['text_embed_dim']} but the text "
                f"encoder gives {self.text_encoder['d_model']}; use the text encoder of the same model")


def run_problems(folder: str | Path, frame_shape: tuple[int, int], window: int) -> list[str]:
    """Every problem the model in ``folder`` will have with this run: its shape, else the sizes."""
    try:
        return ModelFolder.read(folder).geometry.problems(frame_shape, window)
    except AnchorDreamError as exc:
        return [str(exc)]


def trained_key_state_ghost(folder: str | Path, adapters: list[Path] = ()) -> float | None:
    """The key-state ghost of the renders the model in ``folder`` (with ``adapters``: the first
    one, whose trained modules take the render) was trained on, its ``render_key_state_ghost``
    (absent: 0); None for a model that takes no render, or a folder or adapter that cannot be
    read (their own problems, which loading reports). JSON only."""
    try:
        config = ModelFolder.read(folder).transformer
    except AnchorDreamError:
        return None
    if adapters:   # read here, light: loading the adapter checks the rest of its config
        try:
            adapter = json.loads((Path(adapters[0]) / "adapter_config.json").read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            return None
        return float(adapter.get("render_key_state_ghost", 0.0)) if isinstance(adapter, dict) else None
    if not config.get("anchor_channels"):
        return None   # a stock model takes no render
    return float(config.get("render_key_state_ghost", 0.0))


def render_problems(folder: str | Path, render: Mapping[str, Any], adapters: list[Path] = ()) -> list[str]:
    """The renderer's parameters ``render`` against the renders the model was trained on
    (:func:`trained_key_state_ghost`): a model trained on ghosted renders paints from a plain one
    what it learnt the ghost to mean, and the other way round."""
    trained = trained_key_state_ghost(folder, adapters)
    given = float(render.get("key_state_ghost", 0.0))
    if trained is None or trained == given:
        return []
    return [f"this model was trained on renders with render.params.key_state_ghost {trained:g}, but the manifest "
            f"renders with {given:g}: set render.params.key_state_ghost: {trained:g} (or train a model on these renders)"]


def _config(path: Path) -> dict:
    try:
        config = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise AnchorDreamError(f"{path}: unreadable config ({exc}); the model folder is damaged") from None
    if not isinstance(config, dict):
        raise AnchorDreamError(f"{path}: a config must be a JSON object; the model folder is damaged")
    return config
