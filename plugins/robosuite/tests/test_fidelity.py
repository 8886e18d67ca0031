"""The fidelity metrics on inputs whose answer is known: a video against itself, a cube moved by k pixels."""

from __future__ import annotations

import numpy as np
import pytest

from anchordream.camera import CameraSpec, look_at


def _scene(width=96, height=96, cube_at=(40, 50), size=8):
    """A grey table, a white 'robot' bar and a red cube whose top-left corner is ``cube_at`` (x, y)."""
    frame = np.full((height, width, 3), 150, np.uint8)
    frame[10:30, 20:70] = 230
    x, y = cube_at
    frame[y:y + size, x:x + size] = (200, 20, 25)
    return frame


def _camera():
    pose = look_at((0.9, 0.0, 0.6), (0.0, 0.0, 0.0))
    return CameraSpec.from_fovy("agentview", 96, 96, 45.0, pose)


def test_truth_against_itself_has_no_error():
    from anchordream_robosuite.fidelity import ColourDetector, framewise_psnr, position_errors

    video = np.stack([_scene(cube_at=(30 + t, 50)) for t in range(5)])
    uv = ColourDetector().centroids(video)
    pixels, metres = position_errors(_camera(), uv, uv, z=0.02)
    assert np.all(pixels == 0) and np.all(metres == 0)
    assert np.all(np.isinf(framewise_psnr(video, video)))


@pytest.mark.parametrize("k", [1, 3, 8])
def test_a_cube_moved_by_k_pixels_is_k_pixels_off(k):
    from anchordream_robosuite.fidelity import ColourDetector, pixel_to_plane, position_errors

    truth = np.stack([_scene(cube_at=(40, 50))])
    moved = np.stack([_scene(cube_at=(40 + k, 50))])
    detector = ColourDetector()
    pixels, metres = position_errors(_camera(), detector.centroids(truth), detector.centroids(moved), z=0.02)
    assert pixels[0] == pytest.approx(k)
    # in metres: the distance between the two pixels' rays on the plane, which the projection inverts
    a, b = pixel_to_plane(_camera(), np.array([[43.5, 53.5], [43.5 + k, 53.5]]), 0.02)
    assert metres[0] == pytest.approx(np.linalg.norm(a[:2] - b[:2]))
    uv, _ = _camera().project(np.array([a, b]))
    assert np.allclose(uv, [[43.5, 53.5], [43.5 + k, 53.5]], atol=1e-9)


def test_a_lost_object_is_an_infinite_error_and_an_unseen_one_is_not_scored():
    from anchordream_robosuite.fidelity import ColourDetector, median_finite_aware, position_errors

    detector = ColourDetector()
    blank = np.full((1, 96, 96, 3), 150, np.uint8)
    cube = np.stack([_scene()])
    assert np.isnan(detector.centroids(blank)).all()
    pixels, _ = position_errors(_camera(), detector.centroids(cube), detector.centroids(blank), z=0.02)
    assert np.isinf(pixels[0])
    pixels, _ = position_errors(_camera(), detector.centroids(blank), detector.centroids(cube), z=0.02)
    assert np.isnan(pixels[0])
    assert median_finite_aware(np.array([1.0, np.inf, np.inf, np.nan])) == np.inf
    assert median_finite_aware(np.array([1.0, 2.0, np.inf, np.nan])) == 2.0


def test_psnr_inside_a_mask_sees_only_the_masked_pixels():
    from anchordream_robosuite.fidelity import psnr

    a = _scene()
    b = a.copy()
    b[60:, :] = 0                       # damage away from the mask
    mask = np.zeros(a.shape[:2], bool)
    mask[10:30, 20:70] = True
    assert psnr(a, b, mask) == np.inf and psnr(a, b) < 20
    b[10:30, 20:70] = a[10:30, 20:70] - 10
    assert psnr(a, b, mask) == pytest.approx(10 * np.log10(255 ** 2 / 100))


def test_cube_errors_report_the_first_frame_the_grasp_and_the_end_of_a_known_video():
    from anchordream_robosuite.fidelity import cube_errors

    from anchordream.trajectory import KeyState, Trajectory

    # truth: the cube at (40, 50) throughout, labelled 7 in the segmentation; generated: right at
    # frame 0, 3 px off from the grasp (frame 2) on, gone at the last frame
    truth_frames = np.stack([_scene(cube_at=(40, 50)) for _ in range(5)])
    labels = np.zeros((5, 96, 96), np.int32)
    labels[:, 50:58, 40:48] = 7
    generated = np.stack([_scene(cube_at=(40, 50))] * 2 + [_scene(cube_at=(43, 50))] * 2
                         + [np.full((96, 96, 3), 150, np.uint8)])
    joints = np.zeros((5, 7))
    traj = Trajectory(joints=joints, gripper=np.zeros(5), fps=5.0, embodiment="panda", id="t",
                      key_states=[KeyState(frame=2, name="grasp", object="cube")])
    truth = {"frames": truth_frames, "labels": labels, "cube_label": 7, "cube_positions": np.zeros((5, 3)) + 0.02}
    errors = cube_errors(_camera(), truth, generated, traj)
    assert errors["first_px"] == 0 and errors["grasp_px"] == pytest.approx(3) and np.isinf(errors["end_cm"])
    assert errors["found"] == pytest.approx(0.8) and errors["px"].shape == (5,)
    assert errors["grasp_cm"] > 0 and np.isfinite(errors["grasp_cm"])
    # a generated video longer than its truth is cut to it
    assert cube_errors(_camera(), truth, np.concatenate([generated, generated]), traj)["px"].shape == (5,)


def test_blurring_to_blocks_keeps_what_varies_slower_than_a_block_and_removes_what_varies_within_one():
    from anchordream_robosuite.fidelity import blurred_to_blocks

    ramp = np.broadcast_to(np.arange(96, dtype=np.uint8)[None, None, :, None], (2, 96, 96, 3)).copy()
    blurred = blurred_to_blocks(ramp, 8)
    assert blurred.shape == ramp.shape and blurred.dtype == np.uint8
    # a block's mean of a linear ramp is its centre's value, and bilinear spreading of those is the ramp again
    assert np.abs(blurred[:, :, 4:92].astype(int) - ramp[:, :, 4:92]).max() <= 1
    stripes = np.zeros((1, 16, 16, 3), np.uint8)
    stripes[:, :, ::2] = 200            # a stripe a pixel wide: finer than a block of 2
    assert np.unique(blurred_to_blocks(stripes, 2)).tolist() == [100]
    odd = np.random.default_rng(0).integers(0, 256, (1, 10, 13, 3), dtype=np.uint8)
    assert blurred_to_blocks(odd, 4).shape == odd.shape and (blurred_to_blocks(odd, 1) == odd).all()
    with pytest.raises(ValueError, match="at least 1"):
        blurred_to_blocks(odd, 0)
