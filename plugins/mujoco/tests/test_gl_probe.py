"""Probing the GL backends while renderers are open leaves them drawing (the probe used to
terminate the device's EGL display, which every context of the process shares: the next
make_current of a renderer whose context was not current failed with EGL_BAD_DISPLAY)."""

import os
import subprocess
import sys
import textwrap

import pytest

pytest.importorskip("mujoco")

SCRIPT = textwrap.dedent("""
    import numpy as np
    import anchordream
    from anchordream.camera import resolve_cameras
    from anchordream.gl import backend_available
    from anchordream.trajectory import Trajectory

    piper = anchordream.embodiment("piper")
    traj = Trajectory(np.tile(piper.home, (2, 1)), np.full(2, 0.02), 10.0, "piper")
    cameras = resolve_cameras(None, piper.default_cameras)[:1]
    first, second = (anchordream.renderer("mujoco", piper) for _ in range(2))
    before = first.render(traj, cameras)
    second.render(traj, cameras)                     # first's context no longer current
    assert backend_available("egl")
    second.render(traj, cameras)
    after = first.render(traj, cameras)
    view = next(iter(before.views))
    assert np.array_equal(before.views[view].rgb, after.views[view].rgb)
    print("drawn after the probe")
""")


def test_renderers_draw_the_same_after_the_egl_probe():
    from anchordream.gl import backend_available

    if not backend_available("egl"):
        pytest.skip("EGL does not work on this machine")
    env = {**os.environ, "ANCHORDREAM_GL": "egl"}
    env.pop("MUJOCO_GL", None)
    env.pop("PYOPENGL_PLATFORM", None)
    done = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "drawn after the probe" in done.stdout, done.stderr[-2000:]
