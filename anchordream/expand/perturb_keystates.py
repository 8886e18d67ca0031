"""``perturb_keystates``: move each subtask's object on the table; its segments follow.

Every object named by a key state gets a random horizontal offset (uniform in
``[-range, range]`` per axis, the paper's +/-10 cm by default) and optionally a yaw; its
object-centric segments move rigidly with it (T_new = T_obj_new · inv(T_obj_src) ·
T_eef_src), so the grasp or the place keeps its pose relative to the object. An object that
is carried needs nothing more: it rides in the gripper, whose motion is what we move.
Free-space segments keep their old path until ``stitch`` rebuilds them.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from ..errors import AnchorDreamError
from ..trajectory import KeyState, Trajectory
from .base import ExpandContext
from .poses import follow_object, planar_move, tcp_path


class PerturbParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    range: float = Field(0.10, ge=0, le=1.0, description="max horizontal offset per axis, metres")
    yaw: float = Field(0.0, ge=0, le=3.1416, description="max turn about the vertical, radians")
    objects: list[str] | None = Field(None, description="objects to move; all if omitted")


class PerturbKeystates:
    name = "perturb_keystates"
    Params = PerturbParams

    def __init__(self, **params):
        self.params = PerturbParams(**params)

    def __call__(self, trajectories: list[Trajectory], context: ExpandContext) -> list[Trajectory]:
        return [self.perturb(t, context) for t in trajectories]

    def perturb(self, traj: Trajectory, context: ExpandContext) -> Trajectory:
        p = self.params
        if not traj.key_states:
            raise AnchorDreamError(f"perturb_keystates: trajectory {traj.id!r} has no key states; "
                                   "put the segment operator before it")
        path = traj.ee_path if traj.ee_path is not None else \
            tcp_path(context.require_embodiment(self.name), traj.joints)
        path = path.copy()
        offsets: dict[str, list[float]] = {}
        keys = []
        for key in traj.key_states:
            if key.object_pose is None or (p.objects is not None and key.object not in p.objects):
                keys.append(key)
                continue
            dx, dy = context.rng.uniform(-p.range, p.range, size=2)
            yaw = float(context.rng.uniform(-p.yaw, p.yaw)) if p.yaw else 0.0
            src, new = key.pose(), planar_move(key.pose(), dx, dy, yaw)
            for seg in traj.segments:
                if seg.kind == "object" and seg.object == key.object:
                    path[seg.start:seg.end] = follow_object(path[seg.start:seg.end], src, new)
            offsets[key.object] = [float(dx), float(dy), yaw]
            keys.append(KeyState(key.frame, key.name, tuple(map(tuple, new.tolist())), key.object))
        params = {**p.model_dump(), "offsets": offsets}
        return traj.replace(ee_path=path, key_states=keys, provenance=traj.with_step(self.name, params))
