"""Tiny model folders (built once per session), a small embodiment for FK features, and what
the training tests train on (two scripted PiPER demos, the tiny model, a manifest writer)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from safetensors.numpy import load_file

from anchordream.trajectory import Trajectory


@pytest.fixture(scope="session")
def stock_model(tmp_path_factory):
    """A released-checkpoint-shaped folder: the stock CosmosTransformer3DModel."""
    from anchordream_cosmos.tiny import build_tiny_model

    return build_tiny_model(tmp_path_factory.mktemp("models") / "stock", seed=0)


@pytest.fixture(scope="session")
def other_model(tmp_path_factory):
    """Same architecture, other random weights: 'another base model'."""
    from anchordream_cosmos.tiny import build_tiny_model

    return build_tiny_model(tmp_path_factory.mktemp("models") / "other", seed=1)


class PlanarArm:
    """Two revolute joints in the horizontal plane, 0.3 m links; enough FK for features."""

    name = "planar"
    joint_names = ["j1", "j2"]
    max_opening = 0.08

    def fk(self, q, frame="tcp"):
        a, b = q[0], q[0] + q[1]
        pose = np.eye(4)
        pose[:3, :3] = [[np.cos(b), -np.sin(b), 0], [np.sin(b), np.cos(b), 0], [0, 0, 1]]
        pose[:3, 3] = [0.3 * np.cos(a) + 0.3 * np.cos(b), 0.3 * np.sin(a) + 0.3 * np.sin(b), 0.2]
        return pose


@pytest.fixture
def arm():
    return PlanarArm()


def make_trajectory(steps: int) -> Trajectory:
    t = np.linspace(0, 1, steps)
    return Trajectory(joints=np.stack([t, 0.5 * t], axis=1), gripper=0.08 * (1 - t), fps=10,
                      embodiment="planar", id="wave")


def make_render(steps: int, views: int = 1, size: int = 32, seed: int = 0):
    rng = np.random.default_rng(seed)
    frames = [rng.integers(0, 256, (steps, size, size, 3), dtype=np.uint8) for _ in range(views)]
    return frames[0] if views == 1 else frames


#: frames per training window in the training tests
TRAIN_WINDOW = 9


def make_train_folder(root: Path, *, episodes: int = 2, size: int = 32) -> Path:
    """``root`` with ``episodes`` scripted PiPER seed demos (a ``size`` px top camera, ``seed/``)
    and the tiny model (``model/``); manifests from ``train_manifest`` go beside them."""
    from anchordream.demo.seed_demos import make_seed_data
    from anchordream_cosmos.tiny import build_tiny_model

    make_seed_data(root / "seed", episodes=episodes, seed=0, fps=8, image_size=size)
    build_tiny_model(root / "model", seed=0)
    return root


@pytest.fixture(scope="module")
def train_folder(tmp_path_factory) -> Path:
    """Two 32 px seed demos and the tiny model (``make_train_folder``), once per test module."""
    return make_train_folder(tmp_path_factory.mktemp("train"))


def train_manifest(root: Path, output: str, *, name: str | None = None, steps: int = 4, batch_size: int = 2,
                   size: int = 32, model: str = "model", cameras: dict | None = None, **params) -> Path:
    """A training manifest in ``root`` (a ``train_folder``): ``output`` is train.output, ``params``
    train.params (checkpoint_every 2 unless given); the file is ``name`` or ``<output>.yaml``."""
    manifest = {
        "version": 1, "name": "train-test", "task": "pick up the cube and place it on the target",
        "seed": {"reader": "lerobot", "path": "seed",
                 "params": {"cameras": {"top": "observation.images.top"} if cameras is None else cameras}},
        "embodiment": {"name": "piper"},
        "cameras": [{"name": "top", "width": size, "height": size, "fovy": 60,
                     "position": [0.3, 0.0, 0.8], "look_at": [0.3, 0.0, 0.0]}],
        "render": {"renderer": "mujoco"},
        "backbone": {"name": "cosmos", "model": model, "params": {"device": "cpu", "trajectory_length": 16},
                     "generation": {"window": TRAIN_WINDOW, "steps": 2, "guidance": 1.0}},
        "train": {"steps": steps, "learning_rate": 1e-3, "batch_size": batch_size, "output": output,
                  "params": {"checkpoint_every": 2, **params}},
    }
    path = root / (name or f"{output}.yaml")
    path.write_text(yaml.safe_dump(manifest))
    return path


def adapter_weights(folder: Path) -> dict[str, np.ndarray]:
    """A trained adapter's weights (LoRA and the fully trained modules) by name."""
    return {**load_file(str(folder / "lora.safetensors")), **load_file(str(folder / "modules.safetensors"))}
