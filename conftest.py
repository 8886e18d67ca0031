"""The whole suite's defaults, for `make test` and a bare `pytest` alike.

Headless GL: MuJoCo 3.9 without ``MUJOCO_GL`` tries GLFW, which needs a display, and every
render test then fails with ``gladLoadGL error``; EGL (Mesa) renders on the CPU, else OSMesa.
On a machine with neither (their Debian packages absent: ``scripts/system-packages`` prints
the line), a test that needs one is skipped with the project's own error as the reason.

Threads: under pytest-xdist each worker would run torch (and the processes it starts) with
one OpenMP thread per core, so N workers on N cores run N^2 spinning threads; the cosmos
training tests took 4.5x longer so (397 s against 87 s for test_cosmos_objective.py in 2
workers on 2 cores). Each worker gets its share of the cores instead.

A value already set (``MUJOCO_GL=osmesa pytest``, ``OMP_NUM_THREADS=4 pytest -n 2``) wins.
"""

import os
import sys

import pytest

from anchordream.errors import AnchorDreamError  # noqa: E402
from anchordream.gl import backend_available  # noqa: E402  (ctypes probes only: no GL import)

os.environ.setdefault("MUJOCO_GL", next((b for b in ("egl", "osmesa") if backend_available(b)), "egl"))
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
#: the start of the errors anchordream.gl and the renderers raise when no headless GL works
NO_GL = ("no headless OpenGL backend works", "cannot create a headless OpenGL context")

if "PYTEST_XDIST_WORKER_COUNT" in os.environ:
    _share = max(1, (os.cpu_count() or 1) // int(os.environ["PYTEST_XDIST_WORKER_COUNT"]))
    for _name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(_name, str(_share))
    if "torch" in sys.modules:   # imported before this file (a pytest plugin): set it there too
        sys.modules["torch"].set_num_threads(int(os.environ["OMP_NUM_THREADS"]))


#: test folders whose modules are one unit of work: robosuite's share one session recording;
#: Ray's run long (a local Ray each)
GROUPED = {"plugins/robosuite/tests/": "robosuite", "plugins/ray/tests/": "ray"}
#: the units that run for minutes (seconds of test time on the 2-core machine: 2026-12-23, the
#: benchmarks' re-measured 2026-12-24 after their stages moved into one process), started first,
#: longest first. xdist's own order (the units with the most tests
#: first) started the one-test benchmark units last, and one worker then ran the validity
#: benchmark alone for 6 minutes at the end while the other idled (1754 s for 1329 s of work a
#: worker). A unit not named here is short and goes after these in collection order.
LONG_UNITS = {"robosuite": 425, "policy": 317, "ray": 276, "validity": 229}


def pytest_configure(config):
    """Keep the order :func:`pytest_collection_modifyitems` gives the units (see ``LONG_UNITS``)."""
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(items):
    """Under ``--dist loadgroup`` (make test) a test module, or a folder of ``GROUPED``, is one
    unit of work, so its fixtures are built once; a test already in an ``xdist_group`` stays there.
    The units of ``LONG_UNITS`` come first."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            module = item.nodeid.split("::")[0]
            group = next((name for folder, name in GROUPED.items() if module.startswith(folder)), module)
            item.add_marker(pytest.mark.xdist_group(group))
    items.sort(key=lambda item: -LONG_UNITS.get(_unit(item), 0))   # stable: the rest keep their order


def _unit(item) -> str:
    marker = item.get_closest_marker("xdist_group")
    return marker.args[0] if marker.args else marker.kwargs.get("name", "")


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    """A test that failed only because this machine has no headless GL is reported skipped,
    with the error (which names the Debian package to install) as the reason."""
    report = yield
    excinfo = call.excinfo
    if report.failed and excinfo is not None and excinfo.errisinstance(AnchorDreamError) \
            and any(m in str(excinfo.value) for m in NO_GL):
        report.outcome = "skipped"
        report.longrepr = (str(item.path), item.location[1] or 0, f"Skipped: {excinfo.value}")
    return report


def pytest_runtest_teardown(item):
    """A test that writes LeRobot videos with LeRobot itself (as ``lerobot-record`` does) leaves a
    root worker on SCHED_FIFO 99 (SVT-AV1's doing: anchordream_lerobot.scheduling), which then
    preempts the other workers; put it back after each test."""
    try:
        from anchordream_lerobot.scheduling import leave_realtime
    except ImportError:
        return
    leave_realtime()
