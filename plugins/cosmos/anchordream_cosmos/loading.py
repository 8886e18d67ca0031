"""Load a Cosmos-Predict2 Video2World model from a local diffusers-format folder, offline.

The folder holds ``model_index.json`` and the components ``text_encoder``, ``tokenizer``,
``transformer``, ``vae`` and ``scheduler``. Its transformer is either the stock
``CosmosTransformer3DModel`` (a released checkpoint; expanded here with ``anchor_init``)
or our ``AnchoredCosmosTransformer3DModel`` (saved after expansion or training, or built from
scratch). Its VAE is the class its config names, of :data:`VAE_LOADERS`: the released Wan VAE,
or the :class:`~.patch_autoencoder.PatchAutoencoder` of a model built from scratch; no other
class is imported by name from a folder. Every mismatch between components is reported by
name before any weights are used.

Weights are read from safetensors only, never from pickles (``pytorch_model.bin`` and the
like): unpickling a downloaded file can run any code in it. A component that has only a
pickle is refused with the way to convert it, and each safetensors file's header is checked
first, so a truncated download is named as such.

Weights load straight in the asked dtype, each component built empty first (diffusers'
``low_cpu_mem_usage``, transformers' default), and a stock transformer is expanded around its own
tensors (:meth:`AnchoredCosmosTransformer3DModel.from_stock`): host memory holds one copy of
each model at a time (``benchmarks/load.py`` measures it).
"""

from __future__ import annotations

from pathlib import Path

import torch
from safetensors import SafetensorError, safe_open

from anchordream import atomic
from anchordream.errors import AnchorDreamError

from .model_folder import COMPONENTS, ModelFolder
from .params import GUARDRAIL_MISSING, guardrail_missing
from .pipeline import AnchoredVideo2WorldPipeline
from .transformer import AnchoredCosmosTransformer3DModel

#: the class that reads (and re-saves) each component that has weights; the VAE's is its config's
WEIGHTED = {"text_encoder": "transformers.T5EncoderModel", "transformer": "diffusers.CosmosTransformer3DModel"}
#: a VAE config's ``_class_name`` (model_folder.VAE_CLASSES) -> the class that reads it, as the
#: pickle refusal names it
VAE_LOADERS = {"AutoencoderKLWan": "diffusers.AutoencoderKLWan",
               "PatchAutoencoder": "anchordream_cosmos.patch_autoencoder.PatchAutoencoder"}
PICKLES = (".bin", ".pt", ".pth", ".ckpt", ".pkl")


def check_folder(folder: Path) -> dict:
    """The transformer's config, after checking that every component is there and fits."""
    return ModelFolder.read(folder).transformer


def load_pipeline(folder: str | Path, *, dtype: torch.dtype = torch.float32, anchor_init: str = "copy",
                  trajectory_length: int = 512) -> AnchoredVideo2WorldPipeline:
    """The anchored pipeline on the CPU in ``dtype`` (the caller moves or offloads it)."""
    from diffusers import CosmosTransformer3DModel, FlowMatchEulerDiscreteScheduler
    from transformers import T5EncoderModel, T5Tokenizer

    folder = Path(folder)
    model = ModelFolder.read(folder)
    tcfg = model.transformer
    for name, loader in WEIGHTED.items():
        check_weights(folder / name, loader)
    vae = load_vae(folder, dtype=dtype, model=model)
    tokenizer = _load(T5Tokenizer, folder / "tokenizer")
    text_encoder = _load_weights(T5EncoderModel, folder / "text_encoder", dtype=dtype).eval()
    scheduler = _load(FlowMatchEulerDiscreteScheduler, folder / "scheduler")
    if tcfg["_class_name"] == "CosmosTransformer3DModel":
        stock = _load_weights(CosmosTransformer3DModel, folder / "transformer", torch_dtype=dtype,
                              low_cpu_mem_usage=True)
        transformer = AnchoredCosmosTransformer3DModel.from_stock(
            stock, anchor_init=anchor_init, trajectory_length=trajectory_length)
        del stock
    else:
        transformer = _load_weights(AnchoredCosmosTransformer3DModel, folder / "transformer",
                                    torch_dtype=dtype, low_cpu_mem_usage=True).eval()
    return AnchoredVideo2WorldPipeline(text_encoder, tokenizer, transformer, vae, scheduler)


