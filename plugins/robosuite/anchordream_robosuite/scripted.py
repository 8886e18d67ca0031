"""Scripted pick(-and-place) demonstrations under robosuite's OSC pose controller.

A demo is a list of waypoints for the grip site (world frame, metres) with a gripper
command each: above the object, down to it, close, up; then, for a place, above the target,
down, open, up. The controller's action is the clipped proportional step towards the
waypoint (OSC takes deltas of up to 5 cm per step); the hand keeps its start orientation
turned to the object's yaw (cubes) so the fingers close on faces, not edges.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

OPEN, CLOSE = -1.0, 1.0
#: OSC's action scale: an action of 1 asks for 5 cm / 0.5 rad in one step
POS_SCALE, ROT_SCALE = 0.05, 0.5
MAX_ACTION = 0.4  # 2 cm per 50 ms step: 0.4 m/s at most


def _yaw(quat_xyzw: np.ndarray) -> float:
    R = Rotation.from_quat(quat_xyzw).as_matrix()
    return float(np.arctan2(R[1, 0], R[0, 0]))


class ScriptedPolicy:
    """Drives one episode of a task; ``__call__(obs) -> action`` until :attr:`done`."""

    def __init__(self, env, task: str, rng: np.random.Generator | None = None):
        self.env, self.task = env, task
        rng = rng or np.random.default_rng(0)
        self.hold = 8 + int(rng.integers(0, 4))   # steps the gripper gets to close / open
        self.waypoints = self._plan(env.observations if hasattr(env, "observations") else None)
        self.index, self.steps_here = 0, 0
        self.done = False

    def _obj(self, name: str):
        obs = self.env._get_observations(force_update=True)
        return np.asarray(obs[f"{name}_pos"]), np.asarray(obs[f"{name}_quat"])

    def _plan(self, _):
        obs = self.env._get_observations(force_update=True)
        hand = Rotation.from_quat(obs["robot0_eef_quat"]).as_matrix()
        start_yaw = float(np.arctan2(hand[1, 0], hand[0, 0]))
        if self.task == "Lift":
            obj, quat = self._obj("cube")
            target = None
        elif self.task == "Stack":
            obj, quat = self._obj("cubeA")
            base_b, _ = self._obj("cubeB")
            # cubeA (2 cm half size) on cubeB (2.5 cm half size): centres 4.5 cm apart, let go 1 cm up
            target = base_b + (0, 0, 0.055)
        elif self.task == "PickPlaceCan":
            obj, quat = self._obj("Can")
            # the can's bin quadrant is the far one, at the Panda's reach with a hand facing down:
            # aim 6-7 cm inside its near corner (the quadrant is 19.5 x 24.5 cm)
            target = np.asarray(self.env.target_bin_placements[self.env.object_to_id["can"]]) + (-0.06, -0.07, 0)
            target[2] = obj[2] + 0.05
        else:
            raise ValueError(self.task)
        # turn the hand by the object's yaw modulo 90 degrees (the nearest face)
        turn = (_yaw(quat) - start_yaw + np.pi / 4) % (np.pi / 2) - np.pi / 4 if self.task != "PickPlaceCan" else 0.0
        orient = Rotation.from_euler("z", turn) * Rotation.from_matrix(hand)
        grasp = obj + (0, 0, 0.0 if self.task != "PickPlaceCan" else 0.01)
        up = 0.12 if self.task != "PickPlaceCan" else 0.1
        wps = [(grasp + (0, 0, up), OPEN, 0.01), (grasp, OPEN, 0.005), (grasp, CLOSE, None),
               (grasp + (0, 0, up + 0.05), CLOSE, 0.015)]
        if target is not None:
            carry = max(target[2], grasp[2]) + up
            wps += [(np.array([*target[:2], carry]), CLOSE, 0.015), (target, CLOSE, 0.006),
                    (target, OPEN, None), (target + (0, 0, 0.12), OPEN, 0.015)]
        self.orient = orient
        return wps

    def __call__(self, obs: dict) -> np.ndarray:
        target, grip, tol = self.waypoints[self.index]
        pos = np.asarray(obs["robot0_eef_pos"])
        err = target - pos
        action = np.zeros(7)
        action[:3] = np.clip(err / POS_SCALE, -MAX_ACTION, MAX_ACTION)
        current = Rotation.from_quat(obs["robot0_eef_quat"])
        action[3:6] = np.clip((self.orient * current.inv()).as_rotvec() / ROT_SCALE, -0.5, 0.5)
        action[6] = grip
        self.steps_here += 1
        reached = self.steps_here >= self.hold if tol is None else \
            (np.linalg.norm(err) < tol or self.steps_here > 120)
        if reached:
            self.index, self.steps_here = self.index + 1, 0
            if self.index == len(self.waypoints):
                self.index, self.done = len(self.waypoints) - 1, True
        return action
