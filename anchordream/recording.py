"""How a seed dataset recorded its robot: units, signs and offsets, and what its actions mean.

A recorded state vector holds the arm joints in the recorder's units (radians, degrees,
the PiPER SDK's millidegrees), perhaps with flipped signs or zero offsets, and the gripper as
whatever the recorder measured (0..100 on an SO-101, micrometres on a PiPER). Trajectories
hold radians and metres of opening; :class:`Recording` is the map between the two, kept with
every trajectory read from a dataset (and every one expanded from it) so the writer writes
synthetic episodes in the seed's own units, names and action space.

Per joint ``q_rad = sign * value * unit_scale + offset``; the gripper ``opening =
(value - lo) / (hi - lo) * max_opening`` for a ``range [lo, hi]``, or ``value * unit_scale``
for a length unit. :class:`RecordingSpec` is what a person writes (the embodiment
descriptor's ``recording:`` key, the readers' parameters); readers resolve it against a
dataset's feature names into a :class:`Recording`.

Action kinds (``action_kind``):

- ``absolute_joints``: the commanded joints (and gripper), ``state[t + lag]`` in the action's
  own units and signs;
- ``delta_joints``: ``q[t + 1] - q[t]`` per joint in the action's units, then the gripper;
- ``absolute_ee``: the TCP pose ``[x, y, z, rx, ry, rz]`` (metres, axis-angle, base frame) of
  ``t + 1``, then the gripper in the state's units;
- ``delta_ee``: ``p[t + 1] - p[t]`` and the axis-angle of ``R[t + 1] R[t]^T``, then the gripper;
- ``osc_pose``: robosuite's OSC_POSE input, ``delta_ee`` divided by the controller's output
  limits (``osc_position_max`` metres, ``osc_rotation_max`` radians) and clipped to [-1, 1],
  then the gripper command (-1 open, +1 close).

This module is light (numpy and pydantic only): ``anchordream validate`` checks the specs.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from .errors import AnchorDreamError
from .geometry import matrix_to_quat, quat_to_matrix

#: joint units -> radians
JOINT_UNITS = {"rad": 1.0, "deg": math.pi / 180, "millideg": math.pi / 180e3}
#: gripper length units -> metres
LENGTH_UNITS = {"m": 1.0, "mm": 1e-3, "um": 1e-6}
ActionKind = Literal["absolute_joints", "delta_joints", "absolute_ee", "delta_ee", "osc_pose"]
ACTION_KINDS: tuple[str, ...] = ActionKind.__args__
#: how far ahead a recorded absolute action may lead the state (teleop leaders run ahead)
MAX_LAG = 3


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class JointMap(_Strict):
    """One recorded joint: ``q_rad = sign * value * unit_scale + offset``."""

    feature: str = Field(description="element name in the vector's LeRobot `names` (or an index)")
    unit: Literal["rad", "deg", "millideg"] = "rad"
    sign: Literal[1, -1] = 1
    offset: float = Field(0.0, description="radians added after the unit and sign")

    def to_rad(self, values: np.ndarray) -> np.ndarray:
        return self.sign * np.asarray(values, np.float64) * JOINT_UNITS[self.unit] + self.offset

    def from_rad(self, q: np.ndarray) -> np.ndarray:
        return (np.asarray(q, np.float64) - self.offset) / (self.sign * JOINT_UNITS[self.unit])

    def delta_from_rad(self, dq: np.ndarray) -> np.ndarray:
        return np.asarray(dq, np.float64) / (self.sign * JOINT_UNITS[self.unit])


class GripperMap(_Strict):
    """The recorded gripper: a ``range`` mapped linearly onto [0, max_opening], or a length unit."""

    feature: str
    range: Annotated[list[float], Field(min_length=2, max_length=2)] | None = Field(
        None, description="recorded [closed, open] values, mapped onto [0, max_opening]")
    unit: Literal["m", "mm", "um"] | None = Field(None, description="the value is the opening in this unit")
    max_opening: float | None = Field(None, gt=0, description="metres; default: the embodiment's")

    @model_validator(mode="after")
    def _one_form(self) -> GripperMap:
        if (self.range is None) == (self.unit is None):
            raise ValueError("give the gripper either a range [closed, open] or a unit (m, mm, um)")
        if self.range is not None and self.range[0] == self.range[1]:
            raise ValueError("the gripper range needs two different values")
        return self

    def _span(self) -> tuple[float, float]:
        if self.max_opening is None:
            raise AnchorDreamError(f"gripper {self.feature!r} is mapped by range but no max_opening is known; "
                                   "give the gripper mapping a max_opening (metres) or use an embodiment "
                                   "with a gripper")
        lo, hi = self.range
        return lo, (hi - lo) / self.max_opening

    def to_m(self, values: np.ndarray) -> np.ndarray:
        values = np.asarray(values, np.float64)
        if self.unit is not None:
            return values * LENGTH_UNITS[self.unit]
        lo, per_m = self._span()
        return (values - lo) / per_m

    def from_m(self, opening: np.ndarray) -> np.ndarray:
        opening = np.asarray(opening, np.float64)
        if self.unit is not None:
            return opening / LENGTH_UNITS[self.unit]
        lo, per_m = self._span()
        return opening * per_m + lo


class RecordingSpec(_Strict):
    """What a person declares about a recorder (the descriptor's ``recording:`` key)."""

    robot_type: str | None = Field(None, description="LeRobot robot_type the recorder writes")
    fps: float | None = Field(None, gt=0)
    state: str = Field("observation.state", description="feature holding the joints and gripper")
    action: str | None = Field("action", description="feature holding the actions; null: none")
    action_kind: Literal[ActionKind, "infer"] = "infer"
    joints: list[JointMap] = Field(min_length=1, description="in the embodiment's joint order")
    action_joints: list[JointMap] | None = Field(
        None, description="the action's own joint map (units, signs) when it differs from the state's")
    gripper: GripperMap | None = None
    action_gripper: GripperMap | None = None
    osc_position_max: float = Field(0.05, gt=0, description="osc_pose: metres per unit input")
    osc_rotation_max: float = Field(0.5, gt=0, description="osc_pose: radians per unit input")


class Layout(_Strict):
    """One recorded vector: its feature, element names, and which elements are joints and gripper."""

    feature: str
    names: list[str]
    joints: list[int] = Field(default_factory=list, description="index of each arm joint's element")
    joint_maps: list[JointMap] = Field(default_factory=list)
    gripper: int | None = None
    gripper_map: GripperMap | None = None
    fill: list[float] = Field(default_factory=list, description="values for the other elements (the seed's first)")


class Recording(_Strict):
    """A dataset's recording, resolved: what the writer needs to write in the seed's space."""

    format: str = Field(description="the reader that read it: lerobot, robomimic")
    robot_type: str | None = None
    fps: float
    state: Layout
    action: Layout | None = None
    action_kind: ActionKind | None = None
    action_lag: int = Field(1, ge=0, description="absolute_joints: action[t] = state[t + lag]")
    action_fit: dict[str, float] = Field(default_factory=dict,
                                         description="RMS residual of each candidate kind (rad or m)")
    osc_position_max: float = 0.05
    osc_rotation_max: float = 0.5
    cameras: dict[str, str] = Field(default_factory=dict, description="camera -> image feature")
    source: str | None = Field(None, description="the seed dataset's path")

    def to_json(self) -> dict[str, Any]:
        return self.model_dump(mode="json")

    # -- state -------------------------------------------------------------------------
    def decode_state(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return decode(self.state, values)

    def encode_state(self, q: np.ndarray, gripper: np.ndarray) -> np.ndarray:
        return encode(self.state, q, gripper)

    # -- action ------------------------------------------------------------------------
    def encode_action(self, q: np.ndarray, gripper: np.ndarray, tcp: np.ndarray | None = None) -> np.ndarray:
        """The (T, width) actions of a trajectory, in this recording's action space; ``tcp``
        (T, 4, 4) TCP poses for the end-effector kinds."""
        if self.action is None or self.action_kind is None:
            raise AnchorDreamError("the seed recording has no action feature to write")
        q, gripper = np.asarray(q, np.float64), np.asarray(gripper, np.float64)
        kind, lay = self.action_kind, self.action
        if kind == "absolute_joints":
            ahead = np.minimum(np.arange(len(q)) + self.action_lag, len(q) - 1)
            return encode(lay, q[ahead], gripper[ahead])
        nxt = np.minimum(np.arange(len(q)) + 1, len(q) - 1)
        if kind == "delta_joints":
            out = encode(lay, q[nxt], gripper[nxt])
            for j, (i, m) in enumerate(zip(lay.joints, lay.joint_maps)):
                out[:, i] = m.delta_from_rad(q[nxt, j] - q[:, j])
            return out
        if tcp is None:
            raise AnchorDreamError(f"writing {kind} actions needs the embodiment's TCP poses")
        width = len(lay.names)
        if width < 6:
            raise AnchorDreamError(f"{kind} actions need 6 pose values but {lay.feature!r} has {width}")
        out = np.tile(np.asarray(lay.fill or [0.0] * width, np.float64), (len(q), 1))
        if kind == "absolute_ee":
            out[:, :3] = tcp[nxt, :3, 3]
            out[:, 3:6] = rotvec(tcp[nxt, :3, :3])
        else:
            out[:, :3], out[:, 3:6] = ee_deltas(tcp)
            if kind == "osc_pose":
                out[:, :3] = np.clip(out[:, :3] / self.osc_position_max, -1, 1)
                out[:, 3:6] = np.clip(out[:, 3:6] / self.osc_rotation_max, -1, 1)
        if lay.gripper is not None:
            out[:, lay.gripper] = (gripper_command(gripper) if kind == "osc_pose"
                                   else lay.gripper_map.from_m(gripper[nxt]))
        return out


def decode(lay: Layout, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, d) recorded values -> (T, n) radians, (T,) metres of opening."""
    values = np.asarray(values, np.float64).reshape(len(values), -1)
    q = np.stack([m.to_rad(values[:, i]) for i, m in zip(lay.joints, lay.joint_maps)], axis=1)
    grip = lay.gripper_map.to_m(values[:, lay.gripper]) if lay.gripper is not None else np.zeros(len(values))
    return q, grip


def encode(lay: Layout, q: np.ndarray, gripper: np.ndarray) -> np.ndarray:
    """(T, n) radians and (T,) metres -> (T, d) values in the layout's units."""
    q = np.asarray(q, np.float64)
    if q.shape[1] != len(lay.joints):
        raise AnchorDreamError(f"{q.shape[1]} joints to write but the recording of {lay.feature!r} maps "
                               f"{len(lay.joints)}; write with the embodiment the seeds were read with")
    out = np.tile(np.asarray(lay.fill or [0.0] * len(lay.names), np.float64), (len(q), 1))
    for j, (i, m) in enumerate(zip(lay.joints, lay.joint_maps)):
        out[:, i] = m.from_rad(q[:, j])
    if lay.gripper is not None:
        out[:, lay.gripper] = lay.gripper_map.from_m(gripper)
    return out


def element_index(names: list[str], ref: str, feature: str) -> int:
    """Index of element ``ref`` (a name, or a number) in a vector named ``names``."""
    if ref in names:
        return names.index(ref)
    if ref.lstrip("-").isdigit() and -len(names) <= int(ref) < len(names):
        return int(ref) % len(names)
    raise AnchorDreamError(f"{feature!r} has no element {ref!r}; its elements: {', '.join(names)}; "
                           "name one of them in the recording's joints / gripper")


def layout(feature: str, names: list[str], joints: list[JointMap], gripper: GripperMap | None,
           first: np.ndarray | None = None) -> Layout:
    """A :class:`Layout` of ``feature`` with its elements resolved by name."""
    idx = [element_index(names, m.feature, feature) for m in joints]
    g = element_index(names, gripper.feature, feature) if gripper else None
    used = [*idx, *([g] if g is not None else [])]
    if len(set(used)) != len(used):
        raise AnchorDreamError(f"the recording maps one element of {feature!r} twice: "
                               f"{[names[i] for i in used]}; map each joint to its own element")
    fill = [0.0] * len(names) if first is None else [float(v) for v in np.asarray(first).reshape(-1)]
    return Layout(feature=feature, names=list(names), joints=idx, joint_maps=list(joints), gripper=g,
                  gripper_map=gripper, fill=fill)


def infer_action(state: Layout, action_names: list[str], episodes: list[tuple[np.ndarray, np.ndarray]],
                 action_feature: str, action_gripper: GripperMap | None = None
                 ) -> tuple[str, int, Layout, dict[str, float]]:
    """The joint-space kind, lag and per-joint signs that best explain recorded actions.

    ``episodes``: per episode (recorded state (T, d), recorded action (T, a)). Candidates are
    absolute joints leading the state by 0..MAX_LAG frames (each joint's sign fitted) and
    joint deltas; the fit is the RMS joint residual in radians. End-effector kinds need the
    robot's FK and are declared, not inferred.
    """
    if not all(name in action_names for name in (state.names[i] for i in state.joints)) \
            and len(action_names) != len(state.names):
        raise AnchorDreamError(f"cannot infer what {action_feature!r} holds: its elements "
                               f"({', '.join(action_names)}) are not the state's; declare action_kind")
    lay = same_elements(state, action_names, action_feature, action_gripper)
    fits: dict[str, float] = {}
    best: tuple[float, str, int, list[int]] = (math.inf, "", 0, [])
    decoded = []
    for s, a in episodes:
        q, _ = decode(state, s)
        raw = np.stack([m.to_rad(np.asarray(a, np.float64)[:, i]) - m.offset
                        for i, m in zip(lay.joints, lay.joint_maps)], axis=1)
        decoded.append((q, raw))
    for lag in range(MAX_LAG + 1):
        per_joint = np.zeros((2, len(lay.joints)))
        count = 0
        for q, raw in decoded:
            n = len(q) - lag
            if n <= 0:
                continue
            for k, sign in enumerate((1, -1)):
                per_joint[k] += ((sign * raw[:n] + _offsets(lay) - q[lag:]) ** 2).sum(axis=0)
            count += n
        if count == 0:
            continue
        signs = [1 if per_joint[0, j] <= per_joint[1, j] else -1 for j in range(len(lay.joints))]
        rms = math.sqrt(per_joint.min(axis=0).sum() / (count * len(lay.joints)))
        fits[f"absolute_joints_lag{lag}"] = rms
        if rms < best[0]:
            best = (rms, "absolute_joints", lag, signs)
    sq, count = 0.0, 0
    for q, raw in decoded:
        sq += float(((raw[:-1] - (q[1:] - q[:-1])) ** 2).sum())
        count += (len(q) - 1) * len(lay.joints)
    if count:
        fits["delta_joints"] = math.sqrt(sq / count)
        if fits["delta_joints"] < best[0]:
            best = (fits["delta_joints"], "delta_joints", 1, [1] * len(lay.joints))
    if not best[1]:
        raise AnchorDreamError(f"episodes are too short to infer what {action_feature!r} holds; declare action_kind")
    _, kind, lag, signs = best
    maps = [m.model_copy(update={"sign": m.sign * s}) for m, s in zip(lay.joint_maps, signs)]
    return kind, lag, lay.model_copy(update={"joint_maps": maps}), fits


def _offsets(lay: Layout) -> np.ndarray:
    return np.array([m.offset for m in lay.joint_maps])


def same_elements(state: Layout, action_names: list[str], feature: str,
                   gripper: GripperMap | None) -> Layout:
    """The action laid out like the state: the same element names, else the same positions."""
    by_name = all(state.names[i] in action_names for i in state.joints)
    pick = (lambda i: action_names.index(state.names[i])) if by_name else (lambda i: i)
    g = None
    if gripper is not None:
        g = element_index(action_names, gripper.feature, feature)
    elif state.gripper is not None and (not by_name or state.names[state.gripper] in action_names):
        g, gripper = pick(state.gripper), state.gripper_map
    return Layout(feature=feature, names=list(action_names), joints=[pick(i) for i in state.joints],
                  joint_maps=state.joint_maps, gripper=g, gripper_map=gripper,
                  fill=[0.0] * len(action_names))


def joint_action_fit(kind: str, lag: int, state: Layout, action: Layout,
                     episodes: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """RMS joint residual (rad) of a declared joint-space action kind on recorded episodes."""
    sq, count = 0.0, 0
    for s, a in episodes:
        q, _ = decode(state, s)
        qa, _ = decode(action, a)
        if kind == "absolute_joints":
            n = len(q) - lag
            if n > 0:
                sq += float(((qa[:n] - q[lag:]) ** 2).sum())
                count += n * q.shape[1]
        else:
            dq = qa - _offsets(action)
            sq += float(((dq[:-1] - (q[1:] - q[:-1])) ** 2).sum())
            count += (len(q) - 1) * q.shape[1]
    return math.sqrt(sq / count) if count else math.nan


# -- end-effector motion ------------------------------------------------------------------
def rotvec(rotations: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations -> (N, 3) axis-angle vectors (angle in [0, pi])."""
    quat = matrix_to_quat(rotations)   # w >= 0
    w, v = quat[:, 0], quat[:, 1:]
    norm = np.linalg.norm(v, axis=1)
    angle = 2 * np.arctan2(norm, w)
    scale = np.where(norm > 1e-12, angle / np.maximum(norm, 1e-12), 2.0)   # small angles: 2 v
    return v * scale[:, None]


def rotvec_to_matrix(vectors: np.ndarray) -> np.ndarray:
    vectors = np.asarray(vectors, np.float64).reshape(-1, 3)
    angle = np.linalg.norm(vectors, axis=1)
    axis = vectors / np.maximum(angle, 1e-12)[:, None]
    quat = np.concatenate([np.cos(angle / 2)[:, None], axis * np.sin(angle / 2)[:, None]], axis=1)
    return quat_to_matrix(quat)


def ee_deltas(tcp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, the TCP's translation to the next frame and the axis-angle of
    ``R[t + 1] R[t]^T`` (base frame, as robosuite's OSC applies a delta); zero at the end."""
    tcp = np.asarray(tcp, np.float64)
    dpos, drot = np.zeros((len(tcp), 3)), np.zeros((len(tcp), 3))
    if len(tcp) > 1:
        dpos[:-1] = tcp[1:, :3, 3] - tcp[:-1, :3, 3]
        drot[:-1] = rotvec(tcp[1:, :3, :3] @ np.swapaxes(tcp[:-1, :3, :3], 1, 2))
    return dpos, drot


def gripper_command(opening: np.ndarray, tolerance: float = 1e-4) -> np.ndarray:
    """robosuite's gripper input from the opening: +1 (close) from a frame where the fingers
    start closing until they start opening again, -1 (open) otherwise."""
    opening = np.asarray(opening, np.float64)
    out = np.empty(len(opening))
    step = np.diff(opening, append=opening[-1:])
    state = 1.0 if len(opening) and opening[0] < 0.5 * opening.max() else -1.0
    for t, d in enumerate(step):
        if d < -tolerance:
            state = 1.0
        elif d > tolerance:
            state = -1.0
        out[t] = state
    return out
