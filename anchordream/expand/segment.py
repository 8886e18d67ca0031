"""``segment``: split a demo into subtasks at its gripper events (or given key states).

Each grasp (the gripper closes) and each release (it opens) is a key state whose object
frame is taken from the TCP there (see :func:`poses.object_frame`): object ``object<i>`` for
the i-th grasp, ``target<i>`` for the place of the i-th release. Around each event an
object-centric segment follows that object; free-space segments fill the gaps.

A segment lasts as long as the motion is about the object: from the last time before the
event that the TCP was away from it to the first time after that it is away again, away
meaning ``leave_height`` above the TCP's height at the event or ``leave_radius`` from it
horizontally. So a grasp keeps the lift (a transition that starts before the lift would
drag the held object along the table), a place keeps its descent, and a release keeps the
retreat of the open gripper. Each segment covers at least ``approach`` seconds before its
event and ``retreat`` after, and ends halfway to the next event at the latest.

Events are found with hysteresis on the opening (:func:`anchordream.gripper.gripper_events`),
normalised by the demo's own stroke (the opening range it uses): closed below ``close_at``,
open again above ``open_at``, each state held at least ``min_frames``. A demo whose gripper never closes falls back to one subtask at
its lowest TCP point, and says so in the report.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..errors import AnchorDreamError
from ..gripper import CLOSE_AT, MIN_FRAMES, MIN_STROKE, OPEN_AT, gripper_events
from ..trajectory import KeyState, Segment, Trajectory
from .base import ExpandContext
from .poses import object_frame, tcp_path


class KeyStateSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")
    seed: str = Field(description="seed trajectory id (e.g. episode_000003)")
    frame: int = Field(ge=0)
    name: str = Field("key", description="grasp, release, ...")
    object: str | None = Field(None, description="object name; key name + index if omitted")


class SegmentParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    close_at: float = Field(CLOSE_AT, gt=0, lt=1, description="closed below this fraction of the stroke")
    open_at: float = Field(OPEN_AT, gt=0, lt=1, description="open again above this fraction")
    min_frames: int = Field(MIN_FRAMES, ge=1, description="frames a gripper state must last to count")
    min_stroke: float = Field(MIN_STROKE, gt=0, description="metres of opening change that count as closing")
    approach: float = Field(1.0, gt=0, description="seconds before an event that follow its object")
    retreat: float = Field(0.5, ge=0, description="seconds after an event that follow its object")
    leave_height: float = Field(0.05, gt=0, description="metres above its height at the event that "
                                "the TCP has left the object (the lift after a grasp)")
    leave_radius: float = Field(0.06, gt=0, description="metres from the event's TCP position, "
                                "horizontally, that the TCP has left the object")
    key_states: list[KeyStateSpec] = Field(
        default_factory=list, description="key states per seed; replace the gripper events there")

    @model_validator(mode="after")
    def _hysteresis(self) -> SegmentParams:
        if self.open_at <= self.close_at:
            raise ValueError(f"open_at ({self.open_at}) must be above close_at ({self.close_at})")
        return self


class SegmentOperator:
    name = "segment"
    Params = SegmentParams

    def __init__(self, **params):
        self.params = SegmentParams(**params)

    def __call__(self, trajectories: list[Trajectory], context: ExpandContext) -> list[Trajectory]:
        emb = context.require_embodiment(self.name)
        return [self.segment(t, emb, context) for t in trajectories]

    def segment(self, traj: Trajectory, emb, context: ExpandContext) -> Trajectory:
        p = self.params
        if len(traj) < 2:
            raise AnchorDreamError(f"seed {traj.id!r} has {len(traj)} frame(s); segmenting needs "
                                   "at least 2: leave it out with seed.episodes")
        tcp = tcp_path(emb, traj.joints)
        given = [k for k in p.key_states if k.seed == traj.id]
        if given:
            events = []
            for spec in given:
                if spec.frame >= len(traj):
                    raise AnchorDreamError(
                        f"segment.key_states: frame {spec.frame} of seed {traj.id!r} is past its "
                        f"last frame ({len(traj) - 1})")
                events.append((spec.frame, spec.name, spec.object))
            events.sort()
        else:
            found = gripper_events(traj.gripper, p.close_at, p.open_at, p.min_frames, p.min_stroke)
            if not any(kind == "grasp" for _, kind in found):
                low = int(np.argmin(tcp[:, 2, 3]))
                context.note(f"seed {traj.id!r}: the gripper never closes; fell back to one subtask "
                             f"at the lowest TCP point (frame {low}); give segment.key_states to "
                             "segment it yourself")
                found = [(low, "lowest")]
            counts: dict[str, int] = {}
            events = []
            for frame, kind in found:
                i = counts.get(kind, 0)
                counts[kind] = i + 1
                events.append((frame, kind, f"{'target' if kind == 'release' else 'object'}{i}"))
        events = self._unique_objects(events)

        keys = [KeyState(frame=f, name=name, object=obj,
                         object_pose=tuple(map(tuple, object_frame(tcp[f]).tolist())))
                for f, name, obj in events]
        segments = self._segments(traj, tcp[:, :3, 3], [f for f, _, _ in events],
                                  [o for _, _, o in events])
        prov = traj.with_step(self.name, p.model_dump())
        prov.setdefault("seed_id", traj.id)
        return traj.replace(segments=segments, key_states=keys, provenance=prov, ee_path=None)

    @staticmethod
    def _unique_objects(events):
        seen: dict[str, int] = {}
        out = []
        for frame, name, obj in events:
            obj = obj or name
            if obj in seen:
                seen[obj] += 1
                obj = f"{obj}{seen[obj]}"
            else:
                seen[obj] = 0
            out.append((frame, name, obj))
        return out

    def _segments(self, traj: Trajectory, tcp: np.ndarray, frames: list[int],
                  objects: list[str]) -> list[Segment]:
        p = self.params
        n, fps = len(traj), traj.fps
        pre, post = int(round(p.approach * fps)), int(round(p.retreat * fps))
        windows = []
        for i, f in enumerate(frames):
            first = 0 if i == 0 else (frames[i - 1] + f) // 2 + 1
            stop = n if i == len(frames) - 1 else (f + frames[i + 1]) // 2 + 1
            rel = tcp - tcp[f]
            near = (rel[:, 2] < p.leave_height) & (np.hypot(rel[:, 0], rel[:, 1]) < p.leave_radius)
            away_before = np.flatnonzero(~near[:f])
            away_after = np.flatnonzero(~near[f:])
            start = away_before[-1] if len(away_before) else 0
            end = f + away_after[0] + 1 if len(away_after) else n
            start = max(min(start, f - pre), first)
            end = min(max(end, f + post + 1), stop)
            windows.append((int(start), int(end)))
        segments, cursor = [], 0
        for (start, end), obj in zip(windows, objects):
            if start > cursor:
                segments.append(Segment(cursor, start, "free", source=traj.id, source_start=cursor))
            segments.append(Segment(start, end, "object", obj, source=traj.id, source_start=start))
            cursor = end
        if cursor < n:
            segments.append(Segment(cursor, n, "free", source=traj.id, source_start=cursor))
        return segments
