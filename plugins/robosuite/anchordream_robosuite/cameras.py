"""robosuite's cameras as AnchorDream :class:`~anchordream.camera.CameraSpec`\\ s (robot base frame).

The pose comes from ``robosuite.utils.camera_utils.get_camera_extrinsic_matrix`` (the
camera in the world, already turned from MuJoCo's camera axes, -z forward and y up, to
OpenCV's), moved into the base frame (robosuite's Panda base is not at its world origin).
A camera on a robot body (``robot0_eye_in_hand`` rides on ``robot0_right_hand``) becomes a
camera attached to the matching Panda link, posed relative to it; robosuite's
``robot0_right_hand`` is the Panda URDF's ``panda_hand`` (to 0.5 mm and 0.03 degrees).

Intrinsics: robosuite's ``get_camera_intrinsic_matrix`` puts the principal point at
(W/2, H/2), the image centre when pixel centres sit at half-integers (OpenGL); AnchorDream
puts pixel centres at integers (OpenCV), so the centre is ((W-1)/2, (H-1)/2): the same focal
length from the camera's fovy, the principal point half a pixel up and left.

:func:`write_calibrations` writes each camera as a calibration file (``K``, ``width``,
``height``, ``T_base_camera``), which a manifest names::

    cameras:
      - {name: agentview, calibration: cameras/agentview.yaml}
      - {name: robot0_eye_in_hand, calibration: cameras/robot0_eye_in_hand.yaml, attach_to: panda_hand}

(for an attached camera the file's transform is relative to that link, and the manifest's
``attach_to`` says which; the file's comment repeats it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from anchordream.camera import CameraSpec, intrinsics_from_fovy

from .scene import _body_pose, base_pose

#: robosuite body a camera rides on -> the Panda URDF link it is
ATTACHED_LINKS = {"robot0_right_hand": "panda_hand"}
FIXED_PARENTS = ("world", "robot0_base", "robot0_link0")


def camera_spec(env, name: str, width: int, height: int) -> CameraSpec:
    """Camera ``name`` of ``env``'s scene at its current state, as a CameraSpec."""
    from robosuite.utils.camera_utils import get_camera_extrinsic_matrix

    model = env.sim.model._model
    cam = model.camera(name)
    fovy = float(model.cam_fovy[cam.id])
    T_world_camera = get_camera_extrinsic_matrix(env.sim, name)
    parent = model.body(int(model.cam_bodyid[cam.id])).name
    K = intrinsics_from_fovy(width, height, fovy)
    if parent in FIXED_PARENTS:
        return CameraSpec(name, width, height, K, np.linalg.inv(base_pose(env)) @ T_world_camera)
    if parent not in ATTACHED_LINKS:
        raise ValueError(f"camera {name!r} rides on {parent!r}, which has no Panda link here")
    pose = np.linalg.inv(_body_pose(env, parent)) @ T_world_camera
    return CameraSpec(name, width, height, K, pose, attach_to=ATTACHED_LINKS[parent])


def write_calibrations(env, names, width: int, height: int, folder: str | Path) -> list[Path]:
    """One calibration file per camera in ``folder`` (``<name>.yaml``)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in names:
        spec = camera_spec(env, name, width, height)
        where = f"the {spec.attach_to} link" if spec.attach_to else "the robot base (panda_link0)"
        text = (f"# robosuite camera {name!r}, OpenCV axes; T_base_camera is its pose in {where}"
                + (f": name it with attach_to: {spec.attach_to}" if spec.attach_to else "") + "\n"
                + yaml.safe_dump({"width": width, "height": height, "K": spec.K.tolist(),
                                  "T_base_camera": spec.pose.tolist()}, default_flow_style=None))
        path = folder / f"{name}.yaml"
        path.write_text(text)
        paths.append(path)
    return paths
