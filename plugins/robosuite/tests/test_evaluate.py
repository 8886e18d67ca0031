"""Replaying seeds and expanded trajectories in the task, objects moved with their key states."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from anchordream.errors import AnchorDreamError


@pytest.fixture(scope="module")
def expanded(lift, tmp_path_factory, expand_demo_0):
    """Seed demo_0 expanded twice at +-5 cm: (report, output folder)."""
    out, _ = lift
    tmp_path = tmp_path_factory.mktemp("expand")
    report = expand_demo_0(out / "Lift.hdf5", tmp_path / "out", per_seed=2)
    return report, tmp_path / "out"


def test_seeds_and_their_expansions_succeed_in_the_task(lift, expanded):
    from anchordream.plugins import get_manager
    from anchordream.trajectory import load_trajectories
    from anchordream_robosuite.evaluate import Evaluator

    out, _ = lift
    seeds = get_manager().create("dataset_reader", "robomimic").read(out / "Lift.hdf5")
    report, expanded = expanded
    assert report["accepted"] == 2, report["rejected"]
    segmented = {t.id: t for t in load_trajectories(expanded / "expand" / "seeds")}
    assert [k.object for k in segmented["demo_0"].key_states] == ["object0"]   # one grasp, no release
    evaluator = Evaluator("Lift", out / "Lift.hdf5")
    try:
        assert evaluator.run(seeds[0]).success and evaluator.run(seeds[1]).success
        outcomes = [evaluator.run(t, segmented["demo_0"]) for t in load_trajectories(expanded / "trajectories")]
    finally:
        evaluator.close()
    for o in outcomes:
        offset = np.asarray(o.moved["object0"])
        assert 0 < np.abs(offset).max() <= 0.05   # the cube was moved, by at most the range
    assert all(o.success for o in outcomes), outcomes


def test_a_cube_left_behind_is_a_failure(lift, expanded):
    """Moving the cube 10 cm without moving the trajectory: the grasp closes on air."""
    from anchordream.trajectory import KeyState, load_trajectories
    from anchordream_robosuite.evaluate import evaluate

    out, _ = lift
    _, expanded = expanded
    seed = load_trajectories(expanded / "expand" / "seeds")[0]
    key = seed.key_states[0]
    moved = key.pose()
    moved[1, 3] += 0.10
    traj = seed.replace(key_states=[KeyState(key.frame, key.name, tuple(map(tuple, moved.tolist())), key.object)])
    (outcome,) = evaluate("Lift", out / "Lift.hdf5", [traj], {seed.id: seed})
    assert outcome.moved["object0"] == pytest.approx([0.0, 0.10]) and not outcome.success


def test_a_trajectory_from_another_seed_file_is_a_one_line_error(lift):
    from anchordream.trajectory import Trajectory
    from anchordream_robosuite.evaluate import evaluate

    out, _ = lift
    traj = Trajectory(np.zeros((3, 7)), np.zeros(3), 20, "panda", id="x", provenance={"seed_id": "demo_9"})
    with pytest.raises(AnchorDreamError, match="seed 'demo_9', which is not in the seed file"):
        evaluate("Lift", out / "Lift.hdf5", [traj])


def test_expanded_pick_and_place_clears_the_bin_wall(tmp_path):
    # PickPlaceCan carries the can over its bin's wall: transitions that let the lift flatten
    # into a near-straight line (local junctions tried before the partial ones) cut through
    # the wall, and the replayed success fell from 93% to 13% (30 expansions of 10 seeds)
    from anchordream.config import load_manifest
    from anchordream.stages import RunContext
    from anchordream.stages.expand import expand
    from anchordream.trajectory import load_trajectories
    from anchordream_robosuite.evaluate import evaluate
    from anchordream_robosuite.record import record
    from anchordream_robosuite.scene import table_height

    rec = record("PickPlaceCan", tmp_path / "seed", episodes=3, cameras=(), lerobot=False, log=lambda *_: None)
    manifest = {
        "version": 1, "name": "pick-place",
        "seed": {"reader": "robomimic", "path": str(rec["outputs"]["robomimic"])},
        "embodiment": {"name": "panda"},
        "expand": {"per_seed": 2, "seed": 0, "operators": [
            {"name": "segment"},
            {"name": "perturb_keystates", "params": {"range": 0.05, "objects": ["object0"]}},
            {"name": "stitch"}, {"name": "ik"}, {"name": "retime"},
            {"name": "feasibility", "params": {"table_height": table_height("PickPlaceCan")}}]},
        "execution": {"executor": "serial"},
        "output": {"path": str(tmp_path / "out")},
    }
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(manifest))
    report = expand(RunContext.from_manifest(load_manifest(path)))
    assert report["accepted"] == 6, report["rejected"]
    seeds = {t.id: t for t in load_trajectories(tmp_path / "out" / "expand" / "seeds")}
    outcomes = evaluate("PickPlaceCan", rec["outputs"]["robomimic"],
                        load_trajectories(tmp_path / "out" / "trajectories"), seeds)
    assert sum(o.success for o in outcomes) >= 5, outcomes
