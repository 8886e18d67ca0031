"""IK, trajectory IK, collisions and reachability on the real PiPER and Panda models."""

from __future__ import annotations

import math

import numpy as np
import pytest

import anchordream
from anchordream.errors import AnchorDreamError

N_TARGETS = 200
POS_TOL, ROT_TOL = 1e-3, math.radians(0.5)


@pytest.fixture(scope="module", params=["piper", "panda"])
def robot(request):
    return anchordream.embodiment(request.param)


def pose_error(robot, q, T, frame="tcp"):
    reached = robot.fk(q, frame)
    rot = math.acos(np.clip((np.trace(reached[:3, :3].T @ T[:3, :3]) - 1) / 2, -1, 1))
    return np.linalg.norm(reached[:3, 3] - T[:3, 3]), rot


def reachable_targets(robot, n=N_TARGETS, seed=0):
    """Targets made by FK of random in-limit configurations: reachable by construction."""
    rng = np.random.default_rng(seed)
    qs = rng.uniform(robot.lower, robot.upper, size=(n, robot.dof))
    return qs, robot.fk(qs, "tcp"), rng


def check_solution(robot, result, T):
    assert result.q is not None
    assert np.all(result.q >= robot.lower) and np.all(result.q <= robot.upper)
    pos, rot = pose_error(robot, result.q, T)  # measured again, independently of the solver
    assert pos < POS_TOL and rot < ROT_TOL


def test_ik_from_a_nearby_seed(robot):
    qs, targets, rng = reachable_targets(robot)
    successes = 0
    for q, T in zip(qs, targets):
        seed = np.clip(q + rng.uniform(-0.3, 0.3, robot.dof), robot.lower, robot.upper)
        result = robot.ik(T, seed)
        if result.success:
            successes += 1
            check_solution(robot, result, T)
    assert successes / len(qs) >= 0.99


def test_ik_from_home(robot):
    """One call from home with the default options: no random restarts, the canonical seeds."""
    qs, targets, _ = reachable_targets(robot, seed=1)
    successes = 0
    for T in targets:
        result = robot.ik(T, robot.home)
        if result.success:
            successes += 1
            check_solution(robot, result, T)
    assert successes / len(qs) >= 0.90


def test_canonical_seeds_are_what_lifts_ik_from_home(robot):
    qs, targets, _ = reachable_targets(robot, n=60, seed=4)
    alone = [robot.ik(T, robot.home, canonical_seeds=False) for T in targets]
    again = [robot.ik(T, robot.home) for T in targets]
    assert sum(r.success for r in again) > sum(r.success for r in alone)
    # deterministic: the same call gives the same configuration
    first = next(i for i, r in enumerate(again) if r.success and not alone[i].success)
    assert np.array_equal(robot.ik(targets[first], robot.home).q, again[first].q)


def test_unknown_ik_option_is_a_one_line_error(robot):
    T = robot.fk(robot.home, "tcp")
    with pytest.raises(AnchorDreamError, match=r"unknown ik option\(s\) 'tolerance'; options: pos_weight"):
        robot.ik(T, robot.home, tolerance=1e-3)
    with pytest.raises(AnchorDreamError, match=r"unknown ik_trajectory option\(s\) 'restart'"):
        robot.ik_trajectory(T[None], robot.home, restart=2)
    with pytest.raises(AnchorDreamError, match=r"unknown ik option"):
        robot.reachable(T, retries=2)


def test_failure_returns_no_configuration_and_a_reason(robot):
    T = np.eye(4)
    T[:3, 3] = [3.0, 0.0, 0.5]  # metres beyond either arm's reach
    result = robot.ik(T, robot.home, restarts=2)
    assert not result.success and result.q is None
    assert robot.name in result.reason and "did not converge" in result.reason
    assert result.pos_err > 1.0
    assert not robot.reachable(T, restarts=2).success


def test_position_only_ik_ignores_orientation(robot):
    qs, targets, _ = reachable_targets(robot, n=20, seed=2)
    for T in targets:
        twisted = T.copy()
        twisted[:3, :3] = np.eye(3)  # an orientation the arm may not reach there
        result = robot.ik(twisted, robot.home, rot_weight=0.0, restarts=8)
        assert result.success
        assert np.linalg.norm(robot.fk(result.q, "tcp")[:3, 3] - T[:3, 3]) < POS_TOL


