"""Two scripted Lift demos with both cameras at 64x64, recorded once per session; under
pytest-xdist (``--dist loadgroup``) every test here runs in one worker (the root conftest's
GROUPED), so once in all."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("robosuite", reason="robosuite is not installed: pip install --no-deps robosuite==1.5.2")

from anchordream_robosuite.record import DEFAULT_CAMERAS as CAMERAS  # noqa: E402


@pytest.fixture(scope="session")
def lift(tmp_path_factory):
    """The folder ``record`` wrote (Lift.hdf5, lerobot/, cameras/, record.json) and its summary."""
    from anchordream_robosuite.record import record

    out = tmp_path_factory.mktemp("robosuite") / "lift"
    summary = record("Lift", out, episodes=2, cameras=CAMERAS, width=64, height=64, log=lambda *_: None)
    return out, summary
