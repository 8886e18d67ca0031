"""Which generated demos to trust: the robot segmenter, the consistency score and the filter.

The seed demos are scripted PiPER demos whose "real" videos show the robot where its render
draws it, over a table with a cube and a dark distractor (the robot's links are dark too),
so a segmenter trained on them can be checked on held-out frames. A backbone of the tests'
own paints the same scene around the render, or around the render mirrored (a video whose
robot is not where its trajectory says): the first must score high, the second low, and the
filter must leave the second out and say so.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from pydantic import BaseModel, ConfigDict

from anchordream import hookimpl
from anchordream.cli import main
from anchordream.generation import Backbone, GeneratedVideo, as_views

SIZE = 48
FPS = 5
EPISODES = 3
CAMERA = {"name": "front", "width": SIZE, "height": SIZE, "fovy": 50,
          "position": [0.5, 0.3, 0.35], "look_at": [0.15, 0.0, 0.15]}
#: the unet segmenter's parameters: small and quick, one episode of three held out
SEGMENTER = {"steps": 120, "batch_size": 8, "width": 6, "learning_rate": 0.01, "checkpoint_every": 60,
             "holdout": 0.34}


def scene(robot_rgb: np.ndarray, robot: np.ndarray, seed: int) -> np.ndarray:
    """Frames of the task's table (shaded, its tone a little off per ``seed``, noisy) with a red
    cube and a dark box where ``seed`` puts them, the robot's pixels drawn over them."""
    rng = np.random.default_rng(seed)
    t, h, w = robot.shape
    shade = np.linspace(0.85, 1.15, w)[None, :, None]
    table = np.clip((rng.uniform(-12, 12, 3) + (160, 125, 90)) * shade, 0, 255)
    frames = np.broadcast_to(table, (t, h, w, 3)).copy()
    r, c = rng.integers(4, h - 12, 2)
    frames[:, r:r + 6, c:c + 6] = (200, 40, 40)
    r, c = rng.integers(4, h - 12, 2)
    frames[:, r:r + 8, c:c + 5] = (45, 45, 50)
    frames = np.where(robot[..., None], robot_rgb, frames) + rng.normal(0, 6, frames.shape)
    return np.clip(frames, 0, 255).astype(np.uint8)


class PainterBackbone(Backbone):
    """Paints the seed's scene around the render; around the render mirrored for ``mirror`` ids."""

    name = "painter"

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")
        mirror: list[str] = []

    def __init__(self, embodiment=None, mirror=()):
        self.mirror = set(mirror)

    def generate(self, render, prompt, trajectory=None, settings=None, *, context=None) -> GeneratedVideo:
        views = []
        for view in as_views(render):
            if trajectory.id in self.mirror:
                view = view[:, :, ::-1]
            views.append(scene(view, view.max(axis=-1) > 0, seed=7))
        return GeneratedVideo(views=views, fps=trajectory.fps)


class PainterPlugin:
    @hookimpl
    def anchordream_register_backbones(self, register):
        register("painter", PainterBackbone)


@pytest.fixture(scope="module")
def painter():
    from anchordream.plugins import get_manager

    manager = get_manager()
    manager.register(PainterPlugin(), name="painter", distribution="tests")
    try:
        yield manager
    finally:
        manager.unregister("painter")


def write_manifest(root: Path, name: str = "manifest.yaml", **consistency) -> Path:
    manifest = {
        "version": 1, "name": "consistency-test", "task": "pick up the cube and place it on the target",
        "seed": {"reader": "lerobot", "path": "seed", "params": {"cameras": {"front": "observation.images.front"}}},
        "embodiment": {"name": "piper"}, "cameras": [CAMERA], "render": {"renderer": "mujoco"},
        "backbone": {"name": "painter", "generation": {"window": 17, "condition_frames": 1, "steps": 1}},
        "output": {"path": "out"}, "execution": {"executor": "serial"},
        "consistency": {"segmenter": "segmenter", "params": SEGMENTER, **consistency},
    }
    path = root / name
    path.write_text(yaml.safe_dump(manifest))
    return path


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    """Seed demos whose videos show the robot where its render is, and a manifest."""
    import anchordream
    from anchordream.camera import resolve_cameras
    from anchordream.config.schema import CameraConfig
    from anchordream.demo.seed_demos import scripted_demo, workspace
    from anchordream.plugins import get_manager
    from anchordream.trajectory import Trajectory

    root = tmp_path_factory.mktemp("consistency")
    robot = anchordream.embodiment("piper")
    workspace(robot)
    (camera,) = resolve_cameras([CameraConfig(**CAMERA)], robot.default_cameras)
    renderer = anchordream.renderer("mujoco", robot)
    rng = np.random.default_rng(0)
    names = [*robot.joint_names, "gripper"]
    episodes = []
    for i in range(EPISODES):
        joints, grip, _ = scripted_demo(robot, rng, FPS)
        view = renderer.render(Trajectory(joints=joints, gripper=grip, fps=FPS, embodiment="piper"), [camera])["front"]
        state = np.concatenate([joints, grip[:, None]], axis=1)
        episodes.append({"state": state, "action": np.concatenate([state[1:], state[-1:]]), "task": "pick",
                         "state_names": names, "action_names": names,
                         "videos": {"front": scene(view.rgb, view.mask, seed=i)}})
    renderer.close()
    writer = get_manager().create("dataset_writer", "lerobot", repo_id="local/consistency", overwrite=True)
    writer.write(root / "seed", iter(episodes), FPS, robot_type="piper")
    write_manifest(root)
    return root


@pytest.fixture(scope="module")
def run(root):
    from anchordream.config import load_manifest
    from anchordream.stages.context import RunContext

    return RunContext.from_manifest(load_manifest(root / "manifest.yaml"))


