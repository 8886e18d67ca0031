"""The ``robomimic`` dataset_reader: one trajectory per ``data/demo_N`` of an HDF5 file.

Demos are numbered in the numeric order of their names (demo_2 before demo_10); ``episodes``
selects them by that number, in the order given. The task text comes from
RoboCasa's per-demo ``ep_meta`` attribute (its ``lang``) when present, else from the
environment name in ``data``'s ``env_args``.

Each trajectory carries a :class:`~anchordream.recording.Recording`: the state as the arm
joints (rad) and the opening (the summed finger positions), the actions as ``action_kind``
(robosuite's OSC_POSE deltas by default, with the controller's output limits), so a LeRobot
writer writes synthetic episodes in the same action space. Object poses, where the file has
them (``obs/<object>_pos`` with ``<object>_quat``, xyzw as robosuite writes them, else the
first seven values of ``obs/object``), become key states at frame 0 (name ``start``), in the
robot's base frame when ``obs`` has ``robot0_base_pos`` / ``robot0_base_quat``, else in the
world frame. ``read_videos`` gives the ``obs/<camera>_image`` frames, flipped upright when
stored in the OpenGL convention (robosuite's default).
"""

from __future__ import annotations

import contextlib
import json
import re
from pathlib import Path

import numpy as np

from anchordream.errors import AnchorDreamError
from anchordream.geometry import quat_to_matrix
from anchordream.recording import GripperMap, JointMap, Layout, Recording, same_elements
from anchordream.trajectory import KeyState, Trajectory

from .params import ReaderParams, parse_key


def _demo_number(name: str) -> int:
    m = re.search(r"(\d+)$", name)
    return int(m.group(1)) if m else -1


def _json_attr(group, name: str, path: Path) -> dict:
    """The JSON object in attribute ``name`` of ``group`` ({} when absent or empty)."""
    text = group.attrs.get(name)
    where = f"{path}: the {name} attribute of {group.name}"
    if text is None:
        return {}
    if not isinstance(text, (str, bytes)):
        raise AnchorDreamError(f"{where} is {text!r}, not JSON text; fix it or delete the attribute")
    if not text.strip():
        return {}
    try:
        value = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise AnchorDreamError(f"{where} is not valid JSON ({exc}); fix it or delete the attribute") from None
    if not isinstance(value, dict):
        raise AnchorDreamError(f"{where} is {value!r:.60}, not a JSON object; fix it or delete the attribute")
    return value


