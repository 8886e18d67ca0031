"""The robomimic reader against the dataset reader contract, on an HDF5 file robomimic's way."""

from __future__ import annotations

import json

import numpy as np
import pytest

import anchordream
from anchordream.testing import DatasetReaderContract

h5py = pytest.importorskip("h5py")


class TestRobomimicReader(DatasetReaderContract):
    reader_name = "robomimic"

    @pytest.fixture(scope="class")
    @classmethod
    def dataset(cls, tmp_path_factory):
        from anchordream.demo.seed_demos import scripted_demo

        emb, rng = anchordream.embodiment("piper"), np.random.default_rng(3)
        path = tmp_path_factory.mktemp("robomimic") / "demo.hdf5"
        with h5py.File(path, "w") as f:
            data = f.create_group("data")
            data.attrs["env_args"] = json.dumps({"env_name": "PickPlace"})
            for number in (0, 1):
                joints, grip, _ = scripted_demo(emb, rng, 20.0)
                demo = data.create_group(f"demo_{number}")
                demo.create_dataset("obs/robot0_joint_pos", data=joints)
                demo.create_dataset("obs/robot0_gripper_qpos", data=np.stack([grip / 2, -grip / 2], axis=1))
                demo.create_dataset("actions", data=np.zeros((len(joints), 7)))
                demo.create_dataset("obs/agentview_image", data=rng.integers(0, 255, (len(joints), 8, 8, 3),
                                                                             dtype=np.uint8))
        return path
