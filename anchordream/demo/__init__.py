"""The bundled PiPER demo: scripted seed demos, a tiny random Cosmos model, the full pipeline.

:func:`prepare` is the ``piper`` demo (registered by the core like any plugin's demo): it
writes scripted PiPER pick-and-place demos (a real LeRobot v3 dataset, joints from
trajectory IK), the cosmos backbone's example model (a tiny random Cosmos-Predict2 folder:
the real loading path, random weights, so the generated pictures are noise and the plumbing
is the real one) and a copy of the demo manifest into ``out``. Running it again reuses what
is up to date.
"""

from __future__ import annotations

import shutil
from importlib.resources import files
from pathlib import Path


def prepare(out: Path, *, seeds: int, per_seed: int, console) -> Path:
    """Write the PiPER demo's inputs into ``out``; returns its manifest."""
    from ..plugins import get_manager
    from .seed_demos import make_seed_data

    manifest = out / "manifest.yaml"
    text = files("anchordream.demo").joinpath("manifest.yaml").read_text()
    text = text.replace("per_seed: 2", f"per_seed: {per_seed}")
    if not manifest.exists() or manifest.read_text() != text:
        manifest.write_text(text)
    seed_dir, marker = out / "seed", out / "seed" / f".episodes-{seeds}"
    if not marker.exists():
        console.print(f"writing {seeds} scripted PiPER demos to {seed_dir}")
        make_seed_data(seed_dir, episodes=seeds, seed=0, fps=15)
        marker.touch()
    model_dir = out / "model"
    if not (model_dir / "model_index.json").is_file():
        console.print(f"building a tiny random Cosmos-Predict2 model in {model_dir}")
        shutil.rmtree(model_dir, ignore_errors=True)
        get_manager().get("backbone", "cosmos").load().build_example(model_dir)
    return manifest
