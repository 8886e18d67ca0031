"""Runs you can trust (issue 10): one run per output, swaps that always leave a dataset,
no temporaries or workers left behind. Real processes, started, stopped and killed."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from anchordream import atomic
from anchordream.errors import AnchorDreamError
from anchordream.lock import LOCK, OutputLock, OutputLocked

HELPER = Path(__file__).with_name("trust_helper.py")


def start(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(HELPER), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def wait_for_line(process: subprocess.Popen, expected: str) -> str:
    line = process.stdout.readline()
    assert line.startswith(expected), (line, process.stderr.read() if process.poll() is not None else "")
    return line


def running(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped, does not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rpartition(")")[2].split()[0] != "Z"


def wait_until(condition, seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


def hidden_temporaries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if atomic.STALE.match(p.name))


# -- the lock ------------------------------------------------------------------------------
def test_of_two_runs_on_one_folder_one_gets_the_lock_and_the_other_names_it(tmp_path):
    start_at = str(time.time() + 1.5)  # both past their imports, then at once
    runs = [start("hold", str(tmp_path), "3", start_at) for _ in range(2)]
    outcomes = [(run.wait(timeout=20), run.stdout.read(), run.stderr.read()) for run in runs]
    winners = [out for code, out, _ in outcomes if code == 0]
    refusals = [err for code, _, err in outcomes if code == OutputLocked.exit_code]
    assert len(winners) == 1 and len(refusals) == 1, outcomes
    owner = winners[0].split()[1]
    assert refusals[0].count("\n") == 1, refusals[0]
    assert f"is in use by another run: pid {owner} on host " in refusals[0]
    assert not (tmp_path / LOCK).exists()  # released when the winner ended


def test_a_lock_left_by_a_killed_run_is_taken_over_with_a_notice(tmp_path, capsys):
    holder = start("hold", str(tmp_path), "60")
    pid = wait_for_line(holder, "locked").split()[1]
    holder.kill()
    holder.wait()
    assert json.loads((tmp_path / LOCK).read_text())["pid"] == int(pid)

    with OutputLock(tmp_path, command="anchordream synthesize m.yaml"):
        assert json.loads((tmp_path / LOCK).read_text())["pid"] == os.getpid()
    notice = capsys.readouterr().err
    assert notice.count("\n") == 1 and "taking over the lock" in notice and f"pid {pid} " in notice
    assert not (tmp_path / LOCK).exists()


def test_a_pid_reused_by_another_process_does_not_keep_the_lock(tmp_path, capsys):
    with OutputLock(tmp_path):
        record = json.loads((tmp_path / LOCK).read_text())
    # the same pid on the same boot, started at another time: a later process with a reused pid
    (tmp_path / LOCK).write_text(json.dumps({**record, "process_start": record["process_start"] - 1}))
    with OutputLock(tmp_path):
        pass
    assert "taking over the lock" in capsys.readouterr().err


def test_a_lock_from_another_host_is_refused_with_how_to_remove_it(tmp_path):
    record = {"pid": 4242, "host": "gpu-node-7", "since": "2025-01-01T00:00:00", "command": "anchordream synthesize"}
    (tmp_path / LOCK).write_text(json.dumps(record))
    with pytest.raises(OutputLocked) as refusal, OutputLock(tmp_path):
        pass
    message = str(refusal.value)
    assert "\n" not in message and "pid 4242 on host gpu-node-7" in message
    assert f"delete {tmp_path / LOCK}" in message
    assert json.loads((tmp_path / LOCK).read_text()) == record  # the other host's record stays


def test_the_lock_is_released_on_an_error_and_refuses_an_output_that_is_a_file(tmp_path):
    with pytest.raises(RuntimeError), OutputLock(tmp_path):
        raise RuntimeError("stage failed")
    assert not (tmp_path / LOCK).exists()
    (tmp_path / "file").write_text("")
    with pytest.raises(AnchorDreamError, match="cannot lock the output folder .*/file"), OutputLock(tmp_path / "file"):
        pass


# -- swaps and temporaries -----------------------------------------------------------------
def make_folder(path: Path, text: str) -> Path:
    path.mkdir(parents=True)
    (path / "content.txt").write_text(text)
    return path


@pytest.mark.parametrize("exchange", ["renameat2", "three renames"])
def test_exchange_dirs_swaps_two_folders(tmp_path, monkeypatch, exchange):
    if exchange == "renameat2":
        assert atomic._renameat2 is not None, "this Linux's libc has no renameat2"
    else:
        monkeypatch.setattr(atomic, "_renameat2", None)
    a, b = make_folder(tmp_path / "a", "A"), make_folder(tmp_path / "b", "B")
    atomic.exchange_dirs(a, b)
    assert (a / "content.txt").read_text() == "B" and (b / "content.txt").read_text() == "A"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b"]


def test_staging_dir_replaces_the_folder_and_leaves_nothing_beside_it(tmp_path):
    make_folder(tmp_path / "dataset", "old")
    with atomic.staging_dir(tmp_path / "dataset") as staging:
        assert staging.name == "dataset" and not staging.exists()
        make_folder(staging, "new")
    assert (tmp_path / "dataset" / "content.txt").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dataset"]


def test_a_run_killed_while_replacing_the_dataset_leaves_the_old_one(tmp_path):
    old = make_folder(tmp_path / "dataset", "old")
    writer = start("write-slowly", str(tmp_path))
    wait_for_line(writer, "writing")
    writer.kill()
    writer.wait()
    assert (old / "content.txt").read_text() == "old"
    assert len(hidden_temporaries(tmp_path)) == 1  # the new dataset, half written

    with OutputLock(tmp_path):
        atomic.remove_stale_temporaries(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dataset"]
    assert (old / "content.txt").read_text() == "old"


def test_stale_temporaries_are_removed_and_a_folder_left_aside_is_put_back(tmp_path):
    keep = [make_folder(tmp_path / "renders", "r"), tmp_path / "renders" / "a.mp4", tmp_path / "pipeline.json",
            make_folder(tmp_path / "generated" / "index.json", "new")]
    keep[1].write_text("video")
    keep[2].write_text("{}")
    stale = [tmp_path / ".pipeline.json.k2j4_x9a.tmp", tmp_path / "renders" / ".a.mp4.0sd8f7gh.tmp.mp4",
             make_folder(tmp_path / ".trajectories.12345.tmp", "half"),
             make_folder(tmp_path / "generated" / ".index.json.abcdefgh.old", "replaced")]
    for path in stale[:2]:
        path.write_text("half")
    aside = make_folder(tmp_path / ".dataset.q1w2e3r4.old", "the only dataset")  # killed inside a swap
    removed = atomic.remove_stale_temporaries(tmp_path)
    assert sorted(removed) == sorted([*stale, aside])
    assert not any(p.exists() for p in stale) and all(p.exists() for p in keep)
    assert (tmp_path / "dataset" / "content.txt").read_text() == "the only dataset"


# -- workers end with their parent ---------------------------------------------------------
def started_workers(tmp_path: Path) -> tuple[subprocess.Popen, list[int]]:
    parent = start("map-sleeping", str(tmp_path))
    wait_for_line(parent, "mapping")
    assert wait_until(lambda: len(list(tmp_path.glob("*.pid"))) == 2, 8), parent.stderr.read()
    return parent, [int(p.stem) for p in tmp_path.glob("*.pid")]


def test_workers_die_when_their_parent_is_killed(tmp_path):
    parent, workers = started_workers(tmp_path)
    assert all(running(pid) for pid in workers)
    parent.kill()
    parent.wait()
    assert wait_until(lambda: not any(running(pid) for pid in workers), 3), workers


@pytest.mark.parametrize(("stop_signal", "exit_code"), [(signal.SIGTERM, 128 + signal.SIGTERM),
                                                        (signal.SIGINT, -signal.SIGINT)])
def test_a_stopped_parent_stops_its_workers_at_once(tmp_path, stop_signal, exit_code):
    parent, workers = started_workers(tmp_path)
    parent.send_signal(stop_signal)
    assert parent.wait(timeout=20) == exit_code  # not after its jobs' 60 s (a loaded machine is slow to unwind)
    assert not any(running(pid) for pid in workers), workers


# -- the pipeline ------------------------------------------------------------------------
@pytest.mark.slow
def test_two_concurrent_synthesize_runs_end_with_a_dataset_and_a_one_line_refusal(tmp_path, tiny_task):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    manifest = tiny_task(tmp_path)
    out = tmp_path / "out"
    command = [shutil.which("anchordream", path=Path(sys.executable).parent), "synthesize", str(manifest)]
    first = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert wait_until(lambda: (out / LOCK).is_file() and (out / LOCK).read_text(), 60), first.communicate()
    second = subprocess.run(command, check=False, capture_output=True, text=True, timeout=120)
    assert first.poll() is None, "the first run ended before the second one tried: make it slower"
    assert second.returncode == OutputLocked.exit_code, second.stderr
    assert second.stderr.count("\n") == 1 and f"pid {first.pid} " in second.stderr, second.stderr

    assert first.wait(timeout=600) == 0, first.stderr.read()
    dataset = LeRobotDataset("local/dataset", root=out / "dataset")
    assert dataset.num_episodes == 2
    assert not (out / LOCK).exists() and hidden_temporaries(out) == []


def test_results_get_ordinary_permissions_not_tempfiles_private_ones(tmp_path):
    from anchordream import atomic

    mask = os.umask(0o022)
    try:
        atomic.write_text(tmp_path / "report.json", "{}")
        with atomic.replacing_dir(tmp_path / "renders") as folder:
            (folder / "a.txt").write_text("a")
    finally:
        os.umask(mask)
    assert (tmp_path / "report.json").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "renders").stat().st_mode & 0o777 == 0o755


@pytest.mark.slow
def test_the_same_manifest_in_two_processes_generates_identical_videos(tmp_path, tiny_task):
    """Renders were always identical; generation was not (a randomly initialised trajectory
    embedder per process). Two separate `synthesize` runs into two folders must agree."""
    from anchordream.video import read_video

    text = tiny_task(tmp_path).read_text()
    anchordream_cli = shutil.which("anchordream", path=Path(sys.executable).parent)
    for run in ("a", "b"):
        manifest = tmp_path / f"{run}.yaml"
        manifest.write_text(text.replace("output: {path: out}", f"output: {{path: {run}}}"))
        done = subprocess.run([anchordream_cli, "synthesize", "--stages", "expand,render,generate", str(manifest)],
                              capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
    videos = sorted(p.name for p in (tmp_path / "a/generated").glob("*.mp4"))
    assert videos and videos == sorted(p.name for p in (tmp_path / "b/generated").glob("*.mp4"))
    for name in videos:
        a, _ = read_video(tmp_path / "a/generated" / name)
        b, _ = read_video(tmp_path / "b/generated" / name)
        assert np.array_equal(a, b), name
