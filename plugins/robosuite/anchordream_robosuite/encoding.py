"""``--video CODEC[:PIX_FMT[:CRF]]``: how the recorder and the replay encode their LeRobot videos.

Both write through the lerobot dataset writer, whose ``video`` parameter (codec, pix_fmt, crf)
this option fills; unset, LeRobot's default (SVT-AV1, yuv420p, crf 30), which halves the colour
resolution of a 96x96 camera. ``h264:yuv444p:10`` keeps colour at full resolution. The writer
checks what it is given (SVT-AV1 encodes 4:2:0 only, H.264's crf goes to 51) before any
recording starts.
"""

from __future__ import annotations

import argparse

HELP = ("encode the LeRobot videos with CODEC (libsvtav1, h264, hevc), PIX_FMT (yuv420p, yuv444p) and "
        "CRF, e.g. h264:yuv444p:10 (unset: LeRobot's default, libsvtav1:yuv420p:30)")


def video_encoding(text: str) -> dict:
    """``"h264:yuv444p:10"`` -> ``{"codec": "h264", "pix_fmt": "yuv444p", "crf": 10}``; the parts
    left out keep the writer's defaults."""
    parts = text.split(":")
    if not 1 <= len(parts) <= 3 or not all(parts):
        raise argparse.ArgumentTypeError(f"{text!r} is not CODEC[:PIX_FMT[:CRF]], e.g. h264:yuv444p:10")
    encoding: dict = dict(zip(("codec", "pix_fmt"), parts[:2]))
    if len(parts) == 3:
        try:
            encoding["crf"] = int(parts[2])
        except ValueError:
            raise argparse.ArgumentTypeError(f"the CRF of {text!r} must be a whole number, e.g. 10") from None
    return encoding


def option(video: dict) -> str:
    """The ``--video`` text of an encoding: ``{"codec": "h264", "pix_fmt": "yuv444p", "crf": 10}`` -> ``"h264:yuv444p:10"``."""
    parts = [video["codec"], video.get("pix_fmt", "yuv420p")] + ([str(video["crf"])] if "crf" in video else [])
    return ":".join(parts)


def lerobot_writer(overwrite: bool, video: dict | None):
    """The lerobot dataset writer with ``video`` (None: LeRobot's default encoding)."""
    from anchordream.plugins import get_manager

    return get_manager().create("dataset_writer", "lerobot", overwrite=overwrite, **({"video": video} if video else {}))
