"""`synthesize` streams render -> generate -> write: a trajectory goes on as soon as it can,
the writer gets the episodes in the trajectories' order whatever order their videos finish in,
a stream stopped half way resumes with only what is missing, and an executor that has only
``map`` still runs it. The tiny task's seed demos (two), rendered as they are (no expansion)."""

from __future__ import annotations

import json
import multiprocessing
import time
from pathlib import Path

import numpy as np
import pytest
from pydantic import BaseModel, ConfigDict

from anchordream import hookimpl
from anchordream.errors import AnchorDreamError
from anchordream.executors import ProcessExecutor
from anchordream.pipeline import Pipeline
from anchordream.plugins import get_manager
from anchordream.testing import assert_same_clip

STREAMED = ("render", "generate", "write")


class WatchingParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    fail_at: int | None = None


class WatchingWriter:
    """The lerobot writer, noting for each episode it is handed which renders and videos were
    there then (in ``<output>/seen.json``); ``fail_at``: it fails when handed that episode."""

    Params = WatchingParams

    def __init__(self, fail_at: int | None = None):
        self.fail_at = fail_at

    def write(self, path, episodes, fps, robot_type=None):
        from anchordream_lerobot.writer import LeRobotWriter

        out = Path(path).parent.parent   # the staging folder's, beside <output>/dataset
        seen = []

        def watched():
            for i, episode in enumerate(episodes):
                seen.append({"id": episode["provenance"]["id"],
                             "renders": sorted(p.stem for p in (out / "renders").glob("*.mp4")),
                             "videos": sorted(p.stem for p in (out / "generated").glob("*.mp4"))})
                (out / "seen.json").write_text(json.dumps(seen))
                if i == self.fail_at:
                    raise AnchorDreamError(f"the writer failed at episode {i}")
                yield episode

        return LeRobotWriter().write(path, watched(), fps, robot_type=robot_type)


class Reversing:
    """Finishes a stream's stateful jobs in the reverse order of its items (and has no ``stream``)."""

    workers = 1

    def map(self, fn, items, description="jobs"):
        return [fn(item) for item in items]

    def stream_with_state(self, factory, fn, items, description="jobs", total=None):
        state = factory()
        return iter(reversed([(i, fn(state, item)) for i, item in enumerate(items)]))


class OnlyMap:
    """A third party's executor from before streams: only ``map``."""

    workers = 1

    def map(self, fn, items, description="jobs"):
        return [fn(item) for item in items]


class StreamingTestPlugin:
    @hookimpl
    def anchordream_register_dataset_writers(self, register):
        register("watching", WatchingWriter)

    @hookimpl
    def anchordream_register_executors(self, register):
        register("reversing", Reversing)
        register("only-map", OnlyMap)


@pytest.fixture(scope="module", autouse=True)
def plugin():
    manager = get_manager()
    manager.register(StreamingTestPlugin(), name="streaming-test", distribution="tests")
    try:
        yield
    finally:
        manager.unregister("streaming-test")


@pytest.fixture(scope="module")
def root(tmp_path_factory, tiny_task) -> Path:
    from anchordream.demo.seed_demos import make_seed_data

    root = tmp_path_factory.mktemp("streaming")
    tiny_task(root)
    make_seed_data(root / "seed", episodes=2, seed=2, fps=5)
    return root


def manifest(root: Path, name: str, executor: str = "serial", writer: str = "lerobot", params: str = "{}") -> Path:
    text = (root / "manifest.yaml").read_text()
    text = text.replace("execution: {executor: serial}", f"execution: {{executor: {executor}}}")
    text = text.replace("output: {path: out}", f"output: {{path: {name}, writer: {writer}, params: {params}}}")
    path = root / f"{name}.yaml"
    path.write_text(text)
    return path