def test_trajectory_ik_is_continuous_and_exact(robot):
    # a smooth joint-space motion, turned into a TCP path, solved back from a nearby seed
    t = np.linspace(0, 1, 189)[:, None]
    span = (robot.upper - robot.lower) / 2
    q_path = robot.home + 0.3 * span * np.sin(2 * math.pi * t) * np.linspace(0.5, 1, robot.dof)
    q_path = np.clip(q_path, robot.lower + 0.05, robot.upper - 0.05)
    poses = robot.fk(q_path, "tcp")
    result = robot.ik_trajectory(poses, q_path[0])
    assert result.success, result.reason
    assert result.q.shape == q_path.shape
    assert np.max(np.abs(np.diff(result.q, axis=0))) < 0.1  # no branch flip
    assert np.max(result.pos_err) < POS_TOL and np.max(result.rot_err) < ROT_TOL
    assert np.all(result.q >= robot.lower) and np.all(result.q <= robot.upper)


def test_trajectory_ik_reports_the_failing_waypoint(robot):
    poses = robot.fk(np.repeat(robot.home[None], 10, axis=0), "tcp")
    poses[6:, 0, 3] += 3.0  # jumps out of reach at waypoint 6
    result = robot.ik_trajectory(poses, robot.home)
    assert not result.success and result.q is None
    assert result.failed_step == 6 and "waypoint 6" in result.reason


def test_table_and_self_collision(robot):
    assert not robot.in_collision(robot.home)
    assert robot.collisions(robot.home) == []
    # the TCP pushed 5 cm under the table, position only: the hand hits the table plane
    T = robot.fk(robot.home, "tcp")
    T[2, 3] = -0.05
    low = robot.ik(T, robot.home, rot_weight=0.0, restarts=8)
    assert low.success
    hits = robot.collisions(low.q)
    assert any("table" in pair for pair in hits)
    assert robot.in_collision(low.q)
    assert not any("table" in pair for pair in robot.collisions(low.q, table_height=None))
    # a table above the whole robot touches every link that is not allowed to rest on it
    assert robot.in_collision(robot.home, table_height=2.0)


def test_self_collision_is_found_and_allowed_pairs_are_not(robot):
    rng = np.random.default_rng(3)
    found = set()
    for q in rng.uniform(robot.lower, robot.upper, size=(300, robot.dof)):
        found |= {frozenset(p) for p in robot.collisions(q, table_height=None)}
    assert found, "random configurations of a real arm do fold it into itself"
    allowed = {frozenset(p) for p in robot.descriptor.collision.allowed_pairs}
    assert not found & allowed
    # the closed fingers touch each other by design, and that is allowed
    assert robot.collisions(robot.home, gripper_width=0.0, table_height=None) == []


def test_collisions_along_a_trajectory_are_those_of_each_frame(robot):
    rng = np.random.default_rng(5)
    q = rng.uniform(robot.lower, robot.upper, size=(40, robot.dof))
    widths = rng.uniform(0, robot.max_opening, size=40)
    expected = {t: pairs for t in range(40)
                if (pairs := robot.collisions(q[t], gripper_width=widths[t]))}
    assert expected, "random configurations of a real arm do meet the table or themselves"
    assert robot.collisions_along(q, widths) == expected
    assert robot.collisions_along(q, widths, first=True) == {min(expected): expected[min(expected)]}
    every_third = range(0, 40, 3)
    assert robot.collisions_along(q, widths, frames=every_third) == \
        {t: p for t, p in expected.items() if t in every_third}
    widths[7] = 1.5 * robot.max_opening
    with pytest.raises(AnchorDreamError, match="gripper opening .* at step 7 is outside"):
        robot.collisions_along(q, widths)


def test_a_mesh_meets_the_table_when_one_of_its_vertices_is_below_it():
    # independent of coal's half-space test: the mesh's own vertices, placed by pinocchio
    panda = anchordream.embodiment("panda")
    kin = panda.kinematics
    geom, gdata = kin._collision_model()[:2]
    meshes = [(i, obj) for i, obj in enumerate(geom.geometryObjects)
              if obj.name.endswith("/hull")]
    assert meshes, "Panda's links are meshes: each meets the table as its convex hull"
    rng = np.random.default_rng(2)
    height = panda.descriptor.collision.table_height
    agree = below_seen = 0
    for q in rng.uniform(panda.lower, panda.upper, size=(150, panda.dof)):
        hits = {frozenset(p) for p in panda.collisions(q)}
        for i, hull in meshes:
            mesh = next(o for o in geom.geometryObjects if o.name == hull.name[:-len("/hull")])
            vertices = np.asarray(mesh.geometry.vertices())
            placement = gdata.oMg[i]
            lowest = (vertices @ placement.rotation.T + placement.translation)[:, 2].min()
            link = kin.full.frames[mesh.parentFrame].name
            below_seen += lowest < height
            agree += (lowest < height) == (frozenset((link, "table")) in hits)
    assert below_seen > 10
    assert agree == 150 * len(meshes)
