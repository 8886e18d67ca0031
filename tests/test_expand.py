"""Trajectory expansion on scripted PiPER demos: geometry, feasibility, determinism, bad input."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

import anchordream
from anchordream import hookimpl
from anchordream.cli import main as cli_main
from anchordream.errors import AnchorDreamError
from anchordream.expand import ExpandContext
from anchordream.expand.feasibility import FeasibilityParams, check_trajectory
from anchordream.expand.poses import heading, tcp_path
from anchordream.stages import RunContext
from anchordream.stages.expand import NothingAccepted, expand
from anchordream.expand.segment import SegmentOperator
from anchordream.config import load_manifest
from anchordream.plugins import get_manager
from anchordream.trajectory import Trajectory, load_trajectories

pytest.importorskip("lerobot")
RANGE, YAW = 0.06, 0.25


def expand_manifest(manifest):
    """The expand stage of a loaded manifest."""
    return expand(RunContext.from_manifest(manifest))


def _make_seed_data():
    from anchordream.demo.seed_demos import make_seed_data

    return make_seed_data


def write_manifest(folder: Path, seed: Path, *, operators: str, per_seed: int = 4,
                   executor: str = "serial", workers: int | None = None, out: str = "out") -> Path:
    execution = f"{{executor: {executor}" + (f", workers: {workers}}}" if workers else "}")
    path = folder / f"{out}.yaml"
    path.write_text(textwrap.dedent(f"""
        version: 1
        name: piper-pick-place
        seed: {{reader: lerobot, path: {seed}}}
        embodiment: {{name: piper}}
        expand:
          per_seed: {per_seed}
          seed: 7
          operators:
        """).lstrip() + textwrap.indent(textwrap.dedent(operators).strip(), "    ") + textwrap.dedent(f"""
        execution: {execution}
        output: {{path: {out}}}
        """))
    return path


CHAIN = f"""
- name: segment
- name: perturb_keystates
  params: {{range: {RANGE}, yaw: {YAW}}}
- name: recombine
  params: {{choose: nearest}}
