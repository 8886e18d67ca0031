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


def bind_render_contexts() -> None:
    """Patch robosuite's ``MjRenderContext`` so every render, pixel read, size change and free
    runs in its own GL context; idempotent."""
    from robosuite.utils.binding_utils import MjRenderContext

    if getattr(MjRenderContext, _BOUND, False):
        return
    for name in ("render", "read_pixels", "update_offscreen_size", "__del__"):
        setattr(MjRenderContext, name, _current_first(getattr(MjRenderContext, name), freeing=name == "__del__"))
    setattr(MjRenderContext, _BOUND, True)
