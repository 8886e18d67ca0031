"""LoRA adapters (PEFT) plus the fully trained anchor modules, as safetensors folders.

An adapter folder holds:
- ``adapter_config.json``: rank, alpha, target modules, the fingerprint of the base model
  it was trained on (an adapter for another base is refused by name), and the trajectory
  embedder's feature mode and padding (absent in older folders: ``opening`` and ``zero``),
  which loading the folder gives the model, since its embedder was trained with them, and
  the key-state ghost of the renders it was trained on (absent: 0, none);
- ``lora.safetensors``: the LoRA matrices (PEFT state dict, adapter name stripped);
- ``modules.safetensors``: the modules trained in full, the expanded patch embedding and
  the trajectory embedder.

Several adapters can be active at once (weighted); the fully trained modules then come from
the first one. :func:`merge_adapters` folds the active adapters into the base weights.

A folder is checked whole before any of its weights go into the model: its config's fields,
its safetensors files, and every LoRA matrix against the shape its config implies.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from anchordream import atomic
from anchordream.errors import AnchorDreamError
from anchordream.generation.features import FEATURE_MODES

from .trajectory_embedder import PADDINGS, set_embedder_mode

#: attention q/k/v/out (self and cross) and the MLP of every block
LORA_TARGETS = ["to_q", "to_k", "to_v", "to_out.0", "ff.net.0.proj", "ff.net.2"]
FULLY_TRAINED = ("patch_embed.", "trajectory_embedder.")
FORMAT = "anchordream-cosmos-lora/1"
#: adapter_config.json's fields: what each must be, and the test
FIELDS = {
    "rank": ("a positive whole number", lambda v: type(v) is int and v > 0),
    "alpha": ("a number", lambda v: type(v) in (int, float)),
    "target_modules": ("a list of module names", lambda v: isinstance(v, list) and len(v) > 0
                       and all(isinstance(m, str) for m in v)),
    "base_fingerprint": ("the base model's fingerprint", lambda v: isinstance(v, str) and len(v) > 0),
}
#: optional fields, with the value a folder without them was written with
OPTIONAL_FIELDS = {
    "trajectory_features": ("opening", f"one of {sorted(FEATURE_MODES)}", lambda v: v in FEATURE_MODES),
    "trajectory_padding": ("zero", f"one of {list(PADDINGS)}", lambda v: v in PADDINGS),
    # the renders it was trained on (anchordream.key_state_ghost; model_folder.render_problems)
    "render_key_state_ghost": (0.0, "a number in [0, 1]", lambda v: type(v) in (int, float) and 0 <= v <= 1),
}
#: the architecture fields :func:`base_fingerprint` covers
FINGERPRINT_KEYS = ("num_attention_heads", "attention_head_dim", "num_layers", "text_embed_dim", "out_channels",
                    "patch_size", "anchor_channels", "trajectory_length")
#: the frozen weights it covers
FINGERPRINT_WEIGHTS = ("transformer_blocks.0.attn1.to_q", "proj_out")


def base_fingerprint(transformer) -> str:
    """sha256 of the architecture and of two frozen weight matrices (before any LoRA)."""
    weights = [getattr(m, "base_layer", m).weight for m in map(transformer.get_submodule, FINGERPRINT_WEIGHTS)]
    return fingerprint_of(transformer.config, weights)


def fingerprint_of(config, weights: list[torch.Tensor]) -> str:
    """:func:`base_fingerprint` from a transformer config and the :data:`FINGERPRINT_WEIGHTS`."""
    digest = hashlib.sha256(json.dumps({k: config.get(k) for k in FINGERPRINT_KEYS}, default=list).encode())
    for weight in weights:
        digest.update(weight.detach().float().cpu().numpy().tobytes())
    return digest.hexdigest()


def add_lora(transformer, name: str = "default", rank: int = 16, alpha: float = 16) -> None:
    """Inject a fresh LoRA adapter (B = 0, so the model is unchanged until trained)."""
    from peft import LoraConfig

    transformer.add_adapter(LoraConfig(r=rank, lora_alpha=alpha, target_modules=LORA_TARGETS,
                                       init_lora_weights=True), adapter_name=name)


def fully_trained_state(transformer) -> dict[str, torch.Tensor]:
    return {k: v for k, v in transformer.state_dict().items()
            if k.startswith(FULLY_TRAINED) and "lora_" not in k}


def save_adapter(transformer, folder: str | Path, *, name: str = "default", fingerprint: str) -> Path:
    """Write adapter ``name`` and the fully trained modules to ``folder`` (atomically)."""
    from peft.utils import get_peft_model_state_dict

    folder = Path(folder)
    config = transformer.peft_config.get(name) if getattr(transformer, "peft_config", None) else None
    if config is None:
        raise AnchorDreamError(f"the transformer has no LoRA adapter named {name!r}")
    lora = {k: v.detach().cpu().contiguous() for k, v in
            get_peft_model_state_dict(transformer, adapter_name=name).items()}
    with atomic.replacing_dir(folder) as tmp:
        save_file(lora, str(tmp / "lora.safetensors"))
        save_file({k: v.detach().cpu().contiguous() for k, v in fully_trained_state(transformer).items()},
                  str(tmp / "modules.safetensors"))
        embedder = transformer.trajectory_embedder
        modes = {} if embedder is None else {"trajectory_features": embedder.mode,
                                             "trajectory_padding": embedder.config.padding}
        atomic.write_json(tmp / "adapter_config.json", {
            "format": FORMAT, "rank": config.r, "alpha": config.lora_alpha,
            "target_modules": sorted(config.target_modules), "base_fingerprint": fingerprint, **modes,
            "render_key_state_ghost": float(transformer.config.get("render_key_state_ghost", 0.0))})
    return folder


def load_adapter(transformer, folder: str | Path, *, name: str, fingerprint: str,
                 load_modules: bool = True) -> None:
    """Add the adapter in ``folder`` as ``name``; with ``load_modules`` also copy its fully
    trained modules into the transformer."""
    from peft import LoraConfig
    from peft.utils import get_peft_model_state_dict, set_peft_model_state_dict

    folder = Path(folder)
    files = ("adapter_config.json", "lora.safetensors", "modules.safetensors")
    missing = [f for f in files if not (folder / f).is_file()]
    if missing:
        raise AnchorDreamError(f"adapter folder {folder} is missing {', '.join(missing)}; "
                               "give a folder written by anchordream (save_adapter / train)")
    meta = read_adapter_config(folder)
    if meta["base_fingerprint"] != fingerprint:
        raise AnchorDreamError(
            f"adapter {folder} was trained on another base model (fingerprint "
            f"{meta['base_fingerprint'][:12]}, this model is {fingerprint[:12]}); "
            "load it on the model it was trained from")
    lora = read_weights(folder / "lora.safetensors")
    modules = read_weights(folder / "modules.safetensors") if load_modules else {}
    _take_trajectory_modes(transformer, folder, meta, load_modules)
    try:
        transformer.add_adapter(LoraConfig(r=meta["rank"], lora_alpha=meta["alpha"],
                                           target_modules=meta["target_modules"]), adapter_name=name)
    except ValueError as exc:   # peft: no module matches target_modules
        raise AnchorDreamError(f"adapter {folder}: {str(exc).splitlines()[0]}") from None
    expected = {k: tuple(v.shape) for k, v in get_peft_model_state_dict(transformer, adapter_name=name).items()}
    misfit = _misfit({k: tuple(v.shape) for k, v in lora.items()}, expected)
    if misfit:
        raise AnchorDreamError(
            f"adapter {folder}: lora.safetensors does not fit its adapter_config.json (rank {meta['rank']}): "
            f"{misfit}; the two come from different adapters: copy the whole folder again or retrain it")
    set_peft_model_state_dict(transformer, lora, adapter_name=name)
    if load_modules:
        own = fully_trained_state(transformer)
        bad = [k for k, v in modules.items() if k not in own or own[k].shape != v.shape]
        if bad or set(own) - set(modules):
            raise AnchorDreamError(
                f"adapter {folder}: its trained modules do not fit this model ({(bad or sorted(set(own) - set(modules)))[:3]}); "
                "it was made for another anchor layout")
        state = {k: v.to(own[k].dtype) for k, v in modules.items()}
        transformer.load_state_dict(state, strict=False)


def _take_trajectory_modes(transformer, folder: Path, meta: dict, load_modules: bool) -> None:
    """The embedder takes the modes of the adapter whose modules it loads; another adapter
    active beside it must have been trained with the same."""
    embedder = transformer.trajectory_embedder
    if embedder is None:
        return
    mode, padding = meta["trajectory_features"], meta["trajectory_padding"]
    if load_modules:
        set_embedder_mode(transformer, mode, padding)
    elif (mode, padding) != (embedder.mode, embedder.config.padding):
        raise AnchorDreamError(
            f"adapter {folder} was trained with trajectory features {mode!r}, padding {padding!r}, but the first "
            f"adapter with {embedder.mode!r}, {embedder.config.padding!r}; combine adapters trained alike")


def read_adapter_config(folder: Path) -> dict:
    """``adapter_config.json`` of an adapter folder, each of its fields checked (the optional
    ones filled in with their defaults)."""
    path = folder / "adapter_config.json"
    try:
        meta = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise AnchorDreamError(f"{path} is not valid JSON ({exc}); copy the adapter folder again or "
                               "retrain it") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        found = meta.get("format") if isinstance(meta, dict) else None
        raise AnchorDreamError(f"{folder} is not an anchordream-cosmos adapter (format {found!r})")
    for key, (what, valid) in FIELDS.items():
        if key not in meta:
            raise AnchorDreamError(f"{path} has no {key} ({what}); the folder was not written by anchordream "
                                   "(train / save_adapter) or was edited: retrain it or copy it again")
        if not valid(meta[key]):
            raise AnchorDreamError(f"{path}: {key} is {meta[key]!r}, not {what}; retrain the adapter or "
                                   "copy it again")
    for key, (default, what, valid) in OPTIONAL_FIELDS.items():
        meta.setdefault(key, default)
        if not valid(meta[key]):
            raise AnchorDreamError(f"{path}: {key} is {meta[key]!r}, not {what}; retrain the adapter or "
                                   "copy it again")
    return meta


def read_weights(path: Path) -> dict[str, torch.Tensor]:
    """The tensors of one of an adapter's safetensors files."""
    try:
        return load_file(str(path))
    except (SafetensorError, OSError) as exc:
        raise AnchorDreamError(f"{path} is damaged or incomplete ({exc}); copy the adapter folder again "
                               "or retrain it") from None


def _misfit(shapes: dict[str, tuple], expected: dict[str, tuple]) -> str | None:
    """The first way ``shapes`` differ from ``expected`` (name -> shape), or None."""
    for key in sorted(expected):
        if key not in shapes:
            return f"it has no {key}"
        if shapes[key] != expected[key]:
            return f"{key} is {list(shapes[key])}, not {list(expected[key])}"
    extra = sorted(set(shapes) - set(expected))
    return f"it has {extra[0]}, a matrix its config does not ask for" if extra else None


def merge_adapters(transformer) -> None:
    """Fold the active adapters into the base weights and drop the LoRA layers."""
    from peft.tuners.tuners_utils import BaseTunerLayer

    for module_name, module in list(transformer.named_modules()):
        if isinstance(module, BaseTunerLayer):
            module.merge(adapter_names=module.active_adapters)
            parent, _, child = module_name.rpartition(".")
            setattr(transformer.get_submodule(parent) if parent else transformer, child, module.get_base_layer())
    transformer.peft_config = {}
    transformer._hf_peft_config_loaded = False
