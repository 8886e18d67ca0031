"""`synthesize` on the tiny task (tiny random Cosmos model, CPU) with the ray executor: the same
episodes as the process executor (state and action bit for bit, videos within a BLAS's
rounding); an actor killed in the middle of the generate stage, and a driver killed and run
again, end with exactly the expected episodes."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from anchordream import atomic
from anchordream.pipeline import Pipeline
from anchordream.testing import assert_same_clip
from anchordream.video import read_video

from .conftest import tiny_task

pytestmark = pytest.mark.slow
PER_SEED = 3
RAY = "{executor: ray, params: {actors: 1}}"


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("ray-synthesize")


@pytest.fixture(scope="module")
def by_process(root) -> Path:
    """The reference: the tiny task synthesized with ``executor: process`` (2 workers)."""
    manifest = tiny_task(root, "process", "{executor: process, workers: 2}", PER_SEED)
    Pipeline.from_manifest(manifest).run()
    return root / "process"


def episodes(out: Path) -> dict[str, dict[str, object]]:
    """Per trajectory id: its generated video's frames, and its dataset arrays."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/dataset", root=out / "dataset")
    table = dataset.hf_dataset.with_format("numpy")[:]   # every column, as arrays
    ids = [t["id"] for t in json.loads((out / "dataset/meta/anchordream_provenance.json").read_text())["trajectories"]]
    assert dataset.num_episodes == len(ids)
    found = {}
    for episode, traj_id in enumerate(ids):
        rows = table["episode_index"] == episode
        video = out / "generated" / f"{traj_id}.mp4"
        found[traj_id] = {"frames": read_video(video)[0],
                          "action": table["action"][rows], "state": table["observation.state"][rows],
                          "camera": np.stack([np.asarray(dataset[int(i)]["observation.images.front"])
                                              for i in np.flatnonzero(rows)])}
    return found


def assert_same_episodes(out: Path, reference: Path) -> None:
    ours, theirs = episodes(out), episodes(reference)
    assert list(ours) == list(theirs) and len(ours) >= 2
    for traj_id, episode in theirs.items():
        for name in ("action", "state"):
            assert np.array_equal(ours[traj_id][name], episode[name]), (traj_id, name)
        for name in ("frames", "camera"):   # generated again elsewhere: within a BLAS's rounding
            assert_same_clip(ours[traj_id][name], episode[name], f"{traj_id} {name}")
    index = json.loads((out / "generated/index.json").read_text())
    assert sorted(index) == sorted(theirs)                                       # recorded once each
    assert sorted(p.stem for p in (out / "generated").glob("*.mp4")) == sorted(theirs)
    assert not [p for p in out.rglob("*") if atomic.STALE.match(p.name)]        # no temporaries left


def expanded_like(reference: Path, out: Path) -> None:
    """Start ``out`` where ``reference`` was once expanded (same manifest but the output and
    executor, neither of which expansion depends on), so a test of what follows skips it."""
    out.mkdir()
    for name in ("trajectories", "expand"):
        shutil.copytree(reference / name, out / name)
    shutil.copy(reference / ".input-hashes.json", out / ".input-hashes.json")
    record = json.loads((reference / "pipeline.json").read_text())
    (out / "pipeline.json").write_text(json.dumps({"stages": {"expand": record["stages"]["expand"]}}))


def wait_for_a_video(index: Path, running) -> None:
    """Until the first video is recorded in ``index`` (others to come), or ``running()`` is false."""
    wait_until(lambda: not running() or (index.is_file() and json.loads(index.read_text() or "{}")), 600)


def test_ray_synthesizes_the_same_episodes_as_process(local_ray, root, by_process):
    done = Pipeline.from_manifest(tiny_task(root, "ray", RAY, PER_SEED)).run()
    assert done["generate"]["generated_now"] == len(json.loads((by_process / "generated/index.json").read_text()))
    assert_same_episodes(root / "ray", by_process)


def test_an_actor_killed_during_generation_loses_and_duplicates_nothing(local_ray, root, by_process):
    ray = local_ray
    out = root / "ray-actor-killed"
    expanded_like(by_process, out)
    pipeline = Pipeline.from_manifest(tiny_task(root, out.name, RAY, PER_SEED))
    outcome: dict[str, object] = {}

    def run() -> None:
        try:
            outcome["done"] = pipeline.run()
        except BaseException as exc:  # noqa: BLE001 - reported below
            outcome["error"] = exc

    thread = threading.Thread(target=run)
    thread.start()
    index = out / "generated/index.json"
    wait_for_a_video(index, thread.is_alive)
    actors = [a["name"] for a in ray.util.list_named_actors(all_namespaces=True) if a["name"].startswith("anchordream-")]
    assert len(actors) == 1, (actors, outcome)
    generated_before = len(json.loads(index.read_text()))
    ray.kill(ray.get_actor(actors[0]), no_restart=False)
    thread.join(timeout=600)
    assert not thread.is_alive() and "error" not in outcome, outcome.get("error")
    assert outcome["done"]["expand"] == "skipped (up to date)"
    assert generated_before < outcome["done"]["generate"]["generated_now"]      # it was killed with work left
    assert_same_episodes(out, by_process)


def descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            if child not in found:
                found.add(child)
                todo.append(child)
    return found


def command_line(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def wait_until(condition, seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.2)
    return condition()


def running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        return False


def test_a_killed_driver_run_again_resumes_and_ends_with_exactly_the_expected_episodes(root, by_process):
    out = root / "ray-driver-killed"
    expanded_like(by_process, out)
    manifest = tiny_task(root, out.name, "{executor: ray, params: {num_cpus: 2, actors: 1}}", PER_SEED)
    command = [shutil.which("anchordream", path=Path(sys.executable).parent), "synthesize", str(manifest)]
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    driver = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    index = out / "generated/index.json"
    wait_for_a_video(index, lambda: driver.poll() is None)
    assert driver.poll() is None, driver.communicate()
    ray_processes = descendants(driver.pid)                 # its Ray: GCS, raylet, workers, the actor
    assert ray_processes
    driver.send_signal(signal.SIGKILL)
    driver.wait()
    done_before = set(json.loads(index.read_text()))
    expected = set(json.loads((by_process / "generated/index.json").read_text()))
    assert done_before < expected, "the run ended before it was killed: make it longer"
    # the model-holding actor, the workers, the raylet and GCS end with the driver; Ray's two
    # agents (dashboard, runtime env) notice the raylet's end and leave within a minute or two
    agents = {p for p in ray_processes if "Agent" in command_line(p)}
    assert wait_until(lambda: not any(running(p) for p in ray_processes - agents), 30), \
        [command_line(p) for p in ray_processes if running(p)]

    again = subprocess.run(command, check=False, capture_output=True, text=True, timeout=900, env=env)
    assert again.returncode == 0, again.stderr
    assert wait_until(lambda: not any(running(p) for p in agents), 180), [command_line(p) for p in agents]
    record = json.loads((out / "pipeline.json").read_text())["stages"]
    assert record["generate"]["generated_now"] == len(expected - done_before)   # it went on where it stopped
    assert record["generate"]["reused"] == len(done_before)
    assert_same_episodes(out, by_process)
