"""Contract tests for plugins: subclass one, say which component to build, get its tests.

Each class below holds the tests of one kind of component: what the pipeline relies on
from every renderer, backbone, dataset reader, dataset writer or trajectory operator,
whoever wrote it. A plugin's own test module subclasses it (the name must start with
``Test`` for pytest to collect it), names the component in class attributes and, where the
base class cannot know how, provides a fixture::

    from anchordream.testing import OperatorContract

    class TestTimeRescale(OperatorContract):
        operator_name = "time_rescale"
        operator_params = {"speed": 0.5, "jitter": 0.2}

Any fixture of the base class can be overridden the same way (a fixture method of the same
name), for example to build the component differently or to test it on other data.
Everything expensive is built once per class. This module needs only pytest and numpy to
import; components are built through the plugin manager inside fixtures, so that torch,
mujoco or lerobot are imported only by the tests that use them.
"""

from __future__ import annotations

import copy
import dataclasses
import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

import anchordream

from .camera import CameraSpec, resolve_cameras
from .errors import AnchorDreamError
from .expand.base import ExpandContext
from .generation import GenerationSettings, plan_windows
from .trajectory import Trajectory

__all__ = ["BackboneContract", "DatasetReaderContract", "DatasetWriterContract", "OperatorContract",
           "RendererContract", "assert_same_clip", "assert_trajectories_equal", "raises_one_line", "sweep"]


@contextmanager
def raises_one_line(match: str | None = None) -> Iterator[pytest.ExceptionInfo]:
    """Like ``pytest.raises(AnchorDreamError)``, and the message is one non-empty line: the
    CLI prints it as the whole answer to the user."""
    with pytest.raises(AnchorDreamError, match=match) as info:
        yield info
    text = str(info.value)
    assert text.strip() and "\n" not in text, f"not a one-line message: {text!r}"


def assert_trajectories_equal(a: Trajectory, b: Trajectory) -> None:
    """Every field of ``a`` and ``b`` equal, arrays exactly."""
    for name in ("id", "embodiment", "task", "fps", "segments", "key_states", "provenance", "recording"):
        assert getattr(a, name) == getattr(b, name), f"{a.id!r}: {name} differs"
    np.testing.assert_array_equal(a.joints, b.joints, err_msg=f"{a.id!r}: joints differ")
    np.testing.assert_array_equal(a.gripper, b.gripper, err_msg=f"{a.id!r}: gripper differs")
    assert (a.ee_path is None) == (b.ee_path is None), f"{a.id!r}: only one has a planned path"
    if a.ee_path is not None:
        np.testing.assert_array_equal(a.ee_path, b.ee_path, err_msg=f"{a.id!r}: ee_path differs")


#: how far apart (mean absolute difference, grey levels 0-255) two runs' generated clips of one
#: trajectory may be: the same seed and inputs, but a BLAS whose rounding follows memory alignment
#: (MKL on some CPUs) moves a few pixels by a level, and the mp4's bytes with them (CI, 2026-12-24)
RERUN_LEVELS = 1.0


