"""A process that renders and exits without closing its renderer exits cleanly."""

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
    from anchordream.trajectory import Trajectory

    piper = anchordream.embodiment("piper")
    renderer = anchordream.renderer("mujoco", piper)
    traj = Trajectory(np.tile(piper.home, (2, 1)), np.full(2, 0.02), 10.0, "piper")
    result = renderer.render(traj, resolve_cameras(None, piper.default_cameras)[:1])
    print("rendered", len(next(iter(result.views.values())).rgb))
""")


@pytest.mark.parametrize("backend", ["egl", "osmesa"])
def test_a_renderer_left_open_is_closed_at_exit_without_noise(backend):
    from anchordream.gl import PACKAGES, backend_available

    if not backend_available(backend):
        pytest.skip(f"{backend} does not work on this machine: apt-get install {PACKAGES[backend]}")
    env = {**os.environ, "ANCHORDREAM_GL": backend}
    env.pop("MUJOCO_GL", None)
    env.pop("PYOPENGL_PLATFORM", None)
    done = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert "rendered 2" in done.stdout
    # an EGL context left to interpreter teardown printed "Exception ignored in ... __del__"
    assert done.stderr.strip() == "", done.stderr
