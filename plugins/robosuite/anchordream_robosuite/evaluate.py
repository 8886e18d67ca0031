"""Task success of expanded trajectories, replayed in their robosuite task.

For each trajectory the scene is its seed demo's first state (``states[0]`` of the seed's
``data/<seed id>`` in the recorded HDF5 file); every object whose key state the expansion
moved is placed anew, by the same rigid motion as its key state::

    T_obj_new = T_key_new · inv(T_key_seed) · T_obj_seed      (base frame)

(``T_key_seed`` from the segmented seed, ``<output>/expand/seeds/``; objects rest on the
table before their grasp, so the first state's pose is the one the key state saw). Fixtures
(a bin) are never moved: a task's :attr:`~.scene.TaskSpec.movable` says which objects can be.

The arm follows the trajectory under robosuite's joint position controller (absolute
targets, the next frame's joints each control step at 20 Hz, resampled when the trajectory
has another rate); the gripper closes while the opening a quarter second ahead is below
the middle of the trajectory's stroke (robosuite's Panda gripper moves at a fixed speed, so
the command leads the motion as the recorded demo's did). After the last frame the final
targets are held for ``settle`` seconds. A trajectory succeeds when the task's own success
check holds at any control step (MimicGen counts data-generation success the same way).

The controller (kp 150, critically damped) follows a moving target about ``2 / sqrt(kp)`` =
0.16 s late. ``lead`` (seconds) commands each step's joints that much ahead along the
trajectory's velocity instead, which cancels the lag: the replay that records a trajectory's
truth video (:mod:`.replay`) leads by :data:`CONTROLLER_LAG_S`, so its robot is where the
trajectory says at each frame (on a seed demo: 0.23 -> 0.03 rad worst joint error); task
success keeps ``lead=0``, the evaluation every figure so far was measured with.

A seed id is the HDF5 group's (``demo_<i>``, the robomimic reader's) or the LeRobot dataset's
(``episode_<i>``, the lerobot reader's): the recorder writes both in one order, so episode i
is ``demo_<i>``. The replay can call back at chosen control steps (``observe``), with the env
in the state it reached, for :mod:`.replay` to record the task's cameras there.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from anchordream.errors import AnchorDreamError
from anchordream.trajectory import Trajectory

from .record import OPEN_STEPS
from .scene import CONTROL_FREQ, make_env, object_poses, place_object, task_spec

LOOKAHEAD_S = 0.25
#: how late the joint position controller (kp 150, damping ratio 1) follows a ramp: 2 / sqrt(kp)
CONTROLLER_LAG_S = 2 / np.sqrt(150)


@dataclass
class Outcome:
    id: str
    success: bool
    steps: int
    moved: dict[str, list[float]]   # key-state object -> its xy offset from the seed, metres


def resample(traj: Trajectory, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Joints and gripper at ``rate`` Hz (linear interpolation in time)."""
    if abs(traj.fps - rate) < 1e-9:
        return traj.joints, traj.gripper
    t_src = np.arange(len(traj)) / traj.fps
    t_new = np.arange(0.0, t_src[-1] + 1e-9, 1.0 / rate)
    joints = np.stack([np.interp(t_new, t_src, traj.joints[:, j]) for j in range(traj.joints.shape[1])], 1)
    return joints, np.interp(t_new, t_src, traj.gripper)


def gripper_commands(opening: np.ndarray, rate: float) -> np.ndarray:
    """+1 (close) / -1 (open) per control step, leading the opening by :data:`LOOKAHEAD_S`."""
    lo, hi = float(opening.min()), float(opening.max())
    ahead = int(round(LOOKAHEAD_S * rate))
    future = np.r_[opening[ahead:], np.full(min(ahead, len(opening)), opening[-1])][:len(opening)]
    return np.where(future < (lo + hi) / 2, 1.0, -1.0) if hi - lo > 1e-3 else np.full(len(opening), -1.0)