@pytest.fixture(scope="module")
def data(run):
    from anchordream.consistency.labels import labelled_frames

    return labelled_frames(run)


@pytest.fixture(scope="module")
def trained(root):
    """The segmenter trained by the command, as a user would."""
    assert main(["consistency", "train", str(root / "manifest.yaml")]) == 0
    return root / "segmenter"


def test_the_render_labels_the_real_robot(data):
    assert data.frames.shape[1:] == (SIZE, SIZE, 3) and len(data.ids) == EPISODES
    assert 0.1 < data.masks.mean() < 0.4   # the robot is in view, not everywhere


def test_the_segmenter_learns_the_robot_on_held_out_frames(trained, data):
    from anchordream.consistency.score import iou
    from anchordream.consistency.segmenters import build_segmenter

    segmenter = build_segmenter("unet", SEGMENTER).load(trained)
    record = json.loads((trained / "segmenter.json").read_text())
    assert record["trained_on"]["held_out"] == [data.ids[-1]] and record["steps"] == SEGMENTER["steps"]
    held = data.subset({len(data.ids) - 1})
    measured = iou(segmenter.masks(held.frames), held.masks)
    chance = iou(np.ones_like(held.masks), held.masks)   # "robot everywhere"
    assert measured == pytest.approx(record["holdout_iou"], abs=1e-3)
    assert measured > 0.6 > chance + 0.3


def test_the_score_is_high_for_a_video_and_its_own_render_and_low_for_another(trained, data):
    from anchordream.consistency.score import Scorer

    scorer = Scorer("unet", SEGMENTER, trained, "key", window=17, condition_frames=1)
    held = data.subset({len(data.ids) - 1})
    other = data.subset({0})
    own = scorer.score([held.frames], [held.masks])
    n = min(len(held), len(other))
    shuffled = scorer.score([held.frames[:n]], [other.masks[:n]])
    mirrored = scorer.score([held.frames], [held.masks[:, :, ::-1]])
    assert len(own["windows"]) == 1 + int(np.ceil((len(held) - 17) / 16)) and own["score"] == min(own["windows"])
    assert own["score"] > 0.6
    assert shuffled["score"] < own["score"] - 0.2 and mirrored["score"] < own["score"] - 0.3


def test_the_filter_drops_videos_whose_robot_is_elsewhere_and_says_so(root, trained, painter, capsys):
    manifest = write_manifest(root, "filtered.yaml", min_score=0.5)
    text = manifest.read_text().replace("name: painter", "name: painter\n  params: {mirror: [episode_000001]}")
    manifest.write_text(text)
    capsys.readouterr()
    assert main(["synthesize", str(manifest), "--stages", "render,generate,write"]) == 0
    summary = capsys.readouterr().out
    index = json.loads((root / "out" / "generated" / "index.json").read_text())
    scores = {i: e["consistency"]["score"] for i, e in index.items()}
    assert set(scores) == {f"episode_{i:06d}" for i in range(EPISODES)}
    assert scores["episode_000001"] < 0.5 <= min(scores["episode_000000"], scores["episode_000002"])
    assert (root / "out" / "generated" / "consistency.png").stat().st_size > 1000
    assert f"consistency filter: 1 dropped with consistency score < 0.5: episode_000001 " \
           f"({scores['episode_000001']:.3f})" in summary
    provenance = json.loads((root / "out" / "dataset" / "meta" / "anchordream_provenance.json").read_text())
    assert [t["id"] for t in provenance["trajectories"]] == ["episode_000000", "episode_000002"]
    assert provenance["trajectories"][0]["consistency"]["score"] == scores["episode_000000"]
    assert provenance["consistency"]["dropped"][0]["id"] == "episode_000001"
    record = json.loads((root / "out" / "pipeline.json").read_text())["stages"]["write"]
    assert record["episodes"] == 2 and [d["id"] for d in record["dropped"]] == ["episode_000001"]
    # the command scores what is not scored by this segmenter yet: here nothing
    assert main(["consistency", "score", str(manifest)]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "scored 3 videos (0 now)" in out and "with min_score 0.5: 1 dropped" in out
    # a stricter threshold re-runs only the write stage; the scores stay
    manifest.write_text(text.replace("min_score: 0.5", "min_score: 1.0"))
    assert main(["synthesize", str(manifest), "--stages", "render,generate,write"]) == 2
    err = capsys.readouterr().err
    assert "every episode scored below consistency.min_score 1" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("consistency, field, says", [
    ({"min_score": 1.5}, "consistency.min_score", "between 0 and 1"),
    ({"min_score": -0.1}, "consistency.min_score", "between 0 and 1"),
    ({"segmenter": None, "min_score": 0.5}, "consistency", "set consistency.segmenter"),
    ({"segmenter": "untrained"}, "consistency.segmenter", "anchordream consistency train"),
])
def test_bad_settings_are_one_line_naming_the_field(root, painter, capsys, consistency, field, says):
    (root / "untrained").mkdir(exist_ok=True)
    path = write_manifest(root, "bad.yaml", **consistency)
    capsys.readouterr()
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"[{field}]" in err and says in err, err


def test_without_a_segmenter_nothing_is_scored(root, painter):
    from anchordream.pipeline import Pipeline

    path = write_manifest(root, "plain.yaml")
    data = yaml.safe_load(path.read_text())
    del data["consistency"]
    data["output"]["path"] = "plain-out"
    path.write_text(yaml.safe_dump(data))
    Pipeline.from_manifest(path, stages=("render", "generate")).run(("render", "generate"))
    index = json.loads((root / "plain-out" / "generated" / "index.json").read_text())
    assert len(index) == EPISODES and not any("consistency" in e for e in index.values())
    assert not (root / "plain-out" / "generated" / "consistency.png").exists()
