"""Expansion of what real teleoperated recordings look like: seeds cleaned on read (repeated
frames, readings past a limit, grippers in another unit), lifts kept, smooth junctions,
transitions slowed instead of rejected."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

import anchordream
from anchordream.config import load_manifest
from anchordream.config.schema import SeedCleaningConfig
from anchordream.demo.seed_demos import scripted_demo, teleop_demo
from anchordream.errors import AnchorDreamError
from anchordream.expand import ExpandContext
from anchordream.expand import motion_quality as mq
from anchordream.expand.feasibility import check_trajectory
from anchordream.expand.retime import Retime
from anchordream.expand.segment import SegmentOperator
from anchordream.expand.stitch import Stitch
from anchordream.plugins import get_manager
from anchordream.stages import RunContext
from anchordream.stages.cleaning import clean_seed
from anchordream.stages.expand import expand
from anchordream.trajectory import KeyState, Segment, Trajectory, load_trajectories

pytest.importorskip("lerobot")
FPS = 30
CHAIN = """
    - name: segment
    - name: perturb_keystates
      params: {range: 0.05, yaw: 0.2}
    - name: stitch
    - name: ik
    - name: retime
    - name: feasibility
"""


@pytest.fixture(scope="module")
def piper():
    return anchordream.embodiment("piper")


def write_seeds(root: Path, demos: list[tuple[np.ndarray, np.ndarray]], fps: float = FPS) -> Path:
    """A LeRobot dataset of the given (joints, gripper) demos, through the lerobot writer."""
    def episodes():
        for joints, grip in demos:
            state = np.concatenate([joints, grip[:, None]], axis=1)
            yield {"state": state, "action": np.concatenate([state[1:], state[-1:]]), "task": "pick"}

    writer = get_manager().create("dataset_writer", "lerobot", overwrite=True)
    return writer.write(root, episodes(), fps, robot_type="piper")


def run_expand(tmp: Path, seed: Path, per_seed: int = 4, operators: str = CHAIN) -> dict:
    path = tmp / "manifest.yaml"
    path.write_text(textwrap.dedent(f"""
        version: 1
        name: teleop
        seed: {{reader: lerobot, path: {seed}}}
        embodiment: {{name: piper}}
        expand:
          per_seed: {per_seed}
          seed: 3
          operators:
        """).lstrip() + textwrap.indent(textwrap.dedent(operators).strip(), "    ")
        + f"\nexecution: {{executor: serial}}\noutput: {{path: {tmp / 'out'}}}\n")
    return expand(RunContext.from_manifest(load_manifest(path)))


@pytest.fixture(scope="module")
def teleop_seeds(piper):
    rng = np.random.default_rng(11)
    return [teleop_demo(piper, rng, FPS) for _ in range(3)]


# -- cleaning on read ----------------------------------------------------------------------
def test_repeated_frames_are_interpolated_back_to_the_motion(piper, teleop_seeds):
    joints, grip, scene = teleop_seeds[0]
    clean_joints = scene["clean"][0]
    stale = joints.copy()
    stale[100] = stale[99]             # a stale reading while the arm moves
    stale[150:152] = stale[149]        # two in a row
    traj = Trajectory(np.clip(stale, piper.lower, piper.upper), np.clip(grip, 0, 0.07), FPS, "piper")
    cleaned, done = clean_seed(traj, piper, SeedCleaningConfig())
    assert done.repeated_frames >= 3 and done.rejected is None
    for t in (100, 150, 151):
        # back within the sensor noise of the true motion, far from the stale value
        assert np.abs(cleaned.joints[t] - clean_joints[t]).max() < 3e-3
    def peak_acceleration(q):
        return np.abs(np.diff(q, n=2, axis=0)).max() * FPS ** 2

    assert peak_acceleration(traj.joints) > 30.0 > peak_acceleration(cleaned.joints)  # feasibility's bound


def test_a_one_frame_spike_is_interpolated_and_fast_motion_is_not_taken_for_one(piper, teleop_seeds):
    joints, grip, scene = teleop_seeds[0]
    clean_joints = scene["clean"][0]
    spiked = joints.copy()
    spiked[120, 3] += 0.2                      # one reading 0.2 rad off (a glitch)
    traj = Trajectory(np.clip(spiked, piper.lower, piper.upper), np.clip(grip, 0, 0.07), FPS, "piper")
    cleaned, done = clean_seed(traj, piper, SeedCleaningConfig())
    assert done.outliers == 1 and done.rejected is None
    assert abs(cleaned.joints[120, 3] - clean_joints[120, 3]) < 3e-3
    # the same motion at 0.15 rad a frame (fast, but smooth) keeps every frame
    fast = joints[::8][:40]
    traj = Trajectory(np.clip(fast, piper.lower, piper.upper), np.clip(grip[::8][:40], 0, 0.07), FPS, "piper")
    assert np.abs(np.diff(fast, axis=0)).max() > 0.05
    cleaned, done = clean_seed(traj, piper, SeedCleaningConfig())
    assert done.outliers == 0 and np.array_equal(cleaned.joints, traj.joints)


def test_a_hold_at_rest_is_not_taken_for_stale_frames(piper):
    joints, grip, _ = scripted_demo(piper, np.random.default_rng(2), 15.0)  # holds of 0.3 s, exact
    cleaned, done = clean_seed(Trajectory(joints, grip, 15.0, "piper"), piper, SeedCleaningConfig())
    assert done.repeated_frames == 0
    np.testing.assert_array_equal(cleaned.joints, joints)


def test_readings_a_hair_past_a_limit_are_clamped_farther_rejected(piper):
    joints, grip, _ = scripted_demo(piper, np.random.default_rng(3), 15.0)
    joints = joints.copy()
    joints[:5, 1] = -0.0017            # PiPER at rest: joint 2 against its lower limit of 0
    grip = grip.copy()
    grip[0], grip[-1] = 0.0702, -0.0003
    cleaned, done = clean_seed(Trajectory(joints, grip, 15.0, "piper"), piper, SeedCleaningConfig())
    assert done.rejected is None and done.clamped_joints == 5 and done.clamped_gripper == 2
    assert cleaned.joints[:, 1].min() == 0.0 and 0.0 <= cleaned.gripper.min() <= cleaned.gripper.max() <= 0.07

    far = joints.copy()
    far[10:20, 3] = piper.upper[3] + 0.4   # held there (one frame alone is a spike, interpolated)
    assert clean_seed(Trajectory(far, grip, 15.0, "piper"), piper, SeedCleaningConfig())[0] is None


def test_bad_seeds_are_left_out_with_their_reason_while_the_others_expand(tmp_path, piper):
    rng = np.random.default_rng(4)
    good = [scripted_demo(piper, rng, 15.0)[:2] for _ in range(2)]
    in_mm = (good[0][0], good[0][1] * 1000)                  # a gripper recorded in millimetres
    past = (good[1][0], good[1][1].copy())
    past[1][0], past[1][-1] = 0.0702, -0.0003                   # a hair outside: clamped, kept
    seed = write_seeds(tmp_path / "seed", [good[0], in_mm, past], fps=15)
    report = run_expand(tmp_path, seed, per_seed=2)
    seeds = {s["id"]: s for s in report["seed_cleaning"]["seeds"]}
    assert "unit: mm" in seeds["episode_000001"]["rejected"]
    assert seeds["episode_000002"]["clamped_gripper"] >= 2
    assert {s["id"] for s in report["seeds"]} == {"episode_000000", "episode_000002"}
    assert report["accepted"] >= 3, report["seeds"]
    assert any("episode_000001 left out" in note for note in report["notes"])


def test_every_seed_rejected_is_one_error_naming_why(tmp_path, piper):
    joints, grip, _ = scripted_demo(piper, np.random.default_rng(5), 15.0)
    seed = write_seeds(tmp_path / "seed", [(joints, grip * 1000)], fps=15)
    with pytest.raises(AnchorDreamError, match="every seed demo was rejected on read: .*gripper"):
        run_expand(tmp_path, seed, per_seed=1)


def test_an_out_of_range_gripper_is_a_one_line_error_in_the_render(piper):
    joints, grip, _ = scripted_demo(piper, np.random.default_rng(6), 15.0)
    traj = Trajectory(joints[:3], np.array([0.03, 70.0, 0.03]), 15.0, "piper")
    renderer = anchordream.renderer("pybullet", piper)
    try:
        with pytest.raises(AnchorDreamError, match="gripper opening 70 at frame 1 is outside"):
            renderer.render(traj, piper.default_cameras[:1])
    finally:
        renderer.close()
    assert check_trajectory(traj, piper, first_only=False)[:1] == ["gripper_range"]


# -- motion --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def teleop_run(tmp_path_factory, teleop_seeds):
    tmp = tmp_path_factory.mktemp("teleop")
    seed = write_seeds(tmp / "seed", [(j, g) for j, g, _ in teleop_seeds])
    report = run_expand(tmp, seed, per_seed=4)
    return report, load_trajectories(tmp / "out" / "expand" / "seeds"), load_trajectories(tmp / "out" / "trajectories")


def test_teleop_seeds_expand_without_rejections_and_keep_their_lifts(teleop_run, piper):
    report, seeds, accepted = teleop_run
    assert report["accepted"] >= 0.9 * report["generated"], report["rejected"]
    assert "velocity_limits" not in report["rejected"]
    for traj in accepted:
        # a held object rises before it travels: no drag along the table
        assert mq.held_drag(traj, mq.tcp_positions(piper, traj)) <= 0.005


def test_junctions_are_as_smooth_as_the_seeds(teleop_run, piper):
    _, seeds, accepted = teleop_run
    fps = seeds[0].fps
    seed_change = np.percentile(np.concatenate(
        [mq.velocity_changes(mq.tcp_positions(piper, s), fps) for s in seeds]), 99)
    worst = max(mq.junction_velocity_change(t, mq.tcp_positions(piper, t)) for t in accepted)
    assert worst <= 1.5 * seed_change
    # and the transitions join their segments in velocity and acceleration
    joins = [j for traj in accepted for op in traj.provenance["operators"] if op["name"] == "stitch"
             for j in op["params"]["junctions"]]
    assert sum(j.startswith("C2") for j in joins) >= 0.8 * len(joins), joins


def test_a_local_junction_matches_the_boundary_motion_and_stays_near_the_straight_line():
    from anchordream.expand.stitch import local_profile

    fps, T, blend = 30.0, 1.8, 0.4
    x0, x1 = np.array([0.25, 0.0, 0.30]), np.array([0.30, 0.10, 0.12])
    v0, a0 = np.zeros(3), np.zeros(3)
    v1, a1 = np.array([-0.02, 0.03, -0.24]), np.array([0.1, 0.2, -0.2])   # arriving in a descent
    t = np.arange(int(T * fps) + 1) / fps
    xyz = local_profile(x0, v0, a0, x1, v1, a1, T, t, blend)
    assert np.allclose(xyz[0], x0) and np.allclose(xyz[-1], x1)
    # velocity and acceleration at the junction: those of the segment it joins (finite
    # differences of the last frames, on a dense grid)
    dense = np.linspace(T - 1e-3, T, 3)
    end = local_profile(x0, v0, a0, x1, v1, a1, T, np.r_[t[:-1], dense], blend)[-3:]
    assert np.allclose((end[2] - end[1]) / 5e-4, v1, atol=2e-3)
    assert np.allclose((end[2] - 2 * end[1] + end[0]) / 5e-4 ** 2, a1, atol=0.05)
    # off the straight line by no more than about 0.2 x velocity x blend
    line = x0 + (x1 - x0) * ((xyz - x0) @ (x1 - x0) / np.sum((x1 - x0) ** 2))[:, None]
    assert np.linalg.norm(xyz - line, axis=1).max() <= 0.25 * np.linalg.norm(v1) * blend


def test_a_junction_the_robot_cannot_follow_whole_carries_its_motion_in_part_else_locally():
    from anchordream.expand.stitch import StitchParams, _Boundary, transition

    fps, n = 30.0, 20
    s = np.arange(n)[:, None] / fps
    # a lift going on at 0.1 m/s, then a place approach descending at 0.12 m/s, 20 cm away:
    # carried over the whole move, that motion swings the path 7-8 cm off the straight line
    up = np.tile(np.eye(4), (n, 1, 1))
    up[:, :3, 3] = [0.2, -0.1, 0.10] + s * [0.0, 0.0, 0.10]
    down = np.tile(np.eye(4), (n, 1, 1))
    down[:, :3, 3] = [0.25, 0.1, 0.22] + s * [0.0, 0.0, -0.12]
    start = _Boundary(up, range(n - 5, n), fps, at_end=True)
    end = _Boundary(down, range(0, 5), fps, at_end=False)
    line_a, line_b = start.pose[:3, 3], end.pose[:3, 3]

    def within(reach):   # a workspace that ends `reach` metres from the straight path
        def near_the_line(poses):
            p = poses[:, :3, 3] - line_a
            d = line_b - line_a
            return np.linalg.norm(p - np.outer(p @ d / (d @ d), d), axis=1).max() <= reach
        return near_the_line

    params, motion = StitchParams(), (2.0, 40.0)
    assert transition(start, end, fps, params, motion).joint == "C2"
    # 2 cm of room: the lift goes on over the whole move, at a quarter of its speed (the
    # segments are eased to it: the held object keeps rising, as the seed's did)
    poses, joined, carried = transition(start, end, fps, params, motion, within(0.02))
    assert (joined, carried) == ("C0", (0.25, 0.25))
    v = np.diff(poses[:, :3, 3], axis=0) * fps
    assert np.linalg.norm(v[-1] - 0.25 * end.v) < 0.02 and np.linalg.norm(v[0] - 0.25 * start.v) < 0.02
    # 1 cm: not even that; the whole motion is matched near the junctions only, not stopped
    poses, joined, carried = transition(start, end, fps, params, motion, within(0.01))
    assert (joined, carried) == ("C2 local", (1.0, 1.0))
    v = np.diff(poses[:, :3, 3], axis=0) * fps
    assert np.linalg.norm(v[-1] - end.v) < 0.02 and np.linalg.norm(v[0] - start.v) < 0.02


def test_an_eased_segment_keeps_its_path_and_ramps_its_speed_within_the_bounds():
    from anchordream.expand.poses import eased_frames, resample_poses

    fps, n, speed = 30.0, 31, 0.25
    line = np.tile(np.eye(4), (n, 1, 1))
    line[:, :3, 3] = [0.2, 0.1, 0.15] + np.arange(n)[:, None] / fps * [0.0, 0.0, -speed]
    for rate, seconds in ((0.0, 0.3), (0.5, 0.2)):
        at = eased_frames(n, fps, (rate, seconds), None)
        assert at[0] == 0 and at[-1] == n - 1 and np.all(np.diff(at) > 0)
        z = resample_poses(line, at)[:, 2, 3]
        v = np.diff(z) * fps
        assert abs(abs(v[0]) - rate * speed) <= 0.05 * speed       # starts at the part carried
        assert np.allclose(np.abs(v[-5:]), speed)                  # then moves as before
        # longer by half the speed it gives up over the ramp, rounded to whole frames
        assert len(at) - n == round(seconds * (1 - rate) / 2 * fps)
        peak = np.abs(np.diff(v)).max() * fps
        assert peak <= 1.15 * 1.875 * (1 - rate) * speed / seconds
    assert eased_frames(5, fps, (0.0, 0.5), None) is None           # no room for that ramp


def test_a_junction_that_cannot_carry_the_segments_motion_eases_the_segment_not_stops():
    # the object segment leaves B back towards A at 0.2 m/s; with no room to swing past B the
    # transition arrives at rest: the segment then starts from rest along its own path
    fps, n_free, n_obj = 30.0, 30, 30
    n = n_free + n_obj
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:n_free, :3, 3] = [0.1, 0.0, 0.2]
    poses[n_free:, :3, 3] = [0.3, 0.0, 0.2] + np.arange(n_obj)[:, None] / fps * [-0.2, 0.0, 0.0]
    joints = np.zeros((n, 6))
    grip = np.r_[np.full(n_free + 10, 0.05), np.zeros(n_obj - 10)]
    grasp = KeyState(n_free + 10, "grasp", tuple(map(tuple, poses[n_free + 10].tolist())), "object0")
    traj = Trajectory(joints, grip, fps, "piper", ee_path=poses, key_states=[grasp],
                      segments=[Segment(0, n_free, "free"), Segment(n_free, n, "object", "object0")])
    stitched = Stitch(max_overshoot=0.002, max_acceleration=2.0, max_jerk=40.0)(
        [traj], ExpandContext(np.random.default_rng(0)))[0]
    junctions = next(op for op in stitched.provenance["operators"] if op["name"] == "stitch")["params"]["junctions"]
    assert junctions == ["C0 eased"]
    entry = stitched.segments[1].start
    xyz = stitched.ee_path[:, :3, 3]
    v = np.diff(xyz, axis=0) * fps
    assert np.linalg.norm(v[entry - 1]) < 0.01 and np.linalg.norm(v[entry]) < 0.05   # from rest
    assert np.linalg.norm(v[-1] - [-0.2, 0, 0]) < 1e-6                                  # then as before
    assert np.linalg.norm(np.diff(v, axis=0), axis=1).max() * fps <= 1.15 * 2.0           # no jump
    # the grasp stays where it was on the path, with the gripper closing there
    key = stitched.key_states[0]
    assert np.allclose(xyz[key.frame], poses[n_free + 10, :3, 3], atol=0.01)
    assert stitched.gripper[key.frame - 2] == pytest.approx(0.05) and stitched.gripper[-1] == 0


def test_the_grasp_segment_ends_once_the_tcp_has_left_the_object(piper):
    joints, grip, _ = teleop_demo(piper, np.random.default_rng(8), FPS, noise=0.0, repeat_rate=0.0)
    traj = Trajectory(joints, grip, FPS, "piper")
    seg = SegmentOperator(leave_height=0.05)([traj], ExpandContext(np.random.default_rng(0), piper))[0]
    grasp = next(k for k in seg.key_states if k.name == "grasp")
    owner = next(s for s in seg.segments if s.start <= grasp.frame < s.end)
    z = mq.tcp_positions(piper, seg)[:, 2]
    assert z[owner.end - 1] - z[grasp.frame] >= 0.05            # the lift is in the segment
    assert z[owner.end - 2] - z[grasp.frame] < 0.05             # and it ends there


def test_a_transition_too_fast_for_the_joints_is_slowed_not_rejected(piper):
    joints, grip, _ = scripted_demo(piper, np.random.default_rng(9), 15.0)
    fast = np.concatenate([joints[:30:6], joints[30:60], joints[60:]])  # the first move 6x faster
    fast_grip = np.concatenate([grip[:30:6], grip[30:60], grip[60:]])
    shift = 30 - len(joints[:30:6])
    traj = Trajectory(fast, fast_grip, 15.0, "piper", key_states=[KeyState(40 - shift, "grasp", None, "object0")],
                      segments=[Segment(0, 30 - shift, "free"), Segment(30 - shift, 60 - shift, "object", "object0"),
                                Segment(60 - shift, len(fast), "free")])
    assert "velocity_limits" in check_trajectory(traj, piper, first_only=False)
    context = ExpandContext(np.random.default_rng(0), piper)
    out = Retime()([traj], context)[0]
    assert "velocity_limits" not in check_trajectory(out, piper, first_only=False)
    first, obj = out.segments[0], out.segments[1]
    assert len(first) > 30 - shift                               # slowed: more frames
    np.testing.assert_array_equal(out.joints[obj.start:obj.end], fast[30 - shift:60 - shift])  # kept
    assert out.key_states[0].frame == obj.start + 10             # the grasp moved with its segment
    assert context.counts["retimed transitions"] == 1 and context.counts["retimed seconds added"] > 0
    assert np.abs(np.diff(out.joints, axis=0)).max() * 15.0 <= piper.velocity_limits.max() * 0.95 + 1e-6
