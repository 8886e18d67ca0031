"""LoRA fine-tuning of the anchored Cosmos-Predict2 model on (real video, robot-only render) pairs.

The data: for each seed episode, the real camera videos (from the dataset reader) and the
robot-only render of the same joint trajectory from the same cameras at the videos' size,
both tiled exactly as :class:`~anchordream_cosmos.backbone.CosmosBackbone` tiles renders;
the task text (T5 embeddings, cached) and the trajectory features. Each sample is a random
window of the backbone's window length, padded with the last frame like the backbone pads.

The loss is the denoising objective of the sampler in :mod:`.pipeline`. There a latent at
EDM noise level sigma, ``x = x0 + sigma * eps``, enters the transformer as ``x * c_in`` with
``t = sigma / (1 + sigma)``, ``c_in = 1 - t`` (so the input is ``(1 - t) x0 + t eps``) at
timestep ``t``, and the denoised estimate is ``(1 - t) x - t F``. Setting it to ``x0`` gives
``F = eps - x0``: the transformer predicts the flow velocity, and the x0 error weighted by
``1 / t**2`` is the velocity error. ``t`` is drawn logit-normal within the sampler's sigma
range. A sample conditioned on its first frames gets them clean at the sampler's
conditioning timestep with the same indicator and condition mask, and is not scored there.

Trained: the LoRA matrices, the patch embedding and the trajectory embedder; all else is
frozen. Checkpoints (adapter, AdamW state, loss log; safetensors and JSON) go to
``train.output/checkpoints/step-NNNNNN/``; the final adapter to ``train.output/adapter/``.
Every step draws its data from ``(seed, step)`` alone, so a run resumed from a checkpoint
makes the same adapter as one that never stopped.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from pydantic import ValidationError
from safetensors.torch import load_file, save_file

import anchordream
from anchordream.backbone import Window, in_window_flag, pad_frames
from anchordream.camera import resolve_cameras
from anchordream.errors import AnchorDreamError
from anchordream.progress import progress_enabled
from anchordream.tiling import TileLayout, tile

from .backbone import CosmosBackbone
from .lora import add_lora, fully_trained_state, save_adapter
from .params import CosmosParams
from .train_params import TrainParams
from .trajectory_embedder import fixed_length

ADAPTER = "default"
#: the sampler's timestep for clean conditioning frames (denoise_window's sigma_conditioning)
SIGMA_CONDITIONING = 0.0001


@dataclass
class TrainingEpisode:
    """One seed episode, tiled: real frames and the render, (T, H, W, 3) uint8 each."""

    id: str
    real: np.ndarray
    render: np.ndarray
    features: np.ndarray | None   # (T, 8) trajectory features, None without a trajectory embedder
    prompt: str
    fps: float


@dataclass
class Batch:
    """Everything one optimisation step needs, drawn from (seed, step)."""

    real: torch.Tensor            # (B, 3, F, H, W) in [-1, 1]
    render: torch.Tensor          # (B, 3, F, H, W) in [-1, 1]
    prompt_embeds: torch.Tensor   # (B, L, D)
    trajectory: torch.Tensor | None
    trajectory_mask: torch.Tensor | None
    noise: torch.Tensor           # (B, C, f, h, w)
    t: torch.Tensor               # (B,) noise levels sigma / (1 + sigma)
    condition_latent_frames: list[int]
    fps: int
    episodes: list[str]


@dataclass
class TrainSettings:
    """The manifest's train section plus what it takes from the backbone's generation."""

    steps: int
    learning_rate: float
    batch_size: int
    lora_rank: int
    lora_alpha: float
    window: int
    condition_frames: int
    params: TrainParams

    def resumable_fields(self) -> dict:
        """Settings a resumed run must share with its checkpoint (steps may grow)."""
        out = dataclasses.asdict(self)
        out.pop("steps")
        out["params"] = self.params.model_dump()
        for key in ("checkpoint_every", "keep_checkpoints"):
            out["params"].pop(key)
        return out


# -- data ------------------------------------------------------------------------------
def scaled_camera(camera, height: int, width: int):
    """``camera`` at another image size: intrinsics scaled with the image."""
    if (camera.height, camera.width) == (height, width):
        return camera
    sx, sy = width / camera.width, height / camera.height
    K = camera.K.copy()
    K[0] *= sx
    K[1] *= sy
    K[2] = (0, 0, 1)
    return dataclasses.replace(camera, width=width, height=height, K=K)


def prepare_episodes(manifest, robot, backbone: CosmosBackbone) -> list[TrainingEpisode]:
    """Read the seed episodes' videos, render their trajectories at the videos' size, tile both."""
    reader = anchordream.dataset_reader(manifest.seed.reader, **manifest.seed.params)
    if not hasattr(reader, "read_videos"):
        raise AnchorDreamError(f"dataset_reader {manifest.seed.reader!r} cannot read videos; training "
                               "needs the real camera videos (use the lerobot reader)")
    cameras = resolve_cameras(manifest.cameras, robot.default_cameras)
    episodes = manifest.seed.episodes
    trajectories = reader.read(manifest.seed.path, episodes)
    videos = reader.read_videos(manifest.seed.path, episodes, cameras=[c.name for c in cameras])
    renderer = anchordream.renderer(manifest.render.renderer, robot, **manifest.render.params)
    out = []
    try:
        for traj, views in zip(trajectories, videos):
            real = [views[c.name] for c in cameras]
            sized = [scaled_camera(c, *views[c.name].shape[1:3]) for c in cameras]
            rendered = renderer.render(traj, sized)
            render = [rendered[c.name].rgb for c in cameras]
            layout = TileLayout.for_views(len(real), *real[0].shape[1:3], backbone.tile_mode)
            prompt = manifest.backbone.generation.prompt or manifest.task or traj.task
            if not prompt or not prompt.strip():
                raise AnchorDreamError(f"episode {traj.id} has no task text; set task: in the manifest")
            out.append(TrainingEpisode(traj.id, tile(real, layout), tile(render, layout),
                                       backbone._features(traj), prompt, traj.fps))
    finally:
        renderer.close()
    if not out:
        raise AnchorDreamError(f"the seed dataset {manifest.seed.path} has no episodes to train on")
    fps = {e.fps for e in out}
    if len(fps) > 1:
        raise AnchorDreamError(f"seed episodes have different frame rates {sorted(fps)}; train on one rate")
    return out


# -- the trainer -------------------------------------------------------------------------
class CosmosTrainer:
    """Fine-tunes ``backbone``'s transformer on ``episodes``; writes into ``output``."""

    def __init__(self, backbone: CosmosBackbone, episodes: list[TrainingEpisode], settings: TrainSettings,
                 output: str | Path):
        self.backbone = backbone
        self.pipe = backbone.pipe
        self.transformer = backbone.transformer
        self.episodes = episodes
        self.settings = settings
        self.output = Path(output)
        self.device = backbone.device
        if settings.params.mixed_precision == "bf16" and self.device.type != "cuda":
            raise AnchorDreamError("train.params.mixed_precision bf16 is for GPUs; on the CPU use 'no'")
        backbone._check_size(episodes[0].real.shape[1:3], settings.window)
        self.pipe.text_encoder.requires_grad_(False)
        self.pipe.vae.requires_grad_(False)
        with torch.no_grad():
            self.embeds = {p: backbone.encode_text(p).float() for p in sorted({e.prompt for e in episodes})}

        torch.manual_seed(settings.params.seed)   # LoRA A matrices
        add_lora(self.transformer, ADAPTER, rank=settings.lora_rank, alpha=settings.lora_alpha)
        self.names = []
        for name, p in self.transformer.named_parameters():
            p.requires_grad_("lora_" in name or name.startswith(("patch_embed.", "trajectory_embedder.")))
            if p.requires_grad:
                self.names.append(name)
        params = dict(self.transformer.named_parameters())
        self.trainable = [params[n] for n in self.names]
        self.optimizer = torch.optim.AdamW(self.trainable, lr=settings.learning_rate,
                                           weight_decay=settings.params.weight_decay)
        self.step = 0
        self.losses: list[float] = []
        self.seconds = 0.0
        sigma_min, sigma_max = self.pipe.sigma_min, self.pipe.sigma_max
        self.t_range = (sigma_min / (1 + sigma_min), sigma_max / (1 + sigma_max))

    # -- sampling ----------------------------------------------------------------------
    def sample_batch(self, step: int) -> Batch:
        """The batch of ``step``: episodes, windows, conditioning, noise and levels from (seed, step)."""
        s = self.settings
        rng = np.random.default_rng([s.params.seed, step])
        generator = torch.Generator().manual_seed(int(rng.integers(2 ** 62)))
        temporal = self.pipe.vae_scale_factor_temporal
        reals, renders, trajs, masks, cond, ids = [], [], [], [], [], []
        for _ in range(s.batch_size):
            ep = self.episodes[int(rng.integers(len(self.episodes)))]
            total = len(ep.real)
            start = int(rng.integers(max(1, total - s.window + 1)))
            window = Window(0, start, start + s.window, 0)
            reals.append(self.backbone._to_video(pad_frames(ep.real[start:], s.window)))
            renders.append(self.backbone._to_video(pad_frames(ep.render[start:], s.window)))
            conditioned = rng.random() < s.params.condition_probability
            cond.append((s.condition_frames - 1) // temporal + 1 if conditioned else 0)
            ids.append(ep.id)
            if ep.features is not None:
                flagged = np.concatenate([ep.features, in_window_flag(total, window)[:, None]], axis=1)
                traj, mask = fixed_length(flagged, self.transformer.config.trajectory_length)
                trajs.append(torch.from_numpy(traj))
                masks.append(torch.from_numpy(mask))
        latent_frames = (s.window - 1) // temporal + 1
        height, width = reals[0].shape[-2:]
        scale = self.pipe.vae_scale_factor_spatial
        shape = (s.batch_size, self.transformer.latent_channels, latent_frames, height // scale, width // scale)
        noise = torch.randn(shape, generator=generator)
        t = torch.sigmoid(s.params.logit_mean + s.params.logit_std * torch.randn(s.batch_size, generator=generator))
        return Batch(
            real=torch.cat(reals), render=torch.cat(renders),
            prompt_embeds=torch.cat([self.embeds[self._prompt(i)] for i in ids]),
            trajectory=torch.stack(trajs) if trajs else None,
            trajectory_mask=torch.stack(masks) if masks else None,
            noise=noise, t=t.clamp(*self.t_range), condition_latent_frames=cond,
            fps=int(round(self.episodes[0].fps)), episodes=ids)

    def _prompt(self, episode_id: str) -> str:
        return next(e.prompt for e in self.episodes if e.id == episode_id)

    # -- the objective -------------------------------------------------------------------
    def loss(self, batch: Batch) -> torch.Tensor:
        """Velocity-prediction MSE over the frames the sampler would denoise."""
        device = self.device
        with torch.no_grad():
            x0 = torch.cat([self.pipe.encode_render(v[None]) for v in batch.real]).to(device)
            anchor = (torch.cat([self.pipe.encode_render(v[None]) for v in batch.render]).to(device)
                      if self.transformer.config.anchor_channels else None)
        noise = batch.noise.to(device)
        b, _, frames, h, w = x0.shape
        t = batch.t.to(device).view(b, 1, 1, 1, 1)
        noisy = (1 - t) * x0 + t * noise                      # (x0 + sigma eps) * c_in
        indicator = torch.zeros(b, 1, frames, 1, 1, device=device)
        for i, k in enumerate(batch.condition_latent_frames):
            indicator[i, :, :k] = 1
        t_cond = SIGMA_CONDITIONING / (SIGMA_CONDITIONING + 1)
        x = indicator * x0 + (1 - indicator) * noisy
        timestep = indicator * t_cond + (1 - indicator) * t.expand(b, 1, frames, 1, 1)
        condition_mask = indicator.expand(b, 1, frames, h, w)
        padding_mask = x0.new_zeros(1, 1, *batch.real.shape[-2:])
        trajectory = batch.trajectory.to(device) if batch.trajectory is not None else None
        trajectory_mask = batch.trajectory_mask.to(device) if batch.trajectory_mask is not None else None
        with torch.autocast(device.type, dtype=torch.bfloat16,
                            enabled=self.settings.params.mixed_precision == "bf16"):
            velocity = self.transformer(
                hidden_states=x, timestep=timestep, encoder_hidden_states=batch.prompt_embeds.to(device),
                anchor_latents=anchor, trajectory=trajectory, trajectory_mask=trajectory_mask,
                fps=batch.fps, condition_mask=condition_mask, padding_mask=padding_mask,
                return_dict=False)[0].float()
        scored = (1 - indicator).expand_as(velocity)
        return ((velocity - (noise - x0)) ** 2 * scored).sum() / scored.sum()

    def train_step(self, batch: Batch) -> float:
        self.transformer.train()
        self.optimizer.zero_grad(set_to_none=True)
        loss = self.loss(batch)
        if not torch.isfinite(loss):
            raise AnchorDreamError(f"training loss became {loss.item()} at step {self.step + 1}; "
                                   "lower train.learning_rate or use mixed_precision 'no'")
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.trainable, self.settings.params.max_grad_norm)
        self.optimizer.step()
        return float(loss.detach())

    # -- the loop ----------------------------------------------------------------------
    def run(self) -> dict:
        """Train up to ``settings.steps`` (from a resumed step onwards); returns the loss log."""
        s = self.settings
        if self.step >= s.steps:
            return self.log()
        with _LossProgress(s.steps, self.step) as progress:
            while self.step < s.steps:
                began = time.perf_counter()
                loss = self.train_step(self.sample_batch(self.step))
                self.seconds += time.perf_counter() - began
                self.step += 1
                self.losses.append(loss)
                progress.advance(loss)
                if self.step % s.params.checkpoint_every == 0 or self.step == s.steps:
                    self.save_checkpoint()
        self._publish(self.output / "adapter", self.checkpoint_dir(self.step) / "adapter")
        return self.log()

    def log(self) -> dict:
        return {"steps": list(range(1, len(self.losses) + 1)), "loss": self.losses,
                "seconds_per_step": self.seconds / max(len(self.losses), 1),
                "settings": self.settings.resumable_fields() | {"steps": self.settings.steps}}

    # -- checkpoints ---------------------------------------------------------------------
    def checkpoint_dir(self, step: int) -> Path:
        return self.output / "checkpoints" / f"step-{step:06d}"

    def save_checkpoint(self) -> Path:
        """Adapter + optimizer state + trainer state, built beside and renamed into place."""
        final = self.checkpoint_dir(self.step)
        tmp = final.with_name(final.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        save_adapter(self.transformer, tmp / "adapter", name=ADAPTER, fingerprint=self.backbone.fingerprint)
        save_file(self._optimizer_tensors(), str(tmp / "optimizer.safetensors"))
        (tmp / "state.json").write_text(json.dumps(
            {"step": self.step, "losses": self.losses, "seconds": self.seconds,
             "settings": self.settings.resumable_fields()}, indent=2))
        shutil.rmtree(final, ignore_errors=True)
        tmp.rename(final)
        self._write_loss_log()
        for old in self.checkpoints()[:-self.settings.params.keep_checkpoints]:
            shutil.rmtree(old)
        return final

    def checkpoints(self) -> list[Path]:
        folder = self.output / "checkpoints"
        found = [p for p in folder.glob("step-*") if p.is_dir() and not p.name.endswith(".tmp")] \
            if folder.is_dir() else []
        return sorted(found, key=lambda p: int(p.name.split("-")[1]))

    def _optimizer_tensors(self) -> dict[str, torch.Tensor]:
        tensors = {}
        for name, p in zip(self.names, self.trainable):
            for key, value in self.optimizer.state.get(p, {}).items():
                tensors[f"{name}::{key}"] = torch.as_tensor(value).detach().cpu().contiguous()
        return tensors

    def resume(self) -> int:
        """Continue from the latest checkpoint in ``output`` (if any); returns its step."""
        from peft.utils import set_peft_model_state_dict

        found = self.checkpoints()
        if not found:
            return 0
        folder = found[-1]
        state = json.loads((folder / "state.json").read_text())
        ours = self.settings.resumable_fields()
        differ = sorted(k for k in ours if state["settings"].get(k) != ours[k])
        if differ:
            raise AnchorDreamError(
                f"checkpoint {folder} was trained with other settings ({', '.join(differ)}); "
                "give train.output a new folder or pass --restart to start over")
        meta = json.loads((folder / "adapter" / "adapter_config.json").read_text())
        if meta["base_fingerprint"] != self.backbone.fingerprint:
            raise AnchorDreamError(f"checkpoint {folder} was trained on another base model; "
                                   "give train.output a new folder or pass --restart")
        set_peft_model_state_dict(self.transformer, load_file(str(folder / "adapter" / "lora.safetensors")),
                                  adapter_name=ADAPTER)
        modules = load_file(str(folder / "adapter" / "modules.safetensors"))
        if set(modules) != set(fully_trained_state(self.transformer)):
            raise AnchorDreamError(f"checkpoint {folder} does not fit this model's anchor layout; pass --restart")
        self.transformer.load_state_dict(modules, strict=False)
        tensors = load_file(str(folder / "optimizer.safetensors"))
        for name, p in zip(self.names, self.trainable):
            own = {key.split("::", 1)[1]: v for key, v in tensors.items() if key.split("::", 1)[0] == name}
            if own:
                own = {k: v if k == "step" else v.to(p.device) for k, v in own.items()}
                self.optimizer.state[p] = own
        self.step, self.losses, self.seconds = state["step"], list(state["losses"]), state["seconds"]
        return self.step

    def _write_loss_log(self) -> None:
        log = self.log()
        tmp = self.output / f".loss.json.{os.getpid()}.tmp"
        tmp.write_text(json.dumps(log, indent=2))
        tmp.replace(self.output / "loss.json")
        plot_losses(log["loss"], self.output / "loss.png")

    @staticmethod
    def _publish(target: Path, source: Path) -> None:
        tmp = target.with_name(target.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(source, tmp)
        shutil.rmtree(target, ignore_errors=True)
        tmp.rename(target)


def plot_losses(losses: list[float], path: Path) -> Path:
    """Loss per step and its running mean, as a PNG (written beside, then renamed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.arange(1, len(losses) + 1)
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ax.plot(steps, losses, lw=0.8, alpha=0.5, label="loss")
    span = max(1, len(losses) // 20)
    mean = np.convolve(losses, np.ones(span) / span, mode="valid")
    ax.plot(steps[span - 1:], mean, lw=1.6, label=f"mean of {span}")
    ax.set_xlabel("step")
    ax.set_ylabel("velocity MSE")
    ax.set_yscale("log")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(path)
    return path


class _LossProgress:
    """A progress bar showing the latest loss; silent when progress output is off."""

    def __init__(self, total: int, done: int):
        self.total, self.done, self.progress = total, done, None

    def __enter__(self) -> _LossProgress:
        if progress_enabled():
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self.progress = Progress(TextColumn("training"), BarColumn(), MofNCompleteColumn(),
                                     TextColumn("loss {task.fields[loss]}"), TimeRemainingColumn(),
                                     console=Console(stderr=True))
            self.progress.start()
            self.task = self.progress.add_task("training", total=self.total, completed=self.done, loss="-")
        return self

    def advance(self, loss: float) -> None:
        if self.progress is not None:
            self.progress.update(self.task, advance=1, loss=f"{loss:.4f}")

    def __exit__(self, *exc) -> None:
        if self.progress is not None:
            self.progress.stop()


# -- from a manifest ------------------------------------------------------------------------
def build_trainer(manifest, *, restart: bool = False) -> CosmosTrainer:
    """The trainer for a manifest's seed, embodiment, cameras, render, backbone and train sections."""
    if manifest.train is None:
        raise AnchorDreamError("the manifest has no train: section; add one (steps, learning_rate, output, ...)")
    train = manifest.train
    backbone_params = CosmosParams(**manifest.backbone_params())
    if backbone_params.lora:
        raise AnchorDreamError("backbone.lora is set: training starts from the base model; remove the adapters "
                               "(to continue a run, keep its train.output: it resumes from the last checkpoint)")
    try:
        params = TrainParams(**train.params)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"])
        raise AnchorDreamError(f"train.params.{where}: {err['msg']} (known: {', '.join(TrainParams.model_fields)})") from None
    generation = manifest.backbone.generation
    settings = TrainSettings(steps=train.steps, learning_rate=train.learning_rate, batch_size=train.batch_size,
                             lora_rank=train.lora_rank, lora_alpha=train.lora_alpha, window=generation.window,
                             condition_frames=generation.condition_frames, params=params)
    robot = anchordream.embodiment(manifest.embodiment.name, **manifest.embodiment.params)
    torch.manual_seed(settings.params.seed)   # new trajectory embedder when the folder holds a stock model
    backbone = CosmosBackbone(
        backbone_params.model, device=backbone_params.device, dtype="float32", anchor_init=train.anchor_init,
        trajectory_length=backbone_params.trajectory_length, use_trajectory=backbone_params.use_trajectory,
        tile_mode=backbone_params.tile_mode, max_sequence_length=backbone_params.max_sequence_length,
        text_cache=backbone_params.text_cache or train.output / "text_cache", embodiment=robot)
    episodes = prepare_episodes(manifest, robot, backbone)
    trainer = CosmosTrainer(backbone, episodes, settings, train.output)
    if restart:
        shutil.rmtree(train.output / "checkpoints", ignore_errors=True)
    trainer.resume()
    return trainer
