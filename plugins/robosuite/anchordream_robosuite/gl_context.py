"""robosuite's offscreen renders, each in its own GL context, whatever else the process draws.

robosuite 1.5 makes an ``MjRenderContext``'s GL context current once, when it creates it, and
then draws and reads pixels into whatever context is current. Two things unbind it:

- another renderer of the process (ours, a second env) making its own context current;
- any GL context being collected: the EGL contexts' ``free()`` (robosuite's and MuJoCo's) ends
  with ``eglReleaseThread()``, which releases the thread's current context, whoever owns it.
  A hard reset (robosuite's default) replaces the sim and collects the old context, and so does
  the garbage collector for an env another part of the process dropped.

An image drawn after that is garbage (3 dB against the right one: the recording test's failure
in CI), and a collected context's ``MjrContext.free()`` deletes GL objects by id in the wrong
context. :func:`bind_render_contexts` makes robosuite's context current before each of its
draws, reads and frees; once per process, by :func:`anchordream_robosuite.scene.import_robosuite`.

It also frees a hard reset's old context at once. An ``MjSim`` and its render context hold
each other (``sim._render_context_offscreen``, ``context.sim``), and robosuite 1.5's hard reset
breaks that cycle (``MjSim.free()``) only when the env's ``renderer`` is ``"mujoco"``; every
task defaults to ``"mjviewer"``, so each reset just drops the old sim, its model, data, scene
and EGL context (about 250 MB with Mesa's EGL) for the cyclic garbage collector. After torch's
import (the LeRobot writer's) the process holds so many objects that Python's full
collections come seldom: the truth replay grew 2.3 -> 5.1 GB in 12 episodes, 13 GB in 100.
"""

from __future__ import annotations

import functools

_BOUND = "_anchordream_bound"


def _current_first(method, *, freeing: bool = False):
    @functools.wraps(method)
    def bound(self, *args, **kwargs):
        context = getattr(self, "gl_ctx", None)
        if context is not None and getattr(context, "_context", True):
            try:
                context.make_current()
            except Exception:
                if not freeing:   # at interpreter exit EGL may be gone; the free must still run
                    raise
        return method(self, *args, **kwargs)

    return bound


def _old_context_freed(initialize_sim):
    @functools.wraps(initialize_sim)
    def initialize(self, *args, **kwargs):
        old = getattr(self, "sim", None)
        if getattr(old, "_render_context_offscreen", None) is not None:
            # the sim <-> context cycle broken: the context is freed now, by reference count (in
            # its own GL context, the patched __del__), and the sim once the env lets it go.
            # The old sim itself stays whole (robots and controllers point at it until the
            # reset's _reset_internal points them at the new one); it just draws no more.
            old._render_context_offscreen = None
        return initialize_sim(self, *args, **kwargs)

    return initialize


def bind_render_contexts() -> None:
    """Patch robosuite's ``MjRenderContext`` so every render, pixel read, size change and free
    runs in its own GL context, and its envs so that a hard reset frees the context of the sim
    it replaces (:func:`_old_context_freed`); idempotent."""
    from robosuite.environments.base import MujocoEnv
    from robosuite.utils.binding_utils import MjRenderContext

    if not getattr(MjRenderContext, _BOUND, False):
        for name in ("render", "read_pixels", "update_offscreen_size", "__del__"):
            setattr(MjRenderContext, name, _current_first(getattr(MjRenderContext, name), freeing=name == "__del__"))
        setattr(MjRenderContext, _BOUND, True)
    if not getattr(MujocoEnv, _BOUND, False):
        MujocoEnv._initialize_sim = _old_context_freed(MujocoEnv._initialize_sim)
        setattr(MujocoEnv, _BOUND, True)