def assert_same_clip(a: np.ndarray, b: np.ndarray, what: str = "clip") -> None:
    """``a`` and ``b`` (T, H, W, C; uint8, or floats in 0-1) are one clip generated twice: the same
    shape, and within :data:`RERUN_LEVELS` of each other."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, f"{what}: shapes {a.shape} and {b.shape}"
    levels = [np.asarray(x, dtype=np.float64) * (1 if x.dtype == np.uint8 else 255) for x in (a, b)]
    apart = float(np.abs(levels[0] - levels[1]).mean())
    assert apart <= RERUN_LEVELS, f"{what}: {apart:.2f} grey levels apart (at most {RERUN_LEVELS})"


def sweep(embodiment, frames: int) -> Trajectory:
    """From the embodiment's home pose, joint 1 turning through 1.2 rad (within its limits)
    while the gripper closes."""
    q = np.tile(np.asarray(embodiment.home, dtype=np.float64), (frames, 1))
    q[:, 0] = np.clip(q[:, 0] + np.linspace(-0.6, 0.6, frames), embodiment.lower[0], embodiment.upper[0])
    gripper = np.linspace(embodiment.max_opening, 0.0, frames)
    return Trajectory(q, gripper, fps=10, embodiment=embodiment.name, id="sweep")


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def _close(component: Any) -> None:
    close = getattr(component, "close", None)
    if close is not None:
        close()


# -- renderers ---------------------------------------------------------------------------
class RendererContract:
    """A renderer built as ``anchordream.renderer(renderer_name, embodiment, **renderer_params)``,
    drawing the embodiment ``embodiment_name`` from its default cameras at a small size."""

    renderer_name: str
    embodiment_name: str
    renderer_params: ClassVar[dict[str, Any]] = {}
    width, height = 64, 48
    frames = 3
    background = (40, 90, 160)

    @classmethod
    def build_renderer(cls, embodiment, **params):
        return anchordream.renderer(cls.renderer_name, embodiment, **{**cls.renderer_params, **params})

    @pytest.fixture(scope="class")
    @classmethod
    def embodiment(cls):
        return anchordream.embodiment(cls.embodiment_name)

    @pytest.fixture(scope="class")
    @classmethod
    def renderer(cls, embodiment):
        renderer = cls.build_renderer(embodiment)
        yield renderer
        _close(renderer)

    @pytest.fixture(scope="class")
    @classmethod
    def cameras(cls, embodiment) -> list[CameraSpec]:
        """The embodiment's default cameras (fixed ones and those riding on a link)."""
        small = [c.model_copy(update={"width": cls.width, "height": cls.height})
                 for c in embodiment.default_cameras]
        return resolve_cameras(small, embodiment.default_cameras)

    @pytest.fixture(scope="class")
    @classmethod
    def trajectory(cls, embodiment) -> Trajectory:
        return sweep(embodiment, cls.frames)

    @pytest.fixture(scope="class")
    @classmethod
    def result(cls, renderer, trajectory, cameras):
        return renderer.render(trajectory, cameras)

    def test_every_camera_gives_rgb_mask_and_depth_per_frame(self, result, trajectory, cameras):
        assert result.cameras == [c.name for c in cameras]
        for cam in cameras:
            view = result[cam.name]
            frames = (len(trajectory), cam.height, cam.width)
            assert view.rgb.shape == (*frames, 3) and view.rgb.dtype == np.uint8, cam.name
            assert view.mask.shape == frames and view.mask.dtype == bool, cam.name
            assert view.depth.shape == frames and view.depth.dtype == np.float32, cam.name

    def test_the_mask_is_where_the_depth_is_positive_on_black(self, result):
        for name in result.cameras:
            view = result[name]
            assert np.isfinite(view.depth).all() and (view.depth >= 0).all(), name
            np.testing.assert_array_equal(view.mask, view.depth > 0, err_msg=name)
            assert (view.rgb[~view.mask] == 0).all(), f"{name}: the default background is black"

    def test_fixed_cameras_see_the_robot_at_the_depth_of_its_flange(self, result, trajectory, cameras,
                                                                   embodiment):
        fixed = [c for c in cameras if c.attach_to is None]
        assert fixed, f"{embodiment.name} has no fixed default camera to test with"
        for cam in fixed:
            view = result[cam.name]
            assert view.coverage.min() > 0.01, f"{cam.name}: the robot is (nearly) out of view"
            for t, q in enumerate(trajectory.joints):
                (uv,), (depth,) = cam.project(embodiment.fk(q, frame="flange")[:3, 3])
                u, v = np.round(uv).astype(int)
                assert 0 <= u < cam.width and 0 <= v < cam.height, f"{cam.name}: flange out of view"
                # the flange lies on the robot's surface or just inside it: a 1-pixel rim
                near = view.depth[t, max(v - 1, 0):v + 2, max(u - 1, 0):u + 2]
                assert (near > 0).any(), f"{cam.name} frame {t}: no robot where the flange projects"
                # depth is metres along the optical axis, what cam.project gives
                assert np.abs(near[near > 0] - depth).min() < 0.05, (cam.name, t, near.max(), depth)

    def test_an_attached_camera_moves_with_its_link(self, renderer, trajectory, cameras, embodiment):
        attached = [c for c in cameras if c.attach_to is not None]
        fixed = [c for c in cameras if c.attach_to is None]
        if not attached or not fixed:
            pytest.skip(f"{embodiment.name} has no default camera on a link")
        # an open gripper seen from the wrist stays put while the arm swings ...
        steady = trajectory.replace(gripper=np.full(len(trajectory), embodiment.max_opening))
        result = renderer.render(steady, cameras)
        for cam in attached:
            mask = result[cam.name].mask
            assert mask[0].any(), f"{cam.name} sees nothing of its own link"
            assert _iou(mask[0], mask[-1]) > 0.9, cam.name
        # ... while a fixed camera sees it move
        assert _iou(result[fixed[0].name].mask[0], result[fixed[0].name].mask[-1]) < 0.9

    def test_the_same_input_renders_the_same_pixels(self, renderer, result, trajectory, cameras):
        renderer.render(trajectory.replace(joints=trajectory.joints[::-1].copy()), cameras)
        again = renderer.render(trajectory, cameras)
        for name in result.cameras:
            for field in ("rgb", "mask", "depth"):
                np.testing.assert_array_equal(getattr(again[name], field), getattr(result[name], field),
                                              err_msg=f"{name} {field}")

    def test_one_renderer_renders_trajectories_of_other_lengths_and_sizes(self, renderer, embodiment,
                                                                          cameras):
        longer = sweep(embodiment, self.frames + 2)
        smaller = [CameraSpec(c.name, c.width // 2, c.height // 2, c.K * [[0.5], [0.5], [1]], c.pose,
                              c.attach_to) for c in cameras]
        shared = renderer.render(longer, smaller)
        fresh = self.build_renderer(embodiment)
        try:
            alone = fresh.render(longer, smaller)
        finally:
            _close(fresh)
        for cam in smaller:
            assert shared[cam.name].rgb.shape == (len(longer), cam.height, cam.width, 3)
            np.testing.assert_array_equal(shared[cam.name].rgb, alone[cam.name].rgb, err_msg=cam.name)
            np.testing.assert_array_equal(shared[cam.name].depth, alone[cam.name].depth, err_msg=cam.name)

    def test_a_background_colour_changes_only_pixels_off_the_robot(self, embodiment, result, trajectory,
                                                                   cameras):
        renderer = self.build_renderer(embodiment, background=self.background)
        try:
            coloured = renderer.render(trajectory, cameras)
        finally:
            _close(renderer)
        for name in result.cameras:
            plain, view = result[name], coloured[name]
            np.testing.assert_array_equal(view.mask, plain.mask, err_msg=name)
            np.testing.assert_array_equal(view.rgb[view.mask], plain.rgb[plain.mask], err_msg=name)
            assert (view.rgb[~view.mask] == self.background).all(), name

    def test_segmentation_on_request_labels_exactly_the_robot_pixels(self, embodiment, result, trajectory,
                                                                      cameras):
        renderer = self.build_renderer(embodiment, segmentation=True)
        try:
            labelled = renderer.render(trajectory, cameras)
        finally:
            _close(renderer)
        for name in result.cameras:
            seg = labelled[name].segmentation
            assert seg.dtype == np.int16 and seg.shape == result[name].mask.shape, name
            np.testing.assert_array_equal(seg >= 0, result[name].mask, err_msg=name)
            assert seg.max() < len(labelled.link_names), name

    def test_a_wrong_joint_count_is_refused(self, renderer, trajectory, cameras):
        n = trajectory.joints.shape[1]
        with raises_one_line():
            renderer.render(trajectory.replace(joints=np.zeros((len(trajectory), n + 1))), cameras)

    def test_nan_joints_are_refused(self, renderer, trajectory, cameras):
        joints = trajectory.joints.copy()
        joints[1, 0] = np.nan
        with raises_one_line():
            renderer.render(joints, cameras)

    def test_a_trajectory_of_another_embodiment_is_refused(self, renderer, trajectory, cameras):
        with raises_one_line():
            renderer.render(trajectory.replace(embodiment=f"not-{trajectory.embodiment}"), cameras)

    def test_a_camera_on_an_unknown_link_is_refused(self, renderer, trajectory, cameras):
        cam = cameras[0]
        with raises_one_line():
            renderer.render(trajectory, [CameraSpec("ghost", cam.width, cam.height, cam.K, np.eye(4),
                                                    attach_to="no_such_link")])


