"""The trajectory data model shared by every stage.

A :class:`Trajectory` holds joint positions and the gripper opening sampled at ``fps``, its
segments (free-space or object-centric), key states and provenance. End-effector poses are
derived through the embodiment's FK, never stored twice.

During expansion a trajectory may carry ``ee_path``: the (T, 4, 4) TCP poses that the
operators have planned but IK has not realised yet; its ``joints`` are then only the IK warm
start. The ``ik`` operator turns the path into joints and clears it, so a saved trajectory
never has one.

Provenance (a JSON dict) holds ``seed_id`` (the seed demo it came from), ``operators`` (the
chain, each ``{"name", "params"}`` in the order applied) and ``random_seed`` (the entropy of
the generator it was drawn with), plus what the reader recorded (dataset, episode).

``recording`` (a :class:`~anchordream.recording.Recording`, from the reader) says how the seed
dataset stored state and action: its units, signs, feature names, action kind, fps, robot
type and cameras. Operators carry it along unchanged, so the writer writes expanded
trajectories in the seed's own space.

On disk one trajectory is one safetensors file: the arrays ``joints`` (T, n) float64 and
``gripper`` (T,) float64 (opening in metres), and the rest as JSON in the file's metadata
under the key ``anchordream.trajectory`` (``recording`` only when there is one, so files
without it, older ones included, read as before). :func:`load_trajectories` reads a folder of them.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from . import atomic
from .errors import AnchorDreamError
from .recording import Recording

FORMAT_KEY = "anchordream.trajectory"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class Segment:
    """Frames ``[start, end)`` of one subtask phase.

    An ``"object"`` segment moves relative to ``object`` (its frame is the ``object_pose``
    of the key state naming the same object). ``source`` and ``source_start`` say which seed
    demo, and which frame of it, an object segment was copied from, frame for frame.
    """

    start: int
    end: int
    kind: Literal["free", "object"] = "free"
    object: str | None = None
    source: str | None = None
    source_start: int | None = None

    def __len__(self) -> int:
        return self.end - self.start


@dataclass(frozen=True)
class KeyState:
    """A named frame (a grasp, a release), with the pose (4x4, base frame) of its object."""

    frame: int
    name: str
    object_pose: tuple[tuple[float, ...], ...] | None = None
    object: str | None = None

    def pose(self) -> np.ndarray | None:
        return None if self.object_pose is None else np.array(self.object_pose, dtype=np.float64)


@dataclass
class Trajectory:
    joints: np.ndarray
    gripper: np.ndarray
    fps: float
    embodiment: str
    task: str = ""
    id: str = "trajectory"
    segments: list[Segment] = field(default_factory=list)
    key_states: list[KeyState] = field(default_factory=list)
    provenance: dict[str, Any] = field(default_factory=dict)
    ee_path: np.ndarray | None = None
    recording: Recording | None = None

    def __post_init__(self) -> None:
        self.joints = np.asarray(self.joints, dtype=np.float64)
        self.gripper = np.asarray(self.gripper, dtype=np.float64).reshape(-1)
        if self.joints.ndim != 2:
            raise AnchorDreamError(
                f"trajectory {self.id!r}: joints must be (T, n_joints), got shape {self.joints.shape}")
        if len(self.gripper) != len(self.joints):
            raise AnchorDreamError(
                f"trajectory {self.id!r}: {len(self.joints)} joint frames but {len(self.gripper)} "
                "gripper values; give one gripper opening per frame")
        if not (np.isfinite(self.joints).all() and np.isfinite(self.gripper).all()):
            raise AnchorDreamError(f"trajectory {self.id!r}: joints or gripper contain NaN/inf")
        if self.fps <= 0:
            raise AnchorDreamError(f"trajectory {self.id!r}: fps must be positive, got {self.fps}")
        if self.ee_path is not None:
            self.ee_path = np.asarray(self.ee_path, dtype=np.float64)
            if self.ee_path.shape != (len(self.joints), 4, 4):
                raise AnchorDreamError(
                    f"trajectory {self.id!r}: planned TCP path has shape {self.ee_path.shape} for "
                    f"{len(self.joints)} frames; operators that resample time (time_rescale) go "
                    "after the ik operator")

    def key_state(self, obj: str) -> KeyState | None:
        """The key state of object ``obj`` (its subtask's object frame), if any."""
        return next((k for k in self.key_states if k.object == obj), None)

    def __len__(self) -> int:
        return len(self.joints)

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (len(self) - 1) / self.fps

    def replace(self, **changes: Any) -> Trajectory:
        return replace(self, **changes)

    def with_step(self, operator: str, params: dict[str, Any]) -> dict[str, Any]:
        """Provenance with one more operator appended (operators call this)."""
        prov = json.loads(json.dumps(self.provenance))
        prov.setdefault("operators", []).append({"name": operator, "params": params})
        return prov

    # -- files ---------------------------------------------------------------------------
    def metadata(self) -> dict[str, Any]:
        return {
            "format_version": FORMAT_VERSION, "fps": self.fps, "embodiment": self.embodiment,
            "task": self.task, "id": self.id,
            "segments": [asdict(s) for s in self.segments],
            "key_states": [asdict(k) for k in self.key_states],
            "provenance": self.provenance,
            **({"recording": self.recording.to_json()} if self.recording is not None else {}),
        }

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (a ``.safetensors`` file) atomically."""
        from safetensors.numpy import save_file

        path = Path(path)
        if self.ee_path is not None:
            raise AnchorDreamError(
                f"trajectory {self.id!r} still has a planned TCP path without joints; "
                "add the ik operator to expand.operators before saving")
        with atomic.replacing(path) as tmp:
            save_file({"joints": np.ascontiguousarray(self.joints), "gripper": np.ascontiguousarray(self.gripper)},
                      str(tmp), metadata={FORMAT_KEY: json.dumps(self.metadata())})
        return path

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        from safetensors import safe_open

        path = Path(path)
        if not path.is_file():
            raise AnchorDreamError(f"trajectory file not found: {path}")
        try:
            with safe_open(str(path), framework="numpy") as f:
                meta_text = (f.metadata() or {}).get(FORMAT_KEY)
                arrays = {k: f.get_tensor(k) for k in f.keys()}
        except Exception as exc:
            raise AnchorDreamError(f"{path}: not a safetensors trajectory file ({exc})") from None
        if meta_text is None or "joints" not in arrays or "gripper" not in arrays:
            raise AnchorDreamError(f"{path}: safetensors file without anchordream trajectory data")
        meta = json.loads(meta_text)
        return cls(
            joints=arrays["joints"], gripper=arrays["gripper"], fps=meta["fps"],
            embodiment=meta["embodiment"], task=meta.get("task", ""), id=meta.get("id", path.stem),
            segments=[Segment(**s) for s in meta.get("segments", [])],
            key_states=[KeyState(frame=k["frame"], name=k["name"],
                                 object_pose=_tuple2(k.get("object_pose")), object=k.get("object"))
                        for k in meta.get("key_states", [])],
            provenance=meta.get("provenance", {}),
            recording=Recording.model_validate(meta["recording"]) if meta.get("recording") else None,
        )


def _tuple2(rows: Any) -> tuple[tuple[float, ...], ...] | None:
    return None if rows is None else tuple(tuple(float(v) for v in r) for r in rows)


def load_trajectories(folder: str | Path) -> list[Trajectory]:
    """Every trajectory file in ``folder``, sorted by file name."""
    folder = Path(folder)
    if not folder.is_dir():
        raise AnchorDreamError(f"trajectory folder not found: {folder}")
    return [Trajectory.load(p) for p in sorted(folder.glob("*.safetensors"))]


def save_trajectories(trajectories: list[Trajectory], folder: str | Path) -> list[Path]:
    folder = Path(folder)
    return [t.save(folder / f"{t.id}.safetensors") for t in trajectories]
