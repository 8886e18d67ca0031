"""FK and IK cost per waypoint along a warm-started 189-step trajectory, per embodiment.

Prints, per robot: pinocchio's raw FK + frame Jacobian (one C++ call pair, the floor any
Python IK step pays), our ``fk`` (with its input checks), and trajectory IK per waypoint
(``ik_trajectory``, warm-started from the previous waypoints) with its mean iterations;
then IK success rates on random reachable targets (FK of random in-limit configurations):
from a seed within 0.3 rad; from home with the default options (the seed, then the
canonical seeds); from home alone (``canonical_seeds=False``); from home with 8 random
restarts instead of the canonical seeds; with the mean time per solve from home.

    python benchmarks/kinematics.py [--repeat 20] [--targets 500]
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
    parser.add_argument("--targets", type=int, default=500)
    args = parser.parse_args()
    print(f"{'robot':<7}{'raw FK+J':>11}{'fk()':>9}{'traj IK':>10}{'iters/wp':>10}{'max err':>16}  (us per waypoint)")
    for name in ("piper", "panda", "so101"):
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
    print(f"\nIK success on {args.targets} random reachable targets (tcp, 0.1 mm / 0.057 deg tolerance)")
    print(f"{'robot':<7}{'near seed':>11}{'home':>8}{'seed only':>11}{'home+8 rnd':>12}"
          f"{'us/solve near':>15}{'us/solve home':>15}")
    for name in ("piper", "panda", "so101"):
        robot = anchordream.embodiment(name)
        rng = np.random.default_rng(0)
        qs = rng.uniform(robot.lower, robot.upper, size=(args.targets, robot.dof))
        targets = robot.fk(qs, "tcp")
        seeds = np.clip(qs + rng.uniform(-0.3, 0.3, qs.shape), robot.lower, robot.upper)
        start = time.perf_counter()
        near = sum(robot.ik(T, s).success for T, s in zip(targets, seeds))
        near_us = (time.perf_counter() - start) / args.targets * 1e6
        start = time.perf_counter()
        home = sum(robot.ik(T, robot.home).success for T in targets)
        home_us = (time.perf_counter() - start) / args.targets * 1e6
        alone = sum(robot.ik(T, robot.home, canonical_seeds=False).success for T in targets)
        restarts = sum(robot.ik(T, robot.home, canonical_seeds=False, restarts=8).success for T in targets)
        n = args.targets
        print(f"{name:<7}{near / n:>11.1%}{home / n:>8.1%}{alone / n:>11.1%}{restarts / n:>12.1%}"
              f"{near_us:>15.0f}{home_us:>15.0f}")


if __name__ == "__main__":
    main()