# -- backbones ---------------------------------------------------------------------------
class BackboneContract:
    """A built backbone. The subclass provides the fixtures ``backbone`` (built its own way)
    and ``embodiment`` (what the test trajectories are for); renders are random frames."""

    prompt = "pick up the cube and place it on the target"
    height = width = 32
    frames = 9
    settings = GenerationSettings(steps=1, guidance=1.0, window=9, condition_frames=1, seed=0)

    @pytest.fixture(scope="class")
    @classmethod
    def backbone(cls):
        pytest.fail(f"{cls.__name__} must define a 'backbone' fixture returning a built backbone")

    @pytest.fixture(scope="class")
    @classmethod
    def embodiment(cls):
        pytest.fail(f"{cls.__name__} must define an 'embodiment' fixture (the trajectories' robot)")

    @classmethod
    def render(cls, frames: int, views: int = 1, seed: int = 0):
        rng = np.random.default_rng(seed)
        out = [rng.integers(0, 256, (frames, cls.height, cls.width, 3), dtype=np.uint8) for _ in range(views)]
        return out[0] if views == 1 else out

    @classmethod
    def generate(cls, backbone, embodiment, frames: int | None = None, views: int = 1, **settings):
        frames = frames or cls.frames
        return backbone.generate(cls.render(frames, views), cls.prompt, sweep(embodiment, frames),
                                 dataclasses.replace(cls.settings, **settings))

    @pytest.fixture(scope="class")
    @classmethod
    def one_view(cls, backbone, embodiment):
        return cls.generate(backbone, embodiment)

    def test_one_view_gives_one_uint8_frame_per_render_frame(self, one_view):
        assert len(one_view.views) == 1
        assert one_view.views[0].shape == (self.frames, self.height, self.width, 3)
        assert one_view.views[0].dtype == np.uint8
        np.testing.assert_array_equal(one_view.frames, one_view.views[0])

    def test_two_views_give_one_uint8_frame_per_render_frame_each(self, backbone, embodiment):
        result = self.generate(backbone, embodiment, views=2)
        assert [v.shape for v in result.views] == [(self.frames, self.height, self.width, 3)] * 2
        assert all(v.dtype == np.uint8 for v in result.views)

    def test_the_same_seed_gives_the_same_video_another_seed_another(self, backbone, embodiment, one_view):
        again = self.generate(backbone, embodiment)
        np.testing.assert_array_equal(again.frames, one_view.frames, err_msg="the same seed, another video")
        other = self.generate(backbone, embodiment, seed=self.settings.seed + 1)
        assert not np.array_equal(other.frames, one_view.frames), "another seed, the same video"

    def test_a_render_longer_than_the_window_is_generated_window_by_window(self, backbone, embodiment):
        window, condition = self.settings.window, self.settings.condition_frames
        frames = window + (window - condition) // 2  # a second window, padded past the render's end
        result = self.generate(backbone, embodiment, frames=frames)
        assert result.frames.shape == (frames, self.height, self.width, 3)
        planned = plan_windows(frames, window, condition)
        assert [r.window for r in result.windows] == planned, \
            f"{frames} frames in windows of {window}: expected {planned}, got {[r.window for r in result.windows]}"
        first, second = result.windows
        np.testing.assert_array_equal(result.frames[:window], first.frames[:window])
        # the second window continues from frames of the video already made
        np.testing.assert_array_equal(second.condition_frames,
                                      result.frames[second.window.start:second.window.start + condition])

    @pytest.mark.parametrize("prompt", ["", "   "])
    def test_an_empty_prompt_is_refused(self, backbone, embodiment, prompt):
        with raises_one_line():
            backbone.generate(self.render(self.frames), prompt, sweep(embodiment, self.frames),
                              self.settings)

    def test_a_render_and_trajectory_of_different_lengths_are_refused(self, backbone, embodiment):
        with raises_one_line():
            backbone.generate(self.render(self.frames), self.prompt,
                              sweep(embodiment, self.frames - 2), self.settings)

    def test_a_render_that_is_not_uint8_is_refused(self, backbone, embodiment):
        with raises_one_line():
            backbone.generate(self.render(self.frames).astype(np.float32) / 255, self.prompt,
                              sweep(embodiment, self.frames), self.settings)


