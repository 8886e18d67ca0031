"""The manifests we ship stay valid as the plugins evolve."""

from __future__ import annotations

from pathlib import Path

import pytest
from importlib.resources import files

from anchordream.config import check_plugins, load_manifest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("path", [ROOT / "examples/piper/manifest.yaml", ROOT / "examples/panda/manifest.yaml",
                                  ROOT / "examples/so101/manifest.yaml",
                                  Path(str(files("anchordream.demo").joinpath("manifest.yaml")))],
                         ids=["example-piper", "example-panda", "example-so101", "demo"])
def test_shipped_manifests_validate(path):
    # the data folders are the user's (or the demo's) to provide; plugins and their params are checked
    manifest = load_manifest(path, check_files=False)
    check_plugins(manifest)
    assert manifest.expand.operators and manifest.backbone.name == "cosmos"


@pytest.mark.slow
def test_the_panda_example_writes_its_dataset_in_the_demos_osc_action_space(tmp_path):
    """examples/panda/run.py end to end on the CPU (robomimic seeds -> LeRobot, about 30 s)."""
    import json
    import os
    import subprocess
    import sys

    pytest.importorskip("h5py")
    pytest.importorskip("lerobot")
    result = subprocess.run([sys.executable, str(ROOT / "examples/panda/run.py"), "--out", str(tmp_path),
                             "--episodes", "2", "--per-seed", "2"], check=False, capture_output=True, text=True, timeout=600,
                            env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")})
    assert result.returncode == 0, result.stderr[-3000:]
    info = json.loads((tmp_path / "output/dataset/meta/info.json").read_text())
    assert info["robot_type"] == "panda" and info["fps"] == 20
    assert info["features"]["action"]["names"] == ["dx", "dy", "dz", "drx", "dry", "drz", "gripper"]
