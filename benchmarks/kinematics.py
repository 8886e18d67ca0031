"""FK and IK cost per waypoint along a warm-started 189-step trajectory, per embodiment.

Prints, per robot: pinocchio's raw FK + frame Jacobian (one C++ call pair, the floor any
Python IK step pays), our ``fk`` (with its input checks), and trajectory IK per waypoint
(``ik_trajectory``, warm-started from the previous waypoints) with its mean iterations.

    python benchmarks/kinematics.py [--repeat 20]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import pinocchio as pin

import anchordream

STEPS = 189


def per_call_us(fn, calls: int, repeat: int) -> float:
    """Best of ``repeat`` runs of ``calls`` calls, microseconds per call."""
    best = math.inf
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best / calls * 1e6


def trajectory(robot) -> np.ndarray:
    """A smooth 189-step joint motion around home (about 6 s at 30 fps) as TCP poses."""
    t = np.linspace(0, 1, STEPS)[:, None]
    span = (robot.upper - robot.lower) / 2
    q = robot.home + 0.3 * span * np.sin(2 * math.pi * t) * np.linspace(0.5, 1, robot.dof)
    return np.clip(q, robot.lower + 0.05, robot.upper - 0.05)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20)
    args = parser.parse_args()
    print(f"{'robot':<7}{'raw FK+J':>11}{'fk()':>9}{'traj IK':>10}{'iters/wp':>10}{'max err':>16}  (us per waypoint)")
    for name in ("piper", "panda"):
        robot = anchordream.embodiment(name)
        kin = robot.kinematics
        q_path = trajectory(robot)
        poses = robot.fk(q_path, "tcp")
        fid = kin.frame_id("tcp")
        model, data = kin.model, kin.data

        def raw():
            for q in q_path:
                pin.computeJointJacobians(model, data, q)
                pin.updateFramePlacement(model, data, fid)
                pin.getFrameJacobian(model, data, fid, pin.LOCAL)

        def ours_fk():
            for q in q_path:
                robot.fk(q, "tcp")

        result = robot.ik_trajectory(poses, q_path[0])
        assert result.success, result.reason

        raw_us = per_call_us(raw, STEPS, args.repeat)
        fk_us = per_call_us(ours_fk, STEPS, args.repeat)
        ik_us = per_call_us(lambda: robot.ik_trajectory(poses, q_path[0]), STEPS, args.repeat)
        err = f"{result.pos_err.max() * 1e3:.3f}mm/{math.degrees(result.rot_err.max()):.3f}d"
        print(f"{name:<7}{raw_us:>11.1f}{fk_us:>9.1f}{ik_us:>10.1f}{result.iterations / STEPS:>10.2f}{err:>16}")


if __name__ == "__main__":
    main()