# -- dataset readers ---------------------------------------------------------------------
class DatasetReaderContract:
    """A reader built as ``anchordream.dataset_reader(reader_name, **reader_params)``. The
    subclass provides the fixture ``dataset``: the path of a small dataset in its format,
    with at least two episodes (and videos, if the reader has ``read_videos``)."""

    reader_name: str
    reader_params: ClassVar[dict[str, Any]] = {}

    @pytest.fixture(scope="class")
    @classmethod
    def dataset(cls) -> Path:
        pytest.fail(f"{cls.__name__} must define a 'dataset' fixture: the path of a small "
                    "dataset it wrote in the reader's format")

    @pytest.fixture(scope="class")
    @classmethod
    def reader(cls):
        return anchordream.dataset_reader(cls.reader_name, **cls.reader_params)

    @pytest.fixture(scope="class")
    @classmethod
    def trajectories(cls, reader, dataset) -> list[Trajectory]:
        return reader.read(dataset)

    def test_reads_every_episode_under_its_own_id(self, trajectories):
        assert len(trajectories) >= 2, "the dataset fixture should hold at least two episodes"
        assert all(isinstance(t, Trajectory) for t in trajectories)
        ids = [t.id for t in trajectories]
        assert len(set(ids)) == len(ids), f"ids repeat: {ids}"

    def test_each_episode_has_finite_joints_a_gripper_and_a_positive_fps(self, trajectories):
        joints = {t.joints.shape[1] for t in trajectories}
        assert len(joints) == 1 and joints != {0}, f"joint counts per episode: {joints}"
        for t in trajectories:
            assert len(t) >= 1 and np.isfinite(t.joints).all(), t.id
            assert t.gripper.shape == (len(t),) and np.isfinite(t.gripper).all(), t.id
            assert t.fps > 0, t.id

    def test_reading_one_episode_gives_that_episode(self, reader, dataset, trajectories):
        for i, expected in enumerate(trajectories):
            (alone,) = reader.read(dataset, [i])
            assert_trajectories_equal(alone, expected)

    def test_an_episode_out_of_range_is_refused(self, reader, dataset, trajectories):
        with raises_one_line():
            reader.read(dataset, [len(trajectories)])

    def test_a_missing_path_is_refused(self, reader, tmp_path):
        with raises_one_line():
            reader.read(tmp_path / "no-such-dataset")

    def test_videos_have_one_frame_per_trajectory_step(self, reader, dataset, trajectories):
        if not hasattr(reader, "read_videos"):
            pytest.skip(f"{self.reader_name} reads no videos")
        videos = reader.read_videos(dataset)
        assert len(videos) == len(trajectories)
        for views, t in zip(videos, trajectories):
            assert views, f"{t.id}: no camera"
            for camera, frames in views.items():
                assert frames.dtype == np.uint8 and frames.ndim == 4 and frames.shape[-1] == 3, camera
                assert len(frames) == len(t), f"{t.id} {camera}: {len(frames)} frames for {len(t)} steps"


