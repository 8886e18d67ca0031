"""The training loop: LoRA + the patch embedding + the trajectory embedder, or every weight.

``mode`` ``lora`` (fine-tuning a pretrained model) trains the LoRA matrices, the patch
embedding and the trajectory embedder, all else frozen, and publishes an adapter; ``full`` (a
model built from scratch, :mod:`..scratch`) trains every transformer weight and publishes a
complete model folder. AdamW with weight decay, an optional linear warmup of the learning rate
(a function of the step alone, so a resumed run takes the rates of one that never stopped)
and global-norm clipping, a checkpoint every ``checkpoint_every``
steps and at the end (:mod:`.checkpoints`), the loss logged as it goes (:mod:`.loss_log`).
The model and the optimizer go through accelerate (:mod:`.distributed`): one process, or one
per device under ``accelerate launch`` (DDP or FSDP), each taking its share of every step's
global batch; only the main process writes checkpoints, the loss log and the adapter.

What a step does not need is done once at setup: the prompts (and the empty prompt a dropped
one becomes) are embedded, through the backbone's text cache (the main process first, the
others then read its cache), and the T5 encoder is then released (on the 2B, 11B parameters a
step never uses); with ``latent_cache`` every drawable window is encoded into the latent
cache (:mod:`.window_latents`), episode by episode, and the frames are let go, so a step
touches neither T5 nor the VAE. ``gradient_checkpointing`` (by default on a GPU) recomputes
each transformer block in the backward pass, diffusers' own ``enable_gradient_checkpointing``
(``torch.utils.checkpoint``, non-reentrant).
"""

from __future__ import annotations

import gc
import shutil
import time
from pathlib import Path

import torch

from anchordream.errors import AnchorDreamError

from ..backbone import CosmosBackbone
from ..lora import add_lora
from .batches import Batch, sample_batch
from .checkpoints import (ADAPTER, checkpoint_dir, load_optimizer_state, load_weights, publish, publish_model,
                          save_checkpoint)
from .distributed import accelerator_for
from .loss_log import LossProgress
from .objective import velocity_loss
from .settings import TrainSettings
from .object_weights import ObjectMasks
from .window_latents import CachedWindows, EncodedWindows, WindowEncoder, summaries


