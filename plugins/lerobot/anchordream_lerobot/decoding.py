"""Which decoder LeRobot reads video features with: torchcodec where it loads, else PyAV.

LeRobot's own default tries torchcodec and, where FFmpeg's shared libraries are missing (a
bare Debian or Ubuntu), logs a sixty-line traceback before it falls back to PyAV; choosing
here first keeps that off the terminal. PyAV ships its own FFmpeg, so it decodes anywhere.
torchcodec 0.17 imports without FFmpeg and says so by ``torchcodec._core.ffmpeg_major_version``
being None (older releases raised on import); both count as "does not load".
"""

from __future__ import annotations

import importlib
from functools import cache

from anchordream.errors import AnchorDreamError


def torchcodec_loads() -> bool:
    """Whether torchcodec imports and found FFmpeg's shared libraries."""
    import contextlib
    import io

    try:
        # a failed FFmpeg load prints its tried library names on stderr: not for the user
        with contextlib.redirect_stderr(io.StringIO()):
            importlib.import_module("torchcodec.decoders")
            core = importlib.import_module("torchcodec._core")
    except (ImportError, OSError, RuntimeError):
        return False
    return getattr(core, "ffmpeg_major_version", True) is not None


@cache
def video_backend() -> str:
    """``"torchcodec"`` if it imports with its FFmpeg libraries, else ``"pyav"``."""
    if torchcodec_loads():
        return "torchcodec"
    try:
        importlib.import_module("av")
    except ImportError:
        raise AnchorDreamError("no video decoder for LeRobot datasets: install PyAV (pip install av), "
                               "or FFmpeg's shared libraries for torchcodec (apt install ffmpeg)") from None
    return "pyav"
