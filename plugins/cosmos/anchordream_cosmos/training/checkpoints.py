"""Checkpoints: the adapter (or the whole transformer), the AdamW state and the trainer's state.

``train.output/checkpoints/step-NNNNNN/`` holds each (built beside and renamed into place),
in safetensors and JSON: ``adapter/`` in ``lora`` mode, ``transformer/`` (the transformer's own
``save_pretrained`` folder) in ``full`` mode, ``optimizer.safetensors`` and ``state.json``; the
last few are kept. The final result is ``train.output/adapter/``, or ``train.output/model/``:
the base model folder with the trained transformer in its place, which ``backbone.model`` can
point at. A resumed run must
have the settings its checkpoint was trained with, on the same base model (not the same
number of processes: the global batch is drawn alike however it is split). With several
processes only the main one writes; under FSDP every process first joins in gathering the
trained shards whole (:mod:`.distributed`).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from anchordream import atomic
from anchordream.errors import AnchorDreamError

from ..lora import FULLY_TRAINED, fully_trained_state, read_adapter_config, read_weights, save_adapter
from ..model_folder import COMPONENTS
from .distributed import like, whole, whole_trained_parameters
from .loss_log import write_loss_log

ADAPTER = "default"


def checkpoint_dir(trainer, step: int) -> Path:
    return trainer.output / "checkpoints" / f"step-{step:06d}"


def save_checkpoint(trainer) -> Path:
    """Adapter + optimizer state + trainer state, built beside and renamed into place (by the main process)."""
    final = checkpoint_dir(trainer, trainer.step)
    with whole_trained_parameters(trainer.transformer, ("",) if trainer.full else FULLY_TRAINED):
        optimizer = _optimizer_tensors(trainer)
        if trainer.is_main_process:
            with atomic.replacing_dir(final) as tmp:
                if trainer.full:
                    trainer.transformer.save_pretrained(tmp / "transformer")
                else:
                    save_adapter(trainer.transformer, tmp / "adapter", name=ADAPTER,
                                 fingerprint=trainer.backbone.fingerprint)
                save_file(optimizer, str(tmp / "optimizer.safetensors"))
                atomic.write_json(tmp / "state.json", {"step": trainer.step, "losses": trainer.losses,
                                                       "seconds": trainer.seconds,
                                                       "base_fingerprint": trainer.backbone.fingerprint,
                                                       "settings": trainer.settings.resumable_fields()})
            write_loss_log(trainer)
            for old in list_checkpoints(trainer)[:-trainer.settings.params.keep_checkpoints]:
                shutil.rmtree(old)
    trainer.accelerator.wait_for_everyone()
    return final


def list_checkpoints(trainer) -> list[Path]:
    return checkpoints_in(trainer.output)


def checkpoints_in(output: Path) -> list[Path]:
    """The checkpoint folders a run into ``output`` (its ``train.output``) left, oldest first."""
    folder = Path(output) / "checkpoints"
    found = [p for p in folder.glob("step-*") if p.is_dir()] if folder.is_dir() else []
    return sorted(found, key=lambda p: int(p.name.split("-")[1]))


def _optimizer_tensors(trainer) -> dict[str, torch.Tensor]:
    """AdamW's state per trained parameter, whole (under FSDP every process joins in gathering it)."""
    tensors = {}
    for name, p in zip(trainer.names, trainer.trainable):
        state = trainer.optimizer.state.get(p, {})
        for key in sorted(state):
            tensors[f"{name}::{key}"] = whole(torch.as_tensor(state[key])).detach().cpu().contiguous()
    return tensors


def load_weights(trainer) -> Path | None:
    """Put the latest checkpoint's adapter (or transformer) and state in ``trainer`` (before the
    model is wrapped); returns its folder (None without one) for :func:`load_optimizer_state`."""
    found = list_checkpoints(trainer)
    if not found:
        return None
    folder = found[-1]
    state = json.loads((folder / "state.json").read_text())
    ours = trainer.settings.resumable_fields()
    differ = sorted(k for k in ours if state["settings"].get(k) != ours[k])
    if differ:
        raise AnchorDreamError(
            f"checkpoint {folder} was trained with other settings ({', '.join(differ)}); "
            "give train.output a new folder or pass --restart to start over")
    fingerprint = (state.get("base_fingerprint") if trainer.full
                   else read_adapter_config(folder / "adapter")["base_fingerprint"])
    if fingerprint != trainer.backbone.fingerprint:
        raise AnchorDreamError(f"checkpoint {folder} was trained on another base model; "
                               "give train.output a new folder or pass --restart")
    if trainer.full:
        _load_transformer(trainer, folder)
    else:
        _load_adapter(trainer, folder)
    trainer.step, trainer.losses, trainer.seconds = state["step"], list(state["losses"]), state["seconds"]
    return folder


def _load_adapter(trainer, folder: Path) -> None:
    from peft.utils import set_peft_model_state_dict

    set_peft_model_state_dict(trainer.transformer, read_weights(folder / "adapter" / "lora.safetensors"),
                              adapter_name=ADAPTER)
    modules = read_weights(folder / "adapter" / "modules.safetensors")
    if set(modules) != set(fully_trained_state(trainer.transformer)):
        raise AnchorDreamError(f"checkpoint {folder} does not fit this model's anchor layout; pass --restart")
    trainer.transformer.load_state_dict(modules, strict=False)


def _load_transformer(trainer, folder: Path) -> None:
    weights = {}
    for path in sorted((folder / "transformer").glob("*.safetensors")):   # save_pretrained may shard
        try:
            weights.update(load_file(str(path)))
        except (SafetensorError, OSError) as exc:
            raise AnchorDreamError(f"{path} is damaged or incomplete ({exc}); pass --restart to start over") from None
    own = trainer.transformer.state_dict()
    if set(weights) != set(own) or any(weights[k].shape != own[k].shape for k in own):
        raise AnchorDreamError(f"checkpoint {folder} does not fit this model's architecture; pass --restart")
    trainer.transformer.load_state_dict(weights)


def load_optimizer_state(trainer, folder: Path) -> None:
    """AdamW's state from checkpoint ``folder``, placed as each (prepared) parameter is."""
    tensors = load_file(str(folder / "optimizer.safetensors"))
    for name, p in zip(trainer.names, trainer.trainable):
        own = {key.split("::", 1)[1]: v for key, v in tensors.items() if key.split("::", 1)[0] == name}
        if own:
            trainer.optimizer.state[p] = {k: v if k == "step" else like(v, p) for k, v in own.items()}


def publish(target: Path, source: Path) -> None:
    """A copy of the checkpoint's adapter at ``target`` (what ``backbone.lora`` points at)."""
    with atomic.replacing_dir(target) as tmp:
        shutil.copytree(source, tmp, dirs_exist_ok=True)


def publish_model(target: Path, base: Path, transformer: Path) -> None:
    """The model folder ``base`` with the checkpoint's ``transformer`` folder in place of its own,
    at ``target`` (what ``backbone.model`` points at). Its other components are copied, not linked:
    a later write into the base folder must not change a trained model."""
    index = json.loads((base / "model_index.json").read_text())
    index["transformer"] = ["anchordream_cosmos", "AnchoredCosmosTransformer3DModel"]
    with atomic.replacing_dir(target) as tmp:
        for name in COMPONENTS:
            shutil.copytree(transformer if name == "transformer" else base / name, tmp / name)
        atomic.write_json(tmp / "model_index.json", index)