def dataset(out: Path) -> list[dict]:
    """Per episode, in the dataset's order: its trajectory id, arrays, its camera frames and the
    frames of the generated video of that trajectory."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from anchordream.video import read_video

    ds = LeRobotDataset("local/dataset", root=out / "dataset")
    table = ds.hf_dataset.with_format("numpy")[:]
    ids = [t["id"] for t in json.loads((out / "dataset/meta/anchordream_provenance.json").read_text())["trajectories"]]
    assert ds.num_episodes == len(ids)
    episodes = []
    for k, traj_id in enumerate(ids):
        rows = table["episode_index"] == k
        episodes.append({"id": traj_id, "state": table["observation.state"][rows], "action": table["action"][rows],
                         "camera": np.stack([np.asarray(ds[int(i)]["observation.images.front"])
                                             for i in np.flatnonzero(rows)]),
                         "video": read_video(out / "generated" / f"{traj_id}.mp4")[0]})
    return episodes


def assert_same_dataset(out: Path, reference: Path) -> None:
    """``out`` holds ``reference``'s episodes in its order: the same trajectories, their state and
    action exactly, each episode as long as its trajectory, and its video (and the dataset's camera)
    what the reference generated for it. The tiny random model paints much the same noise for
    either trajectory, so the order is told by the state, the action and the length."""
    ours, theirs = dataset(out), dataset(reference)
    assert [e["id"] for e in ours] == [e["id"] for e in theirs]
    assert len({len(e["state"]) for e in theirs}) == len(theirs)   # the lengths tell the episodes apart
    for a, b in zip(ours, theirs, strict=True):
        for name in ("state", "action"):
            assert np.array_equal(a[name], b[name]), (a["id"], name)
        for name in ("video", "camera"):
            assert len(a[name]) == len(a["state"]), (a["id"], name)
            assert_same_clip(a[name], b[name], f"{a['id']} {name}")
    assert sorted(json.loads((out / "generated/index.json").read_text())) == sorted(e["id"] for e in theirs)


@pytest.fixture(scope="module")
def streamed(root) -> tuple[Pipeline, dict]:
    """The serial executor's stream, watched by the writer."""
    pipeline = Pipeline.from_manifest(manifest(root, "serial", writer="watching"), stages=STREAMED)
    return pipeline, pipeline.run(STREAMED)


def test_each_trajectory_is_rendered_generated_and_written_before_the_next_is_rendered(streamed):
    pipeline, done = streamed
    ids = [t.id for t in pipeline.trajectories()]
    assert len(ids) == 2
    assert done["render"]["rendered_now"] == 2 and done["generate"]["generated_now"] == 2
    seen = json.loads((pipeline.out / "seen.json").read_text())
    # the serial executor runs one job at a time, each as soon as it can: so when the writer is
    # handed episode k, exactly the first k + 1 trajectories are rendered and generated
    assert seen == [{"id": i, "renders": ids[:k + 1], "videos": ids[:k + 1]} for k, i in enumerate(ids)]
    record = json.loads((pipeline.out / "pipeline.json").read_text())["stages"]
    assert [record[s]["status"] for s in STREAMED] == ["done"] * 3
    assert set(Pipeline.from_manifest(pipeline.manifest.source).run(STREAMED).values()) == {"skipped (up to date)"}


def test_episodes_reach_the_writer_in_trajectory_order_whatever_order_videos_finish_in(root, streamed):
    pipeline = Pipeline.from_manifest(manifest(root, "reversed", executor="reversing"), stages=STREAMED)
    done = pipeline.run(STREAMED)
    assert done["generate"]["generated_now"] == 2
    index = json.loads((pipeline.out / "generated/index.json").read_text())
    ids = [t.id for t in pipeline.trajectories()]
    assert list(index) == ids[::-1]                 # recorded as they finished: last first
    assert_same_dataset(pipeline.out, streamed[0].out)   # written in trajectory order all the same


def test_a_stream_stopped_half_way_resumes_with_only_what_is_missing(root, streamed):
    stopped = manifest(root, "stopped", writer="watching", params="{fail_at: 0}")
    with pytest.raises(AnchorDreamError, match="the writer failed at episode 0"):
        Pipeline.from_manifest(stopped, stages=STREAMED).run(STREAMED)
    out = root / "stopped"
    assert not (out / "dataset").exists()
    record = out / "pipeline.json"
    assert not record.is_file() or not set(json.loads(record.read_text()).get("stages", {})) & set(STREAMED)
    ids = [t.id for t in streamed[0].trajectories()]
    assert list(json.loads((out / "generated/index.json").read_text())) == ids[:1]   # serial: one at a time

    # on with a third party's executor that has only `map`: the stream runs on it too
    again = manifest(root, "stopped", executor="only-map")
    done = Pipeline.from_manifest(again, stages=STREAMED).run(STREAMED)
    assert (done["render"]["rendered_now"], done["render"]["reused"]) == (1, 1)
    assert done["generate"] == {"videos": 2, "generated_now": 1, "reused": 1}
    assert_same_dataset(out, streamed[0].out)


def test_a_closed_process_stream_stops_its_workers_at_once():
    before = set(multiprocessing.active_children())
    jobs = ProcessExecutor(workers=2).stream(time.sleep, [0.0, 600.0, 600.0, 600.0])
    assert next(jobs) == (0, None)
    workers = set(multiprocessing.active_children()) - before
    assert len(workers) == 2 and all(w.is_alive() for w in workers)
    jobs.close()                                   # not after the 600 s jobs
    assert not any(w.is_alive() for w in workers)
