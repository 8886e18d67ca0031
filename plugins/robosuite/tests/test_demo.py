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
