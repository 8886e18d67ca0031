"""The ``lift`` demo: fresh robosuite Lift seeds and the model trained here, through the whole pipeline.

``anchordream demo --task lift`` records scripted Lift demos the
model never saw (episode seeds from :data:`FIRST_SEED` on; the cube within +-10 cm, agentview
at 96x96, 5 fps), writes a manifest beside them and hands it to the demo command, which runs
expand -> render -> generate -> write. The model is the one committed in ``models/lift``:
trained from scratch on this CPU by ``benchmarks/validity.py`` (its README says the command),
a linear patch autoencoder and a 6-block anchored Cosmos transformer (transformer patch 2,
9-frame windows, the cube's latent positions weighted up in the loss, then trained on with the
key-state ghost in its renders): it paints the scene, the robot where the render puts it and,
coarsely, a red cube where the gripper will take it (4.3 cm off at the first frame, 2.5 cm at
the grasp; its README and ``docs/validity/report.md`` have the figures). The manifest renders as
the model was trained (:func:`trained_ghost`).
"""

from __future__ import annotations

import json
from importlib.resources import files
from pathlib import Path

import yaml

from anchordream.errors import AnchorDreamError

#: the first episode seed of the demo's recordings: the benchmark's training seeds are 0..49
FIRST_SEED = 1000
SIZE = 96
EVERY = 4   # 5 fps at robosuite's 20 Hz control
#: how the demo's dataset encodes its videos (output.params.video)
VIDEO = {"codec": "h264", "pix_fmt": "yuv444p", "crf": 10}


def model_folder() -> Path:
    """The committed Lift model (a diffusers-format Cosmos-Predict2 folder)."""
    folder = Path(str(files("anchordream_robosuite").joinpath("models", "lift")))
    if not (folder / "model_index.json").is_file():
        raise AnchorDreamError(f"the Lift model is missing from {folder}; reinstall anchordream-robosuite or "
                               "train it again with the command in its README.md")
    return folder


def manifest(model: Path | None, per_seed: int, table_height: float) -> dict:
    """The demo's task manifest, paths relative to its folder (a starting point for your own;
    ``benchmarks/validity.py`` trains and measures on the same one)."""
    return {
        "version": 1, "name": "robosuite-lift-demo", "task": "lift the red cube",
        "seed": {"reader": "lerobot", "path": "seed/lerobot",
                 "params": {"cameras": {"agentview": "observation.images.agentview"}}},
        "embodiment": {"name": "panda"},
        "cameras": [{"name": "agentview", "calibration": "seed/cameras/agentview.yaml"}],
        "expand": {"per_seed": per_seed, "seed": 0, "operators": [
            {"name": "segment"}, {"name": "perturb_keystates", "params": {"range": 0.10, "objects": ["object0"]}},
            {"name": "stitch"}, {"name": "ik"}, {"name": "retime"},
            {"name": "feasibility", "params": {"table_height": table_height}}]},
        "render": {"renderer": "mujoco", **({"params": {"key_state_ghost": ghost}} if (ghost := trained_ghost(model)) else {})},
        "backbone": {"name": "cosmos", "model": str(model) if model else None, "params": {"device": "cpu", "safety_checker": "none",
                                                                   "max_sequence_length": 64},
                     "generation": {"window": 9, "steps": 20, "guidance": 1.0, "condition_frames": 1, "seed": 0}},
        # full-resolution colour: LeRobot's default 4:2:0 AV1 takes the red out of a cube a few
        # pixels wide at 96x96 (the lerobot writer's VideoEncoding)
        "output": {"path": "output", "params": {"video": dict(VIDEO)}},
        "execution": {"executor": "process", "workers": 2},
    }


def trained_ghost(model: Path | None) -> float:
    """The key-state ghost of the renders ``model`` was trained on (the cosmos plugin's reading of
    its config; 0 for none, or for no model yet): the demo renders as its model learnt."""
    if model is None:
        return 0.0
    from anchordream_cosmos.model_folder import trained_key_state_ghost

    return trained_key_state_ghost(model) or 0.0


def prepare(out: Path, *, seeds: int, per_seed: int, console) -> Path:
    """Record ``seeds`` fresh Lift demos into ``out/seed`` (kept when already there) and write the manifest."""
    from .record import record
    from .scene import table_height

    model = model_folder()
    seed_dir = out / "seed"
    summary = seed_dir / "record.json"
    if not (summary.is_file() and json.loads(summary.read_text()).get("recorded") == seeds):
        console.print(f"recording {seeds} scripted robosuite Lift demos to {seed_dir} (cube within +-10 cm)")
        record("Lift", seed_dir, episodes=seeds, seed=FIRST_SEED, cameras=("agentview",), width=SIZE, height=SIZE,
               placement_range=0.10, every=EVERY, log=lambda line: console.print(f"  {line}"))
    path = out / "manifest.yaml"
    text = ("# The Lift demo: `anchordream demo --task lift` recorded the seeds beside this file.\n"
            + yaml.safe_dump(manifest(model, per_seed, table_height("Lift")), sort_keys=False))
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    return path