class RobomimicReader:
    name = "robomimic"
    Params = ReaderParams

    def __init__(self, **params):
        # the registry validated these against Params before building (Component.create)
        self.params = ReaderParams.model_construct(**params)

    def _obs(self, demo, ref: str, path: Path, name: str) -> np.ndarray:
        key, part = parse_key(ref)
        obs = demo.get("obs")
        if obs is None or key not in obs:
            have = ", ".join(obs.keys()) if obs is not None else "(no obs group)"
            raise AnchorDreamError(f"{path}: data/{name}/obs has no {key!r}; its observation keys: "
                                   f"{have}; fix seed.params in the manifest")
        values = np.asarray(obs[key][()], dtype=np.float64)
        return (values if values.ndim == 2 else values.reshape(len(values), -1))[:, part]

    @contextlib.contextmanager
    def _demos(self, path: Path):
        """The open file's ``data`` group and its demo names in numeric order."""
        import h5py

        try:
            f = h5py.File(path, "r")
        except OSError as exc:
            raise AnchorDreamError(f"cannot open {path} as HDF5 ({exc}); point seed.path at a "
                                   "robomimic .hdf5 file") from None
        with f:
            if "data" not in f:
                raise AnchorDreamError(f"{path} has no 'data' group; not a robomimic dataset")
            names = sorted(f["data"].keys(), key=_demo_number)
            if not names:
                raise AnchorDreamError(f"{path} has no demos under data/")
            yield f["data"], names

    @staticmethod
    def _pick(names: list[str], episodes: list[int] | None, path: Path) -> list[int]:
        if episodes is not None:
            bad = [i for i in episodes if not 0 <= i < len(names)]
            if bad:
                raise AnchorDreamError(f"seed.episodes: {bad} not in {path} (it has demos 0..{len(names) - 1}, "
                                       "in the numeric order of their names)")
            return list(episodes)
        return list(range(len(names)))

    def recording(self, demo, name: str, path: Path, n_joints: int) -> Recording:
        p = self.params
        names = [f"joint_{i}" for i in range(n_joints)] + (["gripper"] if p.gripper else [])
        state = Layout(feature="observation.state", names=names, joints=list(range(n_joints)),
                       joint_maps=[JointMap(feature=str(i)) for i in range(n_joints)],
                       gripper=n_joints if p.gripper else None,
                       gripper_map=GripperMap(feature=str(n_joints), unit="m") if p.gripper else None,
                       fill=[0.0] * len(names))
        extra = {}
        if p.actions is not None and p.actions in demo:
            width = int(np.prod(demo[p.actions].shape[1:]))
            if p.action_kind in ("osc_pose", "delta_ee", "absolute_ee"):
                if width < 6:
                    raise AnchorDreamError(f"{path}: data/{name}/{p.actions} has {width} values per step; "
                                           f"{p.action_kind} actions have 6 pose values (and a gripper)")
                anames = ["x", "y", "z", "rx", "ry", "rz"] if p.action_kind == "absolute_ee" else \
                    ["dx", "dy", "dz", "drx", "dry", "drz"]
                anames += ["gripper" if i == 6 else f"a{i}" for i in range(6, width)]
                gripper = (GripperMap(feature="gripper", range=[-1.0, 1.0], max_opening=1.0)
                           if p.action_kind == "osc_pose" else state.gripper_map) if width > 6 else None
                action = Layout(feature="action", names=anames, gripper=6 if width > 6 else None,
                                gripper_map=gripper, fill=[0.0] * width)
            else:
                action = same_elements(state, [f"a{i}" for i in range(width)], "action", None)
            extra = {"action": action, "action_kind": p.action_kind}
        return Recording(format="robomimic", fps=p.fps, state=state, action_lag=1,
                         osc_position_max=p.osc_position_max, osc_rotation_max=p.osc_rotation_max,
                         cameras=self._cameras(demo), source=str(path), **extra)

    def _cameras(self, demo) -> dict[str, str]:
        if self.params.cameras is not None:
            return dict(self.params.cameras)
        obs = demo.get("obs")
        return {k.removesuffix("_image"): k for k in (obs.keys() if obs is not None else [])
                if k.endswith("_image") and obs[k].ndim == 4}

    def _objects(self, demo, path: Path, name: str) -> list[KeyState]:
        """Each object's pose at frame 0 as a key state (base frame where the file says where it is)."""
        obs = demo.get("obs")
        if obs is None:
            return []
        wanted = self.params.objects
        if wanted is None:
            wanted = {k.removesuffix("_pos"): k.removesuffix("_pos") for k in obs
                      if k.endswith("_pos") and f"{k.removesuffix('_pos')}_quat" in obs
                      and not k.startswith("robot")}
        poses = {}
        for obj, prefix in wanted.items():
            if f"{prefix}_pos" not in obs or f"{prefix}_quat" not in obs:
                raise AnchorDreamError(f"{path}: data/{name}/obs has no {prefix}_pos / {prefix}_quat for "
                                       f"object {obj!r}; fix seed.params.objects")
            poses[obj] = (obs[f"{prefix}_pos"][0], obs[f"{prefix}_quat"][0])
        if not poses and "object" in obs and obs["object"].shape[-1] >= 7:
            poses["object"] = (obs["object"][0, :3], obs["object"][0, 3:7])
        base = np.eye(4)
        if "robot0_base_pos" in obs and "robot0_base_quat" in obs:
            base = _pose(obs["robot0_base_pos"][0], obs["robot0_base_quat"][0])
        inv = np.linalg.inv(base)
        return [KeyState(0, "start", tuple(map(tuple, (inv @ _pose(pos, quat)).tolist())), obj)
                for obj, (pos, quat) in poses.items()]

    def read(self, path: str | Path, episodes: list[int] | None = None) -> list[Trajectory]:
        path = Path(path)
        with self._demos(path) as (data, names):
            env = _json_attr(data, "env_args", path).get("env_name", "")
            p = self.params
            out = []
            for i in self._pick(names, episodes, path):
                name = names[i]
                demo = data[name]
                joints = self._obs(demo, p.joints, path, name)
                if p.gripper:
                    grip = np.abs(self._obs(demo, p.gripper, path, name)).sum(axis=1) * p.gripper_scale
                else:
                    grip = np.zeros(len(joints))
                if len(joints) == 0:
                    raise AnchorDreamError(f"{path}: data/{name} is empty; leave it out with seed.episodes")
                meta = _json_attr(demo, "ep_meta", path)
                out.append(Trajectory(
                    joints=joints, gripper=grip, fps=p.fps, embodiment="", task=meta.get("lang", env),
                    id=name, key_states=self._objects(demo, path, name),
                    recording=self.recording(demo, name, path, joints.shape[1]),
                    provenance={"dataset": str(path), "episode": i, "demo": name, "reader": "robomimic"}))
            return out

    def read_actions(self, path: str | Path, episodes: list[int] | None = None) -> list[np.ndarray]:
        """Per demo (the order of :meth:`read`), its recorded (T, d) actions."""
        path = Path(path)
        key = self.params.actions
        with self._demos(path) as (data, names):
            out = []
            for i in self._pick(names, episodes, path):
                if key is None or key not in data[names[i]]:
                    raise AnchorDreamError(f"{path}: data/{names[i]} has no {key!r} dataset; set "
                                           "seed.params.actions to the one holding the actions")
                out.append(np.asarray(data[names[i]][key][()], np.float64))
            return out

    def read_videos(self, path: str | Path, episodes: list[int] | None = None,
                    cameras: list[str] | None = None) -> list[dict[str, np.ndarray]]:
        """Per demo (the order of :meth:`read`), {camera: (T, H, W, 3) uint8}, upright."""
        path = Path(path)
        with self._demos(path) as (data, names):
            out = []
            for i in self._pick(names, episodes, path):
                demo = data[names[i]]
                mapped = self._cameras(demo)
                chosen = list(mapped) if cameras is None else cameras
                if not chosen:
                    raise AnchorDreamError(f"{path}: data/{names[i]}/obs has no <camera>_image; map "
                                           "seed.params.cameras {camera: obs key}")
                views = {}
                for cam in chosen:
                    if cam not in mapped or mapped[cam] not in demo["obs"]:
                        raise AnchorDreamError(f"{path}: data/{names[i]} has no image of camera {cam!r} "
                                               f"(cameras: {', '.join(mapped) or 'none'}); fix seed.params.cameras")
                    frames = np.asarray(demo["obs"][mapped[cam]][()], np.uint8)
                    views[cam] = np.ascontiguousarray(frames[:, ::-1]) if self.params.image_convention == "opengl" \
                        else frames
                out.append(views)
            return out


def _pose(pos, quat_xyzw) -> np.ndarray:
    x, y, z, w = np.asarray(quat_xyzw, np.float64)
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(np.array([w, x, y, z]) / np.linalg.norm([w, x, y, z]))[0]
    T[:3, 3] = np.asarray(pos, np.float64)
    return T