- name: stitch
- name: ik
- name: feasibility
"""


@pytest.fixture(scope="module")
def seed_dir(tmp_path_factory) -> Path:
    return _make_seed_data()(tmp_path_factory.mktemp("seed") / "piper", episodes=3, seed=1, fps=10)


@pytest.fixture(scope="module")
def expanded(seed_dir, tmp_path_factory):
    folder = tmp_path_factory.mktemp("expand")
    manifest = load_manifest(write_manifest(folder, seed_dir, operators=CHAIN, executor="process",
                                            workers=2))
    report = expand_manifest(manifest)
    out = manifest.output.path
    return report, load_trajectories(out / "trajectories"), \
        {s.id: s for s in load_trajectories(out / "expand" / "seeds")}, folder


@pytest.fixture(scope="module")
def piper():
    return anchordream.embodiment("piper")


def test_report_counts_and_outputs(expanded):
    report, trajectories, seeds, folder = expanded
    assert report["generated"] == 12 and report["accepted"] == len(trajectories) > 0
    assert report["accepted"] + sum(report["rejected"].values()) == report["generated"]
    assert [s["id"] for s in report["seeds"]] == sorted(seeds)
    on_disk = json.loads((folder / "out/expand/report.json").read_text())
    assert on_disk["accepted"] == report["accepted"]
    assert (folder / "out/expand/paths.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    t = trajectories[0]
    assert [op["name"] for op in t.provenance["operators"]] == \
        ["segment", "perturb_keystates", "recombine", "stitch", "ik", "feasibility"]
    assert t.provenance["seed_id"] in seeds and len(t.provenance["random_seed"]) == 3


def test_expanded_key_states_lie_within_the_requested_range(expanded):
    _, trajectories, seeds, _ = expanded
    for traj in trajectories:
        seed = seeds[traj.provenance["seed_id"]]
        assert [k.object for k in traj.key_states] == [k.object for k in seed.key_states]
        for key in traj.key_states:
            src, new = seed.key_state(key.object).pose(), key.pose()
            assert np.all(np.abs(new[:2, 3] - src[:2, 3]) <= RANGE + 1e-9)
            assert new[2, 3] == pytest.approx(src[2, 3], abs=1e-12)
            turn = np.angle(np.exp(1j * (heading(new[:3, :3]) - heading(src[:3, :3]))))
            assert abs(turn) <= YAW + 1e-9


def test_the_paths_picture_draws_every_expanded_path_in_both_views(expanded, piper, tmp_path):
    from PIL import Image

    from anchordream.expand.plot import plot_paths

    _, trajectories, seeds, _ = expanded

    def inked(expanded_paths):   # pixels that are not white, in the left and the right view
        image = np.asarray(Image.open(plot_paths(list(seeds.values()), expanded_paths, piper,
                                                 tmp_path / "paths.png")).convert("L"))
        half = image.shape[1] // 2
        return (image[:, :half] < 250).sum(), (image[:, half:] < 250).sum()

    seeds_only, with_expanded = inked([]), inked(trajectories)
    assert with_expanded[0] > seeds_only[0] and with_expanded[1] > seeds_only[1]


def test_object_segments_keep_their_pose_relative_to_the_moved_object(expanded, piper):
    _, trajectories, seeds, _ = expanded
    checked = 0
    for traj in trajectories:
        tcp = tcp_path(piper, traj.joints)
        stitch = next(op for op in traj.provenance["operators"] if op["name"] == "stitch")
        eased = {e["segment"]: e["frames"][0] for e in stitch["params"]["eased"]}
        for i, seg in enumerate(traj.segments):
            if seg.kind != "object":
                continue
            source = seeds[seg.source]  # recombine may take it from another seed
            frames = eased.get(i, len(seg))
            src_tcp = tcp_path(piper, source.joints[seg.source_start:seg.source_start + frames])
            rel_new = np.linalg.inv(traj.key_state(seg.object).pose()) @ tcp[seg.start:seg.end]
            rel_src = np.linalg.inv(source.key_state(seg.object).pose()) @ src_tcp
            if i in eased:   # the same path on another time law: the ends, and every pose on it
                assert np.abs(rel_new[[0, -1], :3, 3] - rel_src[[0, -1], :3, 3]).max() < 1e-3
                gap = np.linalg.norm(rel_new[:, None, :3, 3] - rel_src[None, :, :3, 3], axis=2).min(axis=1)
                step = np.linalg.norm(np.diff(rel_src[:, :3, 3], axis=0), axis=1).max()
                assert gap.max() < 1e-3 + step / 2
            else:
                assert np.abs(rel_new[:, :3, 3] - rel_src[:, :3, 3]).max() < 1e-3
                assert np.abs(rel_new[:, :3, :3] - rel_src[:, :3, :3]).max() < 1e-2
            checked += 1
    assert checked >= 2 * len(trajectories)


def test_accepted_trajectories_pass_every_check_again_from_the_saved_files(expanded, piper):
    _, trajectories, _, folder = expanded
    for traj in load_trajectories(folder / "out/trajectories"):
        assert check_trajectory(traj, piper, FeasibilityParams(), first_only=False) == []


def test_the_same_seed_gives_the_same_trajectories(expanded, seed_dir):
    _, trajectories, _, folder = expanded
    # serial this time: the result must not depend on workers or their order
    again = expand_manifest(load_manifest(write_manifest(folder, seed_dir, operators=CHAIN, out="again")))
    repeat = load_trajectories(folder / "again/trajectories")
    assert again["accepted"] == len(trajectories)
    assert [t.id for t in repeat] == [t.id for t in trajectories]
    for a, b in zip(trajectories, repeat):
        assert np.array_equal(a.joints, b.joints) and np.array_equal(a.gripper, b.gripper)
        assert a.key_states == b.key_states


def test_time_rescale_composes_after_ik_and_refuses_before_it(seed_dir, tmp_path):
    chain = CHAIN.replace("- name: feasibility", "- name: time_rescale\n  params: {speed: 0.5}\n- name: feasibility")
    report = expand_manifest(load_manifest(write_manifest(tmp_path, seed_dir, operators=chain, per_seed=1)))
    assert report["accepted"] > 0
    assert load_trajectories(tmp_path / "out/trajectories")[0].provenance["operators"][-2]["name"] == "time_rescale"
    wrong = CHAIN.replace("- name: ik", "- name: time_rescale\n  params: {speed: 0.5}\n- name: ik")
    with pytest.raises(AnchorDreamError, match="go after the ik operator"):
        expand_manifest(load_manifest(write_manifest(tmp_path, seed_dir, operators=wrong, per_seed=1, out="w")))


def test_offsets_that_make_everything_infeasible_say_why_in_report_and_exit_code(seed_dir, tmp_path, capsys):
    chain = CHAIN.replace(f"range: {RANGE}", "range: 1.0")
    path = write_manifest(tmp_path, seed_dir, operators=chain, per_seed=2)
    assert cli_main(["expand", str(path)]) == NothingAccepted.exit_code == 3
    assert "all 6 expanded trajectories were rejected: ik_error" in capsys.readouterr().err
    report = json.loads((tmp_path / "out/expand/report.json").read_text())
    assert report["accepted"] == 0 and report["rejected"]["ik_error"] >= 1
    assert sum(report["rejected"].values()) == 6
    assert load_trajectories(tmp_path / "out/trajectories") == []


def test_a_gripper_that_never_closes_falls_back_and_says_so(expanded, piper):
    _, _, seeds, _ = expanded
    seed = next(iter(seeds.values()))
    flat = Trajectory(seed.joints, np.full(len(seed), 0.07), seed.fps, "piper", id="never-closes")
    context = ExpandContext(rng=np.random.default_rng(0), embodiment=piper)
    [out] = SegmentOperator()([flat], context)
    assert "never closes" in context.notes[0] and "'never-closes'" in context.notes[0]
    lowest = int(np.argmin(tcp_path(piper, seed.joints)[:, 2, 3]))
    assert [k.frame for k in out.key_states] == [lowest]
    assert [s.kind for s in out.segments].count("object") == 1


class BadSeeds:
    """Readers of broken seed data, registered in-process for one test."""

    class Empty:
        def read(self, path, episodes=None):
            return []

    class OneFrame:
        def read(self, path, episodes=None):
            return [Trajectory(np.zeros((1, 6)), np.zeros(1), 10.0, "piper", id="episode_000000")]

    @hookimpl
    def anchordream_register_dataset_readers(self, register):
        register("empty", self.Empty)
        register("one_frame", self.OneFrame)


@pytest.mark.parametrize("reader, message", [("empty", "has no episodes"),
                                             ("one_frame", "episode_000000 have fewer than 2 frames")])
def test_empty_and_one_frame_seed_demos_are_refused(tmp_path, seed_dir, reader, message):
    path = write_manifest(tmp_path, seed_dir, operators=CHAIN)
    path.write_text(path.read_text().replace("reader: lerobot", f"reader: {reader}"))
    manager = get_manager()
    manager.register(BadSeeds(), name="bad-seeds")
    try:
        with pytest.raises(AnchorDreamError, match=message):
            expand_manifest(load_manifest(path))
    finally:
        manager.unregister("bad-seeds")
    assert not (tmp_path / "out").exists()


def test_seed_dataset_without_the_mapped_features_lists_what_it_has(tmp_path, seed_dir, capsys):
    path = write_manifest(tmp_path, seed_dir, operators=CHAIN)
    path.write_text(path.read_text().replace("path: ", "params: {joints: 'observation.joints[0:6]'}, path: "))
    assert cli_main(["expand", str(path)]) == 2
    err = capsys.readouterr().err
    assert "no feature 'observation.joints'" in err and "observation.state" in err and "action" in err


def test_key_states_given_in_the_manifest_replace_the_gripper_events(piper):
    from anchordream.demo.seed_demos import scripted_demo

    joints, gripper, _ = scripted_demo(piper, np.random.default_rng(5), 10.0)
    seeds = [Trajectory(joints, gripper, fps=10, embodiment="piper", id=f"episode_{i:06d}") for i in range(2)]
    op = anchordream.operator("segment", key_states=[
        {"seed": "episode_000000", "frame": 20, "name": "grasp", "object": "mug"},
        {"seed": "episode_000000", "frame": 50, "name": "release", "object": "shelf"}])
    given, detected = op(seeds, ExpandContext(rng=np.random.default_rng(0), embodiment=piper))
    assert [(k.frame, k.name, k.object) for k in given.key_states] == [(20, "grasp", "mug"), (50, "release", "shelf")]
    objects = {s.object: s for s in given.segments if s.kind == "object"}
    assert set(objects) == {"mug", "shelf"}
    assert objects["mug"].start <= 20 < objects["mug"].end and objects["shelf"].start <= 50 < objects["shelf"].end
    # the key state's object frame comes from the TCP at that frame
    tcp = tcp_path(piper, joints)
    assert np.allclose(np.asarray(given.key_states[0].object_pose)[:3, 3], tcp[20, :3, 3], atol=1e-9)
    # a seed without given key states still segments at its gripper events
    assert [k.name for k in detected.key_states] == ["grasp", "release"]
    with pytest.raises(AnchorDreamError, match="past its last frame"):
        anchordream.operator("segment", key_states=[{"seed": "episode_000000", "frame": 10_000}])(
            seeds[:1], ExpandContext(rng=np.random.default_rng(0), embodiment=piper))
