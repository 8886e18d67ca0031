"""The processes tests/test_runs_you_can_trust.py starts, stops and kills.

``python trust_helper.py hold FOLDER SECONDS [START_AT]``: take the output lock (at the
time ``START_AT`` if given), print ``locked <pid>``, hold it for SECONDS.
``python trust_helper.py write-slowly OUTPUT``: run the write stage with a writer that
prints ``writing`` halfway through its dataset and then sleeps.
``python trust_helper.py map-sleeping PID_FOLDER``: a ProcessExecutor map whose jobs record
their worker's pid in PID_FOLDER and sleep.
Each prints an AnchorDreamError as one line on stderr and exits with its code.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from types import SimpleNamespace

from anchordream import hookimpl
from anchordream.errors import AnchorDreamError


def hold(folder: str, seconds: str, start_at: str | None = None) -> None:
    from anchordream.lock import OutputLock

    if start_at is not None:
        time.sleep(max(0.0, float(start_at) - time.time()))
    with OutputLock(folder):
        print(f"locked {os.getpid()}", flush=True)
        time.sleep(float(seconds))


class SlowWriter:
    def write(self, path, episodes, fps, robot_type=None) -> Path:
        path = Path(path)
        (path / "meta").mkdir(parents=True)
        (path / "meta" / "info.json").write_text('{"new": true}')
        print("writing", flush=True)
        time.sleep(60)
        return path


class SlowWriterPlugin:
    @hookimpl
    def anchordream_register_dataset_writers(self, register):
        register("slow", SlowWriter)


def write_slowly(output: str) -> None:
    from anchordream.plugins import get_manager
    from anchordream.stages import write

    get_manager().register(SlowWriterPlugin(), name="slow-writer", distribution="tests")
    run = SimpleNamespace(out=Path(output), manifest=SimpleNamespace(output=SimpleNamespace(writer="slow", params={})),
                          embodiment=SimpleNamespace(name="toy"))
    write.write(run, [SimpleNamespace(fps=10, id="t0", provenance={}, recording=None)], {}, replace_ours=True)


def sleep_in_worker(job: tuple[str, int]) -> int:
    folder, index = job
    (Path(folder) / f"{os.getpid()}.pid").touch()
    time.sleep(60)
    return index


def map_sleeping(pid_folder: str) -> None:
    import signal

    from anchordream.executors import ProcessExecutor

    # Ctrl-C as at a terminal: a shell that starts us in the background (CI's) ignores SIGINT,
    # and an ignored signal is inherited
    signal.signal(signal.SIGINT, signal.default_int_handler)
    print("mapping", flush=True)
    ProcessExecutor(workers=2).map(sleep_in_worker, [(pid_folder, i) for i in range(4)])


if __name__ == "__main__":
    command, *args = sys.argv[1:]
    try:
        {"hold": hold, "write-slowly": write_slowly, "map-sleeping": map_sleeping}[command](*args)
    except AnchorDreamError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(exc.exit_code)
