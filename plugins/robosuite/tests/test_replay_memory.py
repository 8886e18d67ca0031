"""A replay's memory stays flat over its episodes.

Each episode's hard reset replaces robosuite's sim; the old sim and its render context hold
each other, and robosuite frees that pair only for ``renderer="mujoco"``, so it was left to
Python's cyclic collector (about 250 MB each with Mesa's EGL): with torch imported (the
LeRobot writer's) full collections come seldom, and the truth replay grew 2.3 -> 5.1 GB in 12
episodes, 13 GB in 100. :mod:`anchordream_robosuite.gl_context` frees the old context at the
reset; the replay hands the freed heap back each episode. Here the collector is off, so what
only it would free piles up without fail.
"""

from __future__ import annotations

import gc
import os
import weakref

import pytest

#: MB; the leak is about 250 MB a reset, and glibc's fragmentation alone some 150 MB an episode
GROWTH_BOUND = 120


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


@pytest.fixture
def no_gc():
    gc.collect()
    gc.disable()
    try:
        yield
    finally:
        gc.enable()
        gc.collect()


def test_a_hard_reset_frees_the_render_context_of_the_sim_it_replaces(no_gc):
    from anchordream_robosuite.scene import make_env

    env = make_env("Lift", controller="joint", cameras=["agentview"], width=32, height=32, segmentation=True)
    try:
        contexts, sizes = [], []
        for _ in range(6):
            env.reset()
            contexts.append(weakref.ref(env.sim._render_context_offscreen))
            sizes.append(rss_mb())
        assert [c() is not None for c in contexts] == [False] * 5 + [True]
        assert sizes[-1] - sizes[1] < GROWTH_BOUND, [round(s) for s in sizes]
    finally:
        env.close()


def test_replaying_episode_after_episode_keeps_memory_flat(lift, tmp_path, no_gc):
    from anchordream.plugins import get_manager
    from anchordream_robosuite.replay import replay

    out, _ = lift
    seed = get_manager().create("dataset_reader", "robomimic").read(out / "Lift.hdf5")[0]
    short = seed.replace(joints=seed.joints[:6], gripper=seed.gripper[:6])
    sizes: list[float] = []
    # log comes once an episode is replayed, before the writer takes it: sizes[1] already has
    # the dataset made and the first episode encoded
    index = replay("Lift", out / "Lift.hdf5", [short] * 6, {}, tmp_path / "truth", width=64, height=64,
                   log=lambda _: sizes.append(rss_mb()))
    assert len(index["episodes"]) == 6
    assert sizes[-1] - sizes[1] < GROWTH_BOUND, [round(s) for s in sizes]