# -- dataset writers ---------------------------------------------------------------------
class DatasetWriterContract:
    """A writer built as ``anchordream.dataset_writer(writer_name, **writer_params)``. The
    subclass implements :meth:`read_back`, reading a written dataset with the format's own
    tools, so the test compares what was written with what another reader sees."""

    writer_name: str
    writer_params: ClassVar[dict[str, Any]] = {}
    fps = 10
    lengths = (5, 7)
    cameras = ("front", "wrist")
    height, width = 32, 48
    #: mean absolute difference (0-255) allowed between a written and a read frame: lossy codecs
    video_tolerance = 8.0

    def read_back(self, path: Path) -> list[dict[str, Any]]:
        """The episodes at ``path`` in order, each ``{"state": (T, d), "action": (T, d),
        "task": str, "videos": {camera: (T, H, W, 3) uint8}}``."""
        raise NotImplementedError(f"{type(self).__name__} must implement read_back(path)")

    @pytest.fixture(scope="class")
    @classmethod
    def writer(cls):
        return anchordream.dataset_writer(cls.writer_name, **cls.writer_params)

    @classmethod
    def episode(cls, i: int, length: int) -> dict[str, Any]:
        rng = np.random.default_rng(i)
        y, x = np.mgrid[:cls.height, :cls.width]
        videos = {}
        for c, camera in enumerate(cls.cameras):
            # smooth frames (a lossy codec keeps them), moving in time, different per camera
            frames = [np.stack([(x * 4 + t * 12 + 80 * c) % 256, y * 6, np.full_like(x, 60 + 120 * c)], axis=-1)
                      for t in range(length)]
            videos[camera] = np.asarray(frames, dtype=np.uint8)
        return {"videos": videos, "state": rng.normal(size=(length, 7)), "action": rng.normal(size=(length, 7)),
                "task": f"task {i}", "state_names": [f"s{j}" for j in range(7)],
                "action_names": [f"a{j}" for j in range(7)]}

    @pytest.fixture(scope="class")
    @classmethod
    def episodes(cls) -> list[dict[str, Any]]:
        return [cls.episode(i, n) for i, n in enumerate(cls.lengths)]

    @pytest.fixture(scope="class")
    @classmethod
    def written(cls, writer, episodes, tmp_path_factory) -> tuple[Path, Path]:
        target = tmp_path_factory.mktemp("written") / "dataset"
        return target, writer.write(target, episodes, cls.fps)

    def test_write_returns_the_dataset_path(self, written):
        target, returned = written
        assert Path(returned) == target and target.exists()

    def test_written_episodes_read_back_equal(self, written, episodes):
        back = self.read_back(written[0])
        assert len(back) == len(episodes)
        for i, (got, ep) in enumerate(zip(back, episodes)):
            for key in ("state", "action"):
                np.testing.assert_array_equal(np.asarray(got[key], np.float32), np.asarray(ep[key], np.float32),
                                              err_msg=f"episode {i} {key}")
            assert got["task"] == ep["task"], i
            assert set(got["videos"]) == set(ep["videos"]), i
            for camera, frames in ep["videos"].items():
                read = np.asarray(got["videos"][camera])
                assert read.shape == frames.shape, (i, camera, read.shape)
                error = np.abs(read.astype(np.int16) - frames).mean()
                assert error < self.video_tolerance, f"episode {i} {camera}: mean error {error:.1f}"

    def test_an_existing_path_is_refused_and_left_as_it_was(self, writer, episodes, tmp_path):
        target = tmp_path / "dataset"
        target.mkdir()
        (target / "keep.txt").write_text("mine")
        with raises_one_line():
            writer.write(target, episodes, self.fps)
        assert [p.name for p in target.iterdir()] == ["keep.txt"]
        assert (target / "keep.txt").read_text() == "mine"

    def test_mismatched_streams_are_refused_and_leave_nothing_behind(self, writer, episodes, tmp_path):
        bad = {**episodes[1], "action": episodes[1]["action"][:-1]}
        with raises_one_line():
            # the first episode is fine: a writer may have started on it already
            writer.write(tmp_path / "dataset", [episodes[0], bad], self.fps)
        assert list(tmp_path.iterdir()) == [], "a failed write left files behind"


