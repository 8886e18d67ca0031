"""Tiny model folders (built once per session) and a small embodiment for FK features."""

from __future__ import annotations

import numpy as np
import pytest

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
