"""robosuite's images come from the env's own GL context whatever else the process draws or
frees (the failure CI hit: a recording drawn after another context was collected, 3 dB)."""

from __future__ import annotations

import gc

import numpy as np


def _psnr(a, b) -> float:
    mse = np.mean((np.asarray(a, float) - np.asarray(b, float)) ** 2)
    return float(10 * np.log10(255.0 ** 2 / max(mse, 1e-12)))


def test_an_env_draws_the_same_after_another_env_and_our_renderer_are_freed():
    import mujoco

    from anchordream_robosuite.scene import make_env

    env = make_env("Lift", cameras=["agentview"], width=64, height=64, seed=0)
    env.reset()
    hold = np.zeros(env.action_dim)
    before = env.step(hold)[0]["agentview_image"]
    assert before.std() > 10                               # a scene, not a blank frame
    other = make_env("Lift", cameras=["agentview"], width=64, height=64, seed=1)
    other.reset()                                          # its context made current, then
    other.close()
    del other
    renderer = mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 32, 32)
    renderer.render()                                      # ours drew too, and is collected:
    renderer.close()
    del renderer
    gc.collect()                                           # each free releases the thread's context
    after = env.step(hold)[0]["agentview_image"]
    # one control step later the arm has barely moved: 54.5 dB measured, 3.0 dB unbound
    assert _psnr(before, after) > 35, _psnr(before, after)
    env.close()
