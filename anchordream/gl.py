"""Headless OpenGL: pick a backend before any GL library is imported.

MuJoCo (through PyOpenGL) binds to one GL platform when it is first imported, chosen by the
``MUJOCO_GL`` and ``PYOPENGL_PLATFORM`` environment variables, and cannot switch afterwards.
So :func:`select_gl_backend` runs first, probes what this machine offers with plain ctypes
(no GL import), and sets both variables:

- on a machine with an NVIDIA GPU: EGL (hardware, no display needed);
- on a CPU: EGL through Mesa (llvmpipe) if it finds a device, else OSMesa;
- ``ANCHORDREAM_GL=egl|osmesa`` (or an explicit ``MUJOCO_GL``) overrides the choice.

When nothing works the error names the Debian package to install.

Mesa's CPU rasteriser (llvmpipe) spreads one context over all cores (``LP_NUM_THREADS``),
so several rendering processes would fight over them; :func:`limit_render_threads` gives
each worker its share, before its first context is created.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
from pathlib import Path

from .errors import AnchorDreamError

ENV = "ANCHORDREAM_GL"
BACKENDS = ("egl", "osmesa")

_EGL_PLATFORM_DEVICE_EXT = 0x313F

PACKAGES = {  #: the Debian packages each backend needs
    "egl": "libegl1 and libegl-mesa0 (on an NVIDIA machine: the driver's libnvidia-egl)",
    "osmesa": "libosmesa6",
}

_selected: str | None = None


def has_nvidia_gpu() -> bool:
    return Path("/dev/nvidiactl").exists()


def egl_device_count() -> int:
    """EGL devices usable without a display (0 if libEGL or its vendor library is missing)."""
    try:
        egl = ctypes.CDLL("libEGL.so.1")
    except OSError:
        return 0
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    query_ptr = egl.eglGetProcAddress(b"eglQueryDevicesEXT")
    display_ptr = egl.eglGetProcAddress(b"eglGetPlatformDisplayEXT")
    if not query_ptr or not display_ptr:
        return 0
    query = ctypes.CFUNCTYPE(ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_void_p),
                             ctypes.POINTER(ctypes.c_int))(query_ptr)
    get_display = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_uint, ctypes.c_void_p,
                                   ctypes.c_void_p)(display_ptr)
    devices = (ctypes.c_void_p * 8)()
    count = ctypes.c_int(0)
    if not query(8, devices, ctypes.byref(count)):
        return 0
    usable = 0
    egl.eglInitialize.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_int)]
    for i in range(count.value):
        display = get_display(_EGL_PLATFORM_DEVICE_EXT, devices[i], None)
        major, minor = ctypes.c_int(), ctypes.c_int()
        # left initialised, never terminated: EGL hands every caller of the process the same
        # display of a device, so terminating it would end the contexts MuJoCo or robosuite
        # made on it (EGL_BAD_DISPLAY at their next make_current); initialising twice is a no-op
        if display and egl.eglInitialize(display, ctypes.byref(major), ctypes.byref(minor)):
            usable += 1
    return usable


def osmesa_available() -> bool:
    for name in ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"):
        try:
            ctypes.CDLL(name)
            return True
        except OSError:
            continue
    return False


def backend_available(backend: str) -> bool:
    """Whether ``backend`` (egl, osmesa) works on this machine, probed without importing GL.
    The probe loads Mesa (and with it its libLLVM) into the process: triton goes first."""
    _load_triton_first()
    return egl_device_count() > 0 if backend == "egl" else osmesa_available()


def _requested() -> tuple[str | None, str]:
    for var in (ENV, "MUJOCO_GL"):
        value = os.environ.get(var, "").strip().lower()
        if value:
            return value, var
    return None, ""


def _load_triton_first() -> None:
    """Import triton now, when it is installed and not yet imported.

    triton (torch's kernel compiler, installed with CUDA builds of torch) carries its own LLVM.
    Once Mesa's llvmpipe has loaded its libLLVM into a process, importing triton kills it
    (SIGSEGV in libtriton's initialisers; seen with torch 2.14.1, triton 3.8 and Mesa 22.3 on
    this CPU machine), and torch imports triton lazily (``torch._dynamo``, through
    torchvision and diffusers), long after rendering: the generate stage after the render
    stage in one process. The other order is safe."""
    if "triton" in sys.modules:
        return
    import importlib.util

    try:
        if importlib.util.find_spec("triton") is not None:
            import triton  # noqa: F401
    except Exception:  # a broken triton is torch's to report, not a reason to stop rendering
        pass


def select_gl_backend() -> str:
    """Choose and configure the headless GL backend for this process; returns its name."""
    global _selected
    if _selected is not None:
        return _selected
    _load_triton_first()
    requested, var = _requested()
    if requested is not None:
        if requested not in BACKENDS:
            raise AnchorDreamError(f"{var}={requested!r} is not a headless GL backend; "
                                   f"use one of: {', '.join(BACKENDS)}")
        if not backend_available(requested):
            raise AnchorDreamError(
                f"{var}={requested} but {requested.upper()} does not work on this machine; "
                f"install the Debian package(s) {PACKAGES[requested]} (apt-get install), "
                f"or unset {var} to choose automatically")
        backend = requested
    else:
        order = ["egl"] if has_nvidia_gpu() else ["egl", "osmesa"]
        backend = next((b for b in order if backend_available(b)), None)
        if backend is None:
            wanted = " or ".join(PACKAGES[b] for b in order)
            raise AnchorDreamError(
                "no headless OpenGL backend works on this machine: install the Debian package(s) "
                f"{wanted} (apt-get install), then retry; or pick one with {ENV}=egl|osmesa")
    platform = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    if platform and platform != backend:
        raise AnchorDreamError(f"PYOPENGL_PLATFORM={platform} conflicts with the GL backend {backend}; "
                               f"unset PYOPENGL_PLATFORM or set {ENV}={platform}")
    if "OpenGL" in sys.modules and not platform:
        raise AnchorDreamError("PyOpenGL was imported before the GL backend was chosen; "
                               f"set {ENV}=egl|osmesa in the environment before starting Python")
    os.environ["MUJOCO_GL"] = backend
    os.environ["PYOPENGL_PLATFORM"] = backend
    _selected = backend
    return backend


def limit_render_threads(threads: int) -> None:
    """Cap llvmpipe's rasteriser threads in this process (a user's ``LP_NUM_THREADS`` wins).

    Mesa reads the variable when a GL context's screen is created, so call this before the
    first renderer of the process is built.
    """
    os.environ.setdefault("LP_NUM_THREADS", str(max(1, int(threads))))
