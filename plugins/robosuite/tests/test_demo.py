"""`anchordream demo --task lift`: fresh Lift seeds and the committed model, through the whole pipeline."""

from __future__ import annotations

import pytest

pytest.importorskip("anchordream_cosmos", reason="the cosmos plugin is not installed")


def test_the_lift_demo_runs_the_pipeline_on_fresh_seeds_with_the_committed_model(tmp_path, capsys):
    from anchordream.cli import main
    from anchordream.plugins import get_manager
    from anchordream_robosuite.demo import model_folder

    # the committed model: a complete folder, small enough to ship in the repository
    size = sum(p.stat().st_size for p in model_folder().rglob("*") if p.is_file())
    assert size < 20e6, size
    assert main(["demo", "--task", "lift", "--seeds", "1", "--per-seed", "1", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "LeRobot reads" in printed and "'panda'" in printed
    reader = get_manager().create("dataset_reader", "lerobot", cameras={"agentview": "observation.images.agentview"})
    (episode,) = reader.read(tmp_path / "output" / "dataset")
    (videos,) = reader.read_videos(tmp_path / "output" / "dataset", [0])
    video = videos["agentview"]
    assert video.shape == (len(episode), 96, 96, 3) and episode.task == "lift the red cube"
    # generated, not the render passed through: the render's background is black
    assert video.mean() > 60


def test_every_folder_of_the_committed_model_is_package_data():
    """A wheel of this plugin (a user's non-editable install) ships the model only through the
    package-data entries of pyproject.toml, one per folder: a folder added without one is dropped."""
    import tomllib
    from pathlib import Path

    from anchordream_robosuite.demo import model_folder

    root = Path(__file__).resolve().parents[1]
    declared = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    package_dir = root / "anchordream_robosuite"
    folders = {p.parent for p in model_folder().rglob("*") if p.is_file() and "__pycache__" not in p.parts}
    needed = {".".join(("anchordream_robosuite", *f.relative_to(package_dir).parts)) for f in folders}
    assert needed and all(declared.get(name) == ["*"] for name in needed), sorted(needed - set(declared))


def test_the_demo_manifest_renders_as_its_model_was_trained(tmp_path):
    """A model trained on ghosted renders (its transformer config says so, as the committed one's
    does) gets a manifest that draws its ghost; a model trained on plain renders, and a manifest
    without a model yet, draw none."""
    import json
    import shutil

    from anchordream.config import parse_manifest
    from anchordream_robosuite.demo import manifest, model_folder

    config = json.loads((model_folder() / "transformer" / "config.json").read_text())
    committed = manifest(model_folder(), 1, 0.8)
    assert committed["render"]["params"] == {"key_state_ghost": config["render_key_state_ghost"]} == {
        "key_state_ghost": 1.0}
    assert parse_manifest(committed, check_files=False).render.params["key_state_ghost"] == 1.0
    plain = tmp_path / "model"
    shutil.copytree(model_folder(), plain)
    (plain / "transformer" / "config.json").write_text(json.dumps({**config, "render_key_state_ghost": 0.0}))
    assert manifest(plain, 1, 0.8)["render"] == {"renderer": "mujoco"}
    assert manifest(None, 1, 0.8)["render"] == {"renderer": "mujoco"}
