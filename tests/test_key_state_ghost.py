"""The key-state ghost: the robot at its next grasp drawn faintly into the frames before it."""

from __future__ import annotations

import numpy as np
import pytest

import anchordream
from anchordream.errors import AnchorDreamError
from anchordream.gripper import gripper_events
from anchordream.key_state_ghost import draw_ghost, next_event_frames
from anchordream.trajectory import Trajectory
from .test_render import front_camera

GRASP = 6


def reach_and_grasp(robot, frames: int = 10) -> Trajectory:
    """Joint 1 swinging, the gripper open until frame GRASP and closed (on a 4 cm cube) after."""
    q = np.tile(robot.home, (frames, 1))
    q[:, 0] += np.linspace(-0.6, 0.0, frames)
    gripper = np.where(np.arange(frames) < GRASP, robot.max_opening, 0.5 * robot.max_opening)
    return Trajectory(q, gripper, fps=10, embodiment=robot.name, id="reach")


def test_each_frame_points_at_the_next_gripper_event():
    opening = np.r_[np.full(5, 0.08), np.full(6, 0.04), np.full(4, 0.08)]
    assert gripper_events(opening) == [(5, "grasp"), (11, "release")]
    np.testing.assert_array_equal(next_event_frames(opening), [5] * 5 + [11] * 6 + [-1] * 4)
    assert (next_event_frames(np.full(8, 0.08)) == -1).all()   # a gripper that never closes: no ghost


def test_the_ghost_is_the_event_frames_robot_in_blue_where_the_robot_is_not():
    rgb = np.zeros((3, 4, 4, 3), np.uint8)
    mask = np.zeros((3, 4, 4), bool)
    mask[0, 0, :2] = True          # frame 0: the robot at the top left
    mask[2, 0, 1:3] = True         # frame 2 (the event): one pixel over frame 0's robot, one beside it
    rgb[mask] = 200
    rgb[2, 0, 2] = (90, 120, 150)
    before = rgb.copy()
    draw_ghost(rgb, mask, np.array([2, 2, -1]), 0.5, np.zeros(3))
    np.testing.assert_array_equal(rgb[0, 0, 2], [0, 0, 60])       # half the grey level (120), in blue
    np.testing.assert_array_equal(rgb[0, 0, :2], before[0, 0, :2])  # the robot itself is untouched
    np.testing.assert_array_equal(rgb[1, 0, 1:3], [[0, 0, 100], [0, 0, 60]])
    np.testing.assert_array_equal(rgb[2], before[2])               # from the event on: no ghost
    assert (rgb[0][~(mask[0] | mask[2])] == 0).all()


@pytest.mark.parametrize("engine", ["mujoco", "pybullet"])
def test_a_ghosted_render_differs_from_the_plain_one_only_off_the_robot_before_the_grasp(engine):
    robot = anchordream.embodiment("panda")
    traj, cam = reach_and_grasp(robot), front_camera(robot, 96, 72)
    with anchordream.renderer(engine, robot) as plain, anchordream.renderer(engine, robot, key_state_ghost=0.6) as g:
        a, b = plain.render(traj, [cam])["front"], g.render(traj, [cam])["front"]
    np.testing.assert_array_equal(a.mask, b.mask)          # the mask and depth stay the robot's own
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_array_equal(a.rgb[a.mask], b.rgb[b.mask])
    np.testing.assert_array_equal(a.rgb[GRASP:], b.rgb[GRASP:])
    for t in range(GRASP):
        ghost = a.mask[GRASP] & ~a.mask[t]
        assert ghost.sum() > 20, t                         # the arm swung: its grasp pose shows beside it
        grey = a.rgb[GRASP][ghost].astype(float).mean(axis=1)
        np.testing.assert_array_equal(b.rgb[t][ghost][:, :2], 0)
        assert np.abs(b.rgb[t][ghost][:, 2] - np.rint(0.6 * grey)).max() <= 1
        assert (b.rgb[t][~(ghost | a.mask[t])] == 0).all()


def test_a_ghost_brightness_outside_0_to_1_is_refused_in_one_line():
    robot = anchordream.embodiment("panda")
    with pytest.raises(AnchorDreamError) as err:
        anchordream.renderer("mujoco", robot, key_state_ghost=1.5)
    assert "key_state_ghost" in str(err.value) and "\n" not in str(err.value)
