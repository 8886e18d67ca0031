"""Two scripted Lift demos with both cameras at 64x64, recorded once per session; under
pytest-xdist (``--dist loadgroup``) every test here runs in one worker (the root conftest's
GROUPED), so once in all."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("robosuite", reason="robosuite is not installed: pip install --no-deps robosuite==1.5.2")

from anchordream_robosuite.record import DEFAULT_CAMERAS as CAMERAS  # noqa: E402


@pytest.fixture(scope="session")
def lift(tmp_path_factory):
    """The folder ``record`` wrote (Lift.hdf5, lerobot/, cameras/, record.json) and its summary."""
    from anchordream_robosuite.record import record

    out = tmp_path_factory.mktemp("robosuite") / "lift"
    summary = record("Lift", out, episodes=2, cameras=CAMERAS, width=64, height=64, log=lambda *_: None)
    return out, summary


@pytest.fixture(scope="session")
def expand_demo_0():
    """``expand_demo_0(seed_file, folder, per_seed)``: expand the recorded demo_0 ``per_seed``
    times (its cube moved by up to 5 cm) into the run folder ``folder``; returns the report."""
    return _expand_demo_0


def _expand_demo_0(seed_file, folder, per_seed: int) -> dict:
    import yaml

    from anchordream.config import load_manifest
    from anchordream.stages import RunContext
    from anchordream.stages.expand import expand

    manifest = {
        "version": 1, "name": "robosuite-lift",
        "seed": {"reader": "robomimic", "path": str(seed_file), "episodes": [0]},
        "embodiment": {"name": "panda"},
        "expand": {"per_seed": per_seed, "seed": 0, "operators": [
            {"name": "segment"},
            {"name": "perturb_keystates", "params": {"range": 0.05, "objects": ["object0"]}},
            {"name": "stitch"}, {"name": "ik"},
            {"name": "feasibility", "params": {"table_height": -0.112}}]},
        "execution": {"executor": "serial"},
        "output": {"path": str(folder)},
    }
    path = folder.parent / f"{folder.name}.yaml"
    path.write_text(yaml.safe_dump(manifest))
    return expand(RunContext.from_manifest(load_manifest(path)))
