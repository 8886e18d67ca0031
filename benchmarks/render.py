"""Rendering speed: our renderers beside the raw engine loop on the same scene, and the
speed-up of rendering trajectories in parallel processes.

    python benchmarks/render.py [--frames 60] [--trajectories 4]

Raw loops do the same work per view as ours (RGB + depth + segmentation): MuJoCo through
``mujoco.Renderer`` (one pass each, on our renderer's model so the scene is identical) and
PyBullet through ``getCameraImage`` with our matrices. Figures are trajectory frames per
second (each frame renders every camera).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

import anchordream
from anchordream.camera import CameraSpec, look_at
from anchordream.commands.render import RenderJob, render_job
from anchordream.executors import ProcessExecutor, SerialExecutor
from anchordream.trajectory import Trajectory

VIEWS = {"panda": [([1.3, 0.6, 0.8], [0, 0, 0.4]), ([1.3, -0.6, 0.8], [0, 0, 0.4]), ([0.3, 0, 1.8], [0.3, 0, 0])],
         "piper": [([0.8, 0.4, 0.5], [0.1, 0, 0.2]), ([0.8, -0.4, 0.5], [0.1, 0, 0.2]), ([0.2, 0, 1.2], [0.2, 0, 0])]}


def trajectory(robot, frames: int) -> Trajectory:
    q = np.tile(robot.home, (frames, 1))
    q[:, 0] += np.linspace(-0.6, 0.6, frames)
    return Trajectory(q, np.linspace(robot.max_opening, 0, frames), 30, robot.name, id=f"{robot.name}-bench")


def cameras(robot, n: int, width: int, height: int) -> list[CameraSpec]:
    return [CameraSpec.from_fovy(f"cam{i}", width, height, 50, look_at(*VIEWS[robot.name][i])) for i in range(n)]


def timed(fn, repeats: int = 2) -> float:
    fn()  # warm up (buffers, caches)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def raw_mujoco(renderer, traj, cams):
    import mujoco

    m, d = renderer.model, renderer.data
    engines = {}
    for c in cams:
        r = mujoco.Renderer(m, c.height, c.width)
        r.scene.flags[:] = renderer._scene.flags
        engines[c.name] = r
    free = mujoco.MjvCamera()

    def loop():
        for q in traj.joints:
            d.qpos[renderer._arm_qpos] = q
            mujoco.mj_kinematics(m, d)
            for c in cams:
                r = engines[c.name]
                # the same viewpoint as a free camera (MuJoCo's own fovy, so not the same K)
                f = c.pose[:3, 2]
                free.lookat[:], free.distance = c.pose[:3, 3] + f, 1.0
                free.azimuth, free.elevation = np.degrees(np.arctan2(f[1], f[0])), np.degrees(np.arcsin(f[2]))
                r.update_scene(d, free, scene_option=renderer._option)
                r.render()
                r.enable_depth_rendering(); r.render(); r.disable_depth_rendering()
                r.enable_segmentation_rendering(); r.render(); r.disable_segmentation_rendering()
    return loop


def raw_pybullet(renderer, traj, cams):
    import pybullet

    from anchordream_pybullet.render import projection_matrix, view_matrix

    mats = [(view_matrix(c.pose).T.ravel().tolist(), projection_matrix(c).T.ravel().tolist()) for c in cams]

    def loop():
        for q in traj.joints:
            for i, v in zip(renderer._arm_index, q):
                pybullet.resetJointState(renderer._robot, i, float(v), physicsClientId=renderer._client)
            for c, (view, proj) in zip(cams, mats):
                pybullet.getCameraImage(c.width, c.height, viewMatrix=view, projectionMatrix=proj,
                                        renderer=pybullet.ER_TINY_RENDERER, shadow=0,
                                        flags=pybullet.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
                                        physicsClientId=renderer._client)
    return loop


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--trajectories", type=int, default=4)
    args = parser.parse_args()
    print(f"{'robot':6} {'engine':8} {'size':8} {'cams':>4} {'ours f/s':>9} {'raw f/s':>8} {'overhead':>8}")
    raw = {"mujoco": raw_mujoco, "pybullet": raw_pybullet}
    for name in ("piper", "panda"):
        robot = anchordream.embodiment(name)
        traj = trajectory(robot, args.frames)
        for engine in ("mujoco", "pybullet"):
            r = anchordream.renderer(engine, robot)
            for width, height in ((128, 128), (320, 180)):
                for n in (1, 3):
                    cams = cameras(robot, n, width, height)
                    ours = timed(lambda: r.render(traj, cams))
                    base = timed(raw[engine](r, traj, cams))
                    print(f"{name:6} {engine:8} {width}x{height:<4} {n:>4} {len(traj) / ours:9.1f} "
                          f"{len(traj) / base:8.1f} {ours / base - 1:+8.1%}")
            r.close()
    for engine in ("mujoco", "pybullet"):
        robot = anchordream.embodiment("panda")
        with tempfile.TemporaryDirectory() as tmp:
            jobs = [RenderJob(trajectory(robot, args.frames).replace(id=f"t{i}"), cameras(robot, 3, 128, 128),
                              Path(tmp), engine, {}, "panda") for i in range(args.trajectories)]
            serial = timed(lambda: SerialExecutor().map(render_job, jobs), repeats=1)
            pool = ProcessExecutor(workers=2)
            parallel = timed(lambda: pool.map(render_job, jobs), repeats=1)
        print(f"parallel {engine}: {args.trajectories} trajectories x {args.frames} frames x 3 cams 128x128 "
              f"(+mp4): serial {serial:.2f}s, 2 processes {parallel:.2f}s, speed-up {serial / parallel:.2f}x")


if __name__ == "__main__":
    main()