def load_vae(folder: str | Path, *, dtype: torch.dtype = torch.float32, model: ModelFolder | None = None):
    """A model folder's autoencoder alone (its ``vae/``, from safetensors), as :func:`load_pipeline`
    loads it: for what only encodes and decodes."""
    folder = Path(folder)
    loader = VAE_LOADERS[(model or ModelFolder.read(folder)).vae["_class_name"]]
    check_weights(folder / "vae", loader)
    return _load_weights(_class(loader), folder / "vae", torch_dtype=dtype, low_cpu_mem_usage=True).eval()


def load_safety_checker(choice: str):
    """The checker ``safety_checker`` names: the stock Cosmos guardrail, as diffusers'
    ``Cosmos2VideoToWorldPipeline`` builds it, or None for ``none``."""
    if choice == "none":
        return None
    if guardrail_missing(choice):
        raise AnchorDreamError(GUARDRAIL_MISSING)
    from cosmos_guardrail import CosmosSafetyChecker

    return CosmosSafetyChecker()


def check_weights(component: Path, loader: str) -> None:
    """Refuse a component whose weights are only pickled, missing, or truncated safetensors."""
    files = sorted(component.glob("*.safetensors"))
    if not files:
        pickles = sorted(p.name for p in component.iterdir() if p.suffix in PICKLES)
        if pickles:
            raise AnchorDreamError(
                f"{component} has its weights only as a pickle ({', '.join(pickles)}); anchordream reads "
                "safetensors only, because unpickling a downloaded file can run code: convert it on a machine "
                f"you trust, e.g. {loader}.from_pretrained(dir).save_pretrained(dir, safe_serialization=True)")
        raise AnchorDreamError(f"{component} has no weights (*.safetensors); copy the complete checkpoint")
    for path in files:
        try:
            with safe_open(str(path), framework="pt"):
                pass
        except (SafetensorError, OSError) as exc:
            raise AnchorDreamError(f"{path} is damaged or incomplete ({exc}); copy it again from the "
                                   "checkpoint") from None


def _class(dotted: str):
    """The class ``package.module.Name`` (one of :data:`VAE_LOADERS`, never text from a folder)."""
    import importlib

    module, _, name = dotted.rpartition(".")
    return getattr(importlib.import_module(module), name)


def _load(cls, component: Path, **kwargs):
    """``cls.from_pretrained(component)``, its failure as one line that names the component."""
    try:
        return cls.from_pretrained(component, local_files_only=True, **kwargs)
    except (OSError, ValueError, RuntimeError) as exc:
        raise AnchorDreamError(f"cannot load {component}: {str(exc).splitlines()[0]}; the model folder "
                               "is damaged or from another model") from None


def _load_weights(cls, component: Path, **kwargs):
    """:func:`_load` from safetensors alone (a pickle beside them is never the one read),
    refusing weights that lack tensors the config asks for: those would be random, and
    differ in every process."""
    model, info = _load(cls, component, use_safetensors=True, output_loading_info=True, **kwargs)
    missing = sorted(info["missing_keys"])
    if missing:
        named = ", ".join(missing[:3]) + (", ..." if len(missing) > 3 else "")
        raise AnchorDreamError(
            f"{component}: its weights lack {len(missing)} tensors its config.json asks for ({named}); "
            "the config and the weights come from different models: copy both from one checkpoint")
    return model


def save_model(pipe: AnchoredVideo2WorldPipeline, folder: str | Path) -> Path:
    """Write the pipeline's five components (the anchored transformer included) as a model
    folder that :func:`load_pipeline` reads back; atomic (built beside, then renamed)."""
    return save_components({name: getattr(pipe, name) for name in COMPONENTS}, folder)


def save_components(components: dict, folder: str | Path) -> Path:
    """:func:`save_model` from the five components by name (``COMPONENTS``), no pipeline needed."""
    import diffusers

    folder = Path(folder)
    if folder.exists():
        raise AnchorDreamError(f"{folder} exists; save the model to a new folder")
    with atomic.replacing_dir(folder) as tmp:
        for name in COMPONENTS:
            components[name].save_pretrained(tmp / name)
        index = {"_class_name": "Cosmos2VideoToWorldPipeline", "_diffusers_version": diffusers.__version__,
                 **{name: [type(components[name]).__module__.split(".")[0], type(components[name]).__name__]
                    for name in COMPONENTS}}
        atomic.write_json(tmp / "model_index.json", index)
    return folder
