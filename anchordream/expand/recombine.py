"""``recombine``: rebuild a trajectory from object segments of different seed demos.

For every object segment of the trajectory, a seed demo with a segment for the same object
is chosen (at random, or the one whose object pose is nearest to this trajectory's object
pose) and its segment is moved rigidly onto this trajectory's object frame
(T_new = T_obj · inv(T_obj_seed) · T_eef_seed). Free segments stay as they are; ``stitch``
rebuilds them afterwards, so put ``recombine`` between ``perturb_keystates`` and ``stitch``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ..errors import AnchorDreamError
from ..trajectory import KeyState, Segment, Trajectory
from .base import ExpandContext
from .poses import follow_object, tcp_path


class RecombineParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    choose: Literal["random", "nearest"] = Field(
        "random", description="source per subtask: any seed at random, or nearest object pose")


class Recombine:
    name = "recombine"
    Params = RecombineParams

    def __init__(self, **params):
        self.params = RecombineParams(**params)
        self._seed_paths: dict[str, np.ndarray] = {}

    def __call__(self, trajectories: list[Trajectory], context: ExpandContext) -> list[Trajectory]:
        if not context.seeds:
            raise AnchorDreamError("recombine needs the segmented seed demos in context.seeds")
        return [self.recombine(t, context) for t in trajectories]

    def _path(self, seed: Trajectory, context: ExpandContext) -> np.ndarray:
        if seed.id not in self._seed_paths:
            self._seed_paths[seed.id] = tcp_path(context.require_embodiment(self.name), seed.joints)
        return self._seed_paths[seed.id]

    def _candidates(self, obj: str, context: ExpandContext) -> list[tuple[Trajectory, Segment, KeyState]]:
        out = []
        for seed in context.seeds:
            key = seed.key_state(obj)
            seg = next((s for s in seed.segments if s.kind == "object" and s.object == obj), None)
            if key is not None and key.object_pose is not None and seg is not None:
                out.append((seed, seg, key))
        return out

    def recombine(self, traj: Trajectory, context: ExpandContext) -> Trajectory:
        path = traj.ee_path if traj.ee_path is not None else \
            tcp_path(context.require_embodiment(self.name), traj.joints)
        pieces, chosen = [], {}
        for seg in traj.segments:
            key = traj.key_state(seg.object) if seg.kind == "object" else None
            candidates = self._candidates(seg.object, context) if key is not None else []
            if not candidates:
                pieces.append((path[seg.start:seg.end], traj.joints[seg.start:seg.end],
                               traj.gripper[seg.start:seg.end], seg,
                               [k for k in traj.key_states if seg.start <= k.frame < seg.end]))
                continue
            target = key.pose()
            if self.params.choose == "random":
                seed, src_seg, src_key = candidates[int(context.rng.integers(len(candidates)))]
            else:
                dists = [np.linalg.norm(k.pose()[:2, 3] - target[:2, 3]) for _, _, k in candidates]
                seed, src_seg, src_key = candidates[int(np.argmin(dists))]
            chosen[seg.object] = seed.id
            moved = follow_object(self._path(seed, context)[src_seg.start:src_seg.end],
                                  src_key.pose(), target)
            new_key = KeyState(src_key.frame, key.name, key.object_pose, key.object)
            pieces.append((moved, seed.joints[src_seg.start:src_seg.end],
                           seed.gripper[src_seg.start:src_seg.end],
                           Segment(src_seg.start, src_seg.end, "object", seg.object, seed.id,
                                   src_seg.start), [new_key]))
        paths, joints, grip, segments, keys = [], [], [], [], []
        cursor = 0
        for piece_path, piece_joints, piece_grip, seg, piece_keys in pieces:
            n = len(piece_path)
            segments.append(Segment(cursor, cursor + n, seg.kind, seg.object, seg.source, seg.source_start))
            keys += [KeyState(k.frame - seg.start + cursor, k.name, k.object_pose, k.object)
                     for k in piece_keys]
            paths.append(piece_path)
            joints.append(piece_joints)
            grip.append(piece_grip)
            cursor += n
        params = {**self.params.model_dump(), "sources": chosen}
        return traj.replace(joints=np.concatenate(joints), gripper=np.concatenate(grip),
                            ee_path=np.concatenate(paths), segments=segments, key_states=keys,
                            provenance=traj.with_step(self.name, params))