# -- trajectory operators ----------------------------------------------------------------
class OperatorContract:
    """An operator built as ``anchordream.operator(operator_name, **operator_params)`` and
    applied to ``inputs``: by default scripted pick-and-place demos of ``embodiment_name``
    passed through the operators in ``upstream`` (what the chain puts before this one).

    ``changes`` names what the operator may change among the fields every other operator
    keeps: ``"object_segments"`` (each object segment's object, source and source start),
    ``"key_states"`` (each key state's name and object) and ``"object_poses"``.
    """

    operator_name: str
    operator_params: ClassVar[dict[str, Any]] = {}
    upstream: ClassVar[list[tuple[str, dict[str, Any]]]] = [("segment", {})]
    changes: frozenset[str] = frozenset()
    embodiment_name = "piper"
    seed_count = 2
    fps = 10.0

    @pytest.fixture(scope="class")
    @classmethod
    def embodiment(cls):
        return anchordream.embodiment(cls.embodiment_name)

    @pytest.fixture(scope="class")
    @classmethod
    def seeds(cls, embodiment) -> list[Trajectory]:
        """Scripted pick-and-place demos as a reader returns them (no segments yet)."""
        from .demo.seed_demos import TASK, scripted_demo

        rng = np.random.default_rng(0)
        out = []
        for i in range(cls.seed_count):
            joints, gripper, _ = scripted_demo(embodiment, rng, cls.fps)
            out.append(Trajectory(joints, gripper, fps=cls.fps, embodiment=embodiment.name, task=TASK,
                                  id=f"episode_{i:06d}", provenance={"episode": i}))
        return out

    @classmethod
    def context(cls, embodiment, prepared: list[Trajectory], seed: int = 0) -> ExpandContext:
        return ExpandContext(rng=np.random.default_rng(seed), embodiment=embodiment, seeds=prepared)

    @classmethod
    def chain(cls, operators, trajectories, embodiment, prepared) -> list[Trajectory]:
        for name, params in operators:
            trajectories = anchordream.operator(name, **params)(trajectories, cls.context(embodiment, prepared))
        assert trajectories, f"the upstream operators {cls.upstream} rejected every seed"
        return trajectories

    @classmethod
    def split(cls) -> int:
        """How many upstream operators prepare the seeds once, as the expansion stage does:
        those up to the last ``segment``."""
        names = [name for name, _ in cls.upstream]
        return len(names) - names[::-1].index("segment") if "segment" in names else 0

    @pytest.fixture(scope="class")
    @classmethod
    def prepared(cls, embodiment, seeds) -> list[Trajectory]:
        """The seeds as the operators' context holds them (``context.seeds``): segmented."""
        return cls.chain(cls.upstream[:cls.split()], seeds, embodiment, seeds)

    @pytest.fixture(scope="class")
    @classmethod
    def inputs(cls, embodiment, prepared) -> list[Trajectory]:
        return cls.chain(cls.upstream[cls.split():], prepared, embodiment, prepared)

    @pytest.fixture(scope="class")
    @classmethod
    def operator(cls):
        return anchordream.operator(cls.operator_name, **cls.operator_params)

    @pytest.fixture(scope="class")
    @classmethod
    def outputs(cls, operator, inputs, embodiment, prepared) -> list[Trajectory]:
        return operator(inputs, cls.context(embodiment, prepared))

    @classmethod
    def kept(cls, traj: Trajectory) -> dict[str, Any]:
        fields = {
            "id": traj.id, "task": traj.task, "embodiment": traj.embodiment,
            "object_segments": [(s.object, s.source, s.source_start) for s in traj.segments if s.kind == "object"],
            "key_states": [(k.name, k.object) for k in traj.key_states],
            "object_poses": [k.object_pose for k in traj.key_states],
        }
        return {k: v for k, v in fields.items() if k not in cls.changes}

    def test_returns_trajectories_of_its_inputs(self, outputs, inputs):
        assert outputs, "every input was rejected; give the contract inputs this operator accepts"
        assert all(isinstance(t, Trajectory) for t in outputs)
        assert {t.id for t in outputs} <= {t.id for t in inputs}

    def test_the_same_random_seed_gives_the_same_output(self, operator, outputs, inputs, embodiment, prepared):
        again = operator(inputs, self.context(embodiment, prepared))
        assert len(again) == len(outputs)
        for a, b in zip(again, outputs):
            assert_trajectories_equal(a, b)

    def test_records_its_step_after_the_earlier_ones(self, outputs, inputs):
        before = {t.id: t.provenance.get("operators", []) for t in inputs}
        for t in outputs:
            steps = t.provenance["operators"]
            assert steps[-1]["name"] == self.operator_name, t.id
            assert steps[:-1] == before[t.id], f"{t.id}: earlier steps changed"
            json.dumps(t.provenance)  # saved as JSON in the trajectory file

    def test_keeps_the_fields_it_does_not_change(self, outputs, inputs):
        by_id = {t.id: t for t in inputs}
        for t in outputs:
            before, after = self.kept(by_id[t.id]), self.kept(t)
            for field, value in before.items():
                assert after[field] == value, f"{t.id}: {field} changed from {value} to {after[field]}"

    def test_segments_and_key_states_stay_inside_the_trajectory(self, outputs):
        for t in outputs:
            if t.segments:
                assert t.segments[0].start == 0 and t.segments[-1].end == len(t), t.id
                assert all(a.end == b.start for a, b in zip(t.segments, t.segments[1:])), t.id
                assert all(len(s) > 0 for s in t.segments), t.id
            assert all(0 <= k.frame < len(t) for k in t.key_states), t.id

    def test_never_changes_its_input(self, operator, inputs, embodiment, prepared):
        before = copy.deepcopy(inputs)
        operator(inputs, self.context(embodiment, prepared, seed=1))
        for a, b in zip(inputs, before):
            assert_trajectories_equal(a, b)