class Evaluator:
    """Replays trajectories of one task; build once, :meth:`run` many times. ``cameras`` (drawn
    at ``width`` x ``height``, with robosuite's element ``segmentation`` when asked) are for an
    ``observe`` callback; success needs none."""

    def __init__(self, task: str, seed_file: str | Path, *, settle: float = 1.0, cameras: Sequence[str] = (),
                 width: int = 128, height: int = 128, segmentation: bool = False, lead: float = 0.0):
        import h5py

        self.task, self.spec = task, task_spec(task)
        self.settle, self.lead = settle, lead
        seed_file = Path(seed_file)
        if not seed_file.is_file():
            raise AnchorDreamError(f"seed file {seed_file} not found; record one with "
                                   f"`python -m anchordream_robosuite.record {task} OUT`")
        with h5py.File(seed_file, "r") as f:
            self.first_states = {name: np.asarray(f["data"][name]["states"][0]) for name in f["data"]}
        self.env = make_env(task, controller="joint", cameras=list(cameras), width=width, height=height,
                            segmentation=segmentation)

    def close(self) -> None:
        self.env.close()

    def seed_demo(self, traj: Trajectory) -> str:
        """The seed file's demo that ``traj`` comes from (its provenance's ``seed_id``)."""
        seed_id = traj.provenance.get("seed_id", traj.id)
        episode = re.fullmatch(r"episode_(\d+)", seed_id)
        demo = f"demo_{int(episode[1])}" if episode else seed_id
        if demo not in self.first_states:
            raise AnchorDreamError(f"trajectory {traj.id!r} comes from seed {seed_id!r}, which is not in "
                                   f"the seed file (it has {', '.join(sorted(self.first_states))})")
        return demo

    def run(self, traj: Trajectory, seed: Trajectory | None = None, *,
            observe: Callable[[int], None] | None = None, at: Sequence[int] = ()) -> Outcome:
        """Replay ``traj``; ``seed`` is its segmented seed (key states before perturbation),
        needed when objects were moved. ``observe(step)`` is called at each control step in
        ``at`` (0: the scene once its objects are placed, before any step); the replay then
        goes on, past a success, until the last of them."""
        env = self.env
        demo = self.seed_demo(traj)
        env.reset()
        # the seed was recorded after opening the gripper: open robosuite's gripper command
        # too (it integrates), then restore the seed's first state over it
        hold = env.sim.data.qpos[env.robots[0]._ref_joint_pos_indexes].copy()
        for _ in range(OPEN_STEPS):
            env.step(np.r_[hold, -1.0])
        env.sim.set_state_from_flattened(self.first_states[demo])
        env.sim.forward()
        moved = self._place_objects(traj, seed)
        joints, opening = resample(traj, CONTROL_FREQ)
        grip = gripper_commands(opening, CONTROL_FREQ)
        if self.lead:
            joints = joints + self.lead * np.gradient(joints, 1.0 / CONTROL_FREQ, axis=0)
        wanted = set(at) if observe is not None else set()
        last = max(wanted, default=0)
        if 0 in wanted:
            observe(0)
        hold = int(round(self.settle * CONTROL_FREQ))
        success, steps = False, 0
        for t in range(1, max(len(joints) + hold, last + 1)):
            i = min(t, len(joints) - 1)
            env.step(np.r_[joints[i], grip[i]])
            steps += 1
            if t in wanted:
                observe(t)
            success = success or bool(env._check_success())
            if success and t >= last:
                break
        return Outcome(traj.id, success, steps, moved)

    def _place_objects(self, traj: Trajectory, seed: Trajectory | None) -> dict[str, list[float]]:
        env, spec = self.env, self.spec
        moved = {}
        start = object_poses(env, self.task)
        for key in traj.key_states:
            if key.object not in spec.movable or key.object_pose is None:
                continue
            src = seed.key_state(key.object) if seed is not None else None
            if src is None or src.object_pose is None:
                if seed is None:
                    raise AnchorDreamError(f"trajectory {traj.id!r}: pass its segmented seed "
                                           "(<output>/expand/seeds/) to place its objects")
                continue
            delta = key.pose() @ np.linalg.inv(src.pose())
            if np.allclose(delta, np.eye(4), atol=1e-9):
                continue
            place_object(env, spec.objects[key.object], delta @ start[key.object])
            moved[key.object] = [round(float(v), 4) for v in delta[:2, 3]]
        return moved


def evaluate(task: str, seed_file: str | Path, trajectories: Sequence[Trajectory],
             seeds: Mapping[str, Trajectory] | None = None, **kw) -> list[Outcome]:
    """Replay every trajectory; ``seeds``: segmented seeds by id."""
    evaluator = Evaluator(task, seed_file, **kw)
    try:
        return [evaluator.run(t, (seeds or {}).get(t.provenance.get("seed_id", t.id))) for t in trajectories]
    finally:
        evaluator.close()