class CosmosTrainer:
    """Fine-tunes ``backbone``'s transformer on ``episodes``; writes into ``output``.

    ``episodes``: :class:`~anchordream.stages.training_data.TrainingPairs` (read one episode
    at a time) or a list of :class:`~anchordream.stages.training_data.TrainingEpisode`. It
    continues from the latest checkpoint in ``output`` (``restart`` drops them first)."""

    def __init__(self, backbone: CosmosBackbone, episodes, settings: TrainSettings, output: str | Path, *,
                 accelerator=None, restart: bool = False):
        self.backbone = backbone
        self.pipe = backbone.pipe
        self.transformer = backbone.transformer
        self.settings = settings
        self.output = Path(output)
        self.device = backbone.device
        self.accelerator = accelerator = accelerator or accelerator_for(self.device.type)
        processes = accelerator.num_processes
        if settings.batch_size % processes:
            raise AnchorDreamError(f"train.batch_size {settings.batch_size} (the global batch) does not split over "
                                   f"{processes} processes; make it a multiple of {processes}")
        #: the global batch's samples this process draws
        self.samples = range(accelerator.process_index * settings.batch_size // processes,
                             (accelerator.process_index + 1) * settings.batch_size // processes)
        _check_conditioning(settings, self.pipe.vae_scale_factor_temporal)
        self.pipe.vae.requires_grad_(False)
        self.episodes = summaries(episodes)
        with torch.no_grad(), accelerator.main_process_first():   # "": what a dropped prompt becomes
            self.embeds = {p: backbone.encode_text(p).float()
                           for p in sorted({e.prompt for e in self.episodes} | {""})}
        _release_text_encoder(self.pipe)
        train = settings.params
        anchored = bool(self.transformer.config.anchor_channels)
        self.windows = (CachedWindows(self.output / "latents", backbone, episodes, settings.window,
                                      train.window_stride, anchored, accelerator)
                        if train.latent_cache else EncodedWindows(backbone, episodes, settings.window, anchored))
        self.objects = (ObjectMasks(WindowEncoder(backbone, settings.window, anchored), episodes, self.episodes,
                                    train.object_threshold, self.pipe.vae_scale_factor_spatial,
                                    self.pipe.vae_scale_factor_temporal)
                        if train.object_weight else None)
        checkpointing = train.gradient_checkpointing
        if checkpointing if checkpointing is not None else self.device.type == "cuda":
            self.transformer.enable_gradient_checkpointing()

        self.full = train.mode == "full"
        if not self.full:
            torch.manual_seed(settings.params.seed)   # LoRA A matrices, alike in every process
            add_lora(self.transformer, ADAPTER, rank=settings.lora_rank, alpha=settings.lora_alpha)
        # an embedder the model is not conditioned through gets no gradient: frozen (DDP
        # wants every trained parameter to take part in every step)
        unused = () if backbone.uses_trajectory else ("trajectory_embedder.",)
        self.names = []
        for name, p in self.transformer.named_parameters():
            p.requires_grad_(not name.startswith(unused) and (
                self.full or "lora_" in name or name.startswith(("patch_embed.", "trajectory_embedder."))))
            if p.requires_grad:
                self.names.append(name)
        self.step = 0
        self.losses: list[float] = []
        self.seconds = 0.0
        if restart and accelerator.is_main_process:
            shutil.rmtree(self.output / "checkpoints", ignore_errors=True)
        accelerator.wait_for_everyone()   # no process reads a checkpoint the main one is removing
        resumed = load_weights(self)   # before the model is wrapped (or sharded)
        optimizer = torch.optim.AdamW(self._trainable(), lr=settings.learning_rate,
                                      weight_decay=settings.params.weight_decay)
        self.model, self.optimizer = accelerator.prepare(self.transformer, optimizer)
        self.trainable = self._trainable()   # FSDP puts shards in the parameters' places
        if resumed is not None:
            load_optimizer_state(self, resumed)

    def _trainable(self) -> list[torch.nn.Parameter]:
        params = dict(self.transformer.named_parameters())
        return [params[n] for n in self.names]

    @property
    def is_main_process(self) -> bool:
        return self.accelerator.is_main_process

    def learning_rate(self, step: int) -> float:
        """The rate of the step after ``step`` steps: rising linearly over ``warmup_steps``, then constant."""
        rate, warmup = self.settings.learning_rate, self.settings.params.warmup_steps
        return rate * min(1.0, (step + 1) / warmup) if warmup else rate

    def sample_batch(self, step: int) -> Batch:
        """This process's share of the global batch of ``step`` (all of it in one process)."""
        return sample_batch(self, step)

    def train_step(self, batch: Batch) -> float:
        """One optimisation step; returns the loss of the global batch (the mean over the processes)."""
        self.model.train()
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate(self.step)
        self.optimizer.zero_grad(set_to_none=True)
        loss = velocity_loss(self, batch)
        # every process's shard is the same size: the mean of their means is the global batch's
        mean = self.accelerator.reduce(loss.detach(), reduction="mean") if self.accelerator.num_processes > 1 \
            else loss.detach()
        if not torch.isfinite(mean):   # every process sees it and stops, none waits on the others
            raise AnchorDreamError(f"training loss became {mean.item()} at step {self.step + 1}; "
                                   "lower train.learning_rate or use mixed_precision 'no'")
        self.accelerator.backward(loss)
        self.accelerator.clip_grad_norm_(self.trainable, self.settings.params.max_grad_norm)
        self.optimizer.step()
        return float(mean)

    def run(self) -> dict:
        """Train up to ``settings.steps`` (from a resumed step onwards); returns the loss log."""
        s = self.settings
        if self.step >= s.steps:
            return self.log()
        with LossProgress(s.steps, self.step, show=self.is_main_process) as progress:
            while self.step < s.steps:
                began = time.perf_counter()
                loss = self.train_step(sample_batch(self, self.step))
                self.seconds += time.perf_counter() - began
                self.step += 1
                self.losses.append(loss)
                progress.advance(loss)
                if self.step % s.params.checkpoint_every == 0 or self.step == s.steps:
                    save_checkpoint(self)
        if self.is_main_process:
            last = checkpoint_dir(self, self.step)
            if self.full:
                publish_model(self.output / self.result, self.backbone.model_folder, last / "transformer")
            else:
                publish(self.output / self.result, last / "adapter")
        self.accelerator.wait_for_everyone()   # the result is there when any process returns
        return self.log()

    @property
    def result(self) -> str:
        """What a run makes, the folder under ``output`` that holds it: ``adapter`` or ``model``."""
        return "model" if self.full else "adapter"

    def log(self) -> dict:
        return {"steps": list(range(1, len(self.losses) + 1)), "loss": self.losses, "result": self.result,
                "seconds_per_step": self.seconds / max(len(self.losses), 1),
                "processes": self.accelerator.num_processes,
                "settings": self.settings.resumable_fields() | {"steps": self.settings.steps}}


def _release_text_encoder(pipe) -> None:
    """Drop the pipeline's T5 so its memory goes back once the prompts are embedded."""
    pipe.text_encoder = None
    gc.collect()
    if torch.cuda.is_available():
        torch.cuda.empty_cache()


def _check_conditioning(settings: TrainSettings, temporal: int) -> None:
    """Conditioning must leave frames to score and cover what generation continues from."""
    p = settings.params
    latent_frames = (settings.window - 1) // temporal + 1
    if p.max_condition_latent_frames >= latent_frames:
        raise AnchorDreamError(f"train.params.max_condition_latent_frames {p.max_condition_latent_frames} leaves "
                               f"nothing to denoise in a window of {latent_frames} latent frames; lower it")
    carried = (settings.condition_frames - 1) // temporal + 1
    if p.max_condition_latent_frames < carried:
        raise AnchorDreamError(f"generation.condition_frames {settings.condition_frames} are {carried} latent "
                               f"frames, more than train.params.max_condition_latent_frames "
                               f"{p.max_condition_latent_frames}: raise it to {carried}")
