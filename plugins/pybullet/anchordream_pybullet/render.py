"""Robot-only rendering with PyBullet's TinyRenderer: pure CPU, no OpenGL at all.

The embodiment's URDF is loaded in a private DIRECT client with a fixed base at the origin
(the robot base frame). Cameras become PyBullet's OpenGL-style matrices here: the view
matrix is the inverse of the camera pose with y and z flipped (OpenGL looks down -z with
y up), and the projection matrix is built from K directly, principal point included, with
OpenCV's pixel-centre convention (see :func:`projection_matrix`). Depth comes back from the
depth buffer, linearised to metres along the optical axis; the depth buffer is cleared to 1
and only the robot is drawn, so the robot mask is where it is below 1. Per-link labels come
from PyBullet's object-and-link segmentation when asked for (off by default).

A PyBullet built without numpy (``pybullet.isNumpyEnabled()`` false, as pip's isolated
source build is) returns the images as tuples of Python numbers; converting those is most
of our cost, so it goes through ``bytes``/``array`` (C loops) rather than ``np.asarray``.
Built with numpy it returns arrays (measured here: PiPER 2.3-3.8x, Panda 1.1-1.5x faster):
``pip install --no-build-isolation --no-binary pybullet --no-cache-dir --force-reinstall
--no-deps pybullet`` (numpy installed first).
"""

from __future__ import annotations

import array

import numpy as np

from anchordream.camera import CameraSpec, invert_pose
from anchordream.errors import AnchorDreamError
from anchordream.rendering import Renderer

import pybullet

#: OpenCV camera axes -> OpenGL camera axes (x right, y up, looking down -z)
CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
NEAR, FAR = 0.01, 20.0
#: neutral lighting from the camera (the direction is set per view), no shadows
LIGHTING = dict(shadow=0, lightColor=(1, 1, 1), lightAmbientCoeff=0.5, lightDiffuseCoeff=0.5,
                lightSpecularCoeff=0.05)


def projection_matrix(camera: CameraSpec, near: float = NEAR, far: float = FAR) -> np.ndarray:
    """OpenGL projection (row-major 4x4) of a pinhole K for TinyRenderer.

    TinyRenderer samples pixel (i, j) at integer window coordinates, not at pixel centres
    like OpenGL, so for its pixel centres to land on OpenCV's integer coordinates the
    window spans u in [0, W] (left to right) and v in [-1, H - 1] (top to bottom).
    """
    W, H = camera.width, camera.height
    u_left, v_top = 0.0, -1.0
    P = np.zeros((4, 4))
    P[0, 0] = 2 * camera.fx / W
    P[0, 2] = 1 - 2 * (camera.cx - u_left) / W
    P[1, 1] = 2 * camera.fy / H
    P[1, 2] = 2 * (camera.cy - v_top) / H - 1
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2 * far * near / (far - near)
    P[3, 2] = -1
    return P


def image_array(values, typecode: str) -> np.ndarray:
    """A flat array of one of ``getCameraImage``'s images (an array already, or a tuple)."""
    if isinstance(values, np.ndarray):
        return values.reshape(-1)
    if typecode == "B":
        return np.frombuffer(bytes(values), np.uint8)
    return np.frombuffer(array.array(typecode, values), np.dtype(typecode))


def view_matrix(T_base_camera: np.ndarray) -> np.ndarray:
    """OpenGL view matrix (row-major 4x4) of an OpenCV camera pose."""
    return invert_pose(T_base_camera @ CV_TO_GL)


class PybulletRenderer(Renderer):
    name = "pybullet"

    def __init__(self, embodiment, background=(0, 0, 0), segmentation: bool = False, key_state_ghost: float = 0.0):
        super().__init__(embodiment, background, segmentation, key_state_ghost)
        self._client = pybullet.connect(pybullet.DIRECT)
        c = self._client
        path = embodiment.urdf_path
        try:
            self._robot = pybullet.loadURDF(str(path), useFixedBase=True, physicsClientId=c)
        except pybullet.error as exc:
            self.close()
            raise AnchorDreamError(f"pybullet cannot load {path} for {embodiment.name}: {exc}") from None
        joints, links = {}, [pybullet.getBodyInfo(self._robot, physicsClientId=c)[0].decode()]
        for i in range(pybullet.getNumJoints(self._robot, physicsClientId=c)):
            info = pybullet.getJointInfo(self._robot, i, physicsClientId=c)
            joints[info[1].decode()] = i
            links.append(info[12].decode())
        #: segmentation label = PyBullet link index + 1 (the base is link -1)
        self.link_names = links
        self._joint_index = {}
        for name in [*self.arm_joints, *self.finger_joints]:
            if name not in joints:
                self.close()
                raise AnchorDreamError(f"{path} has no joint {name!r} (embodiment {embodiment.name}); "
                                       f"joints: {', '.join(joints)}")
            self._joint_index[name] = joints[name]
        self._arm_index = [self._joint_index[n] for n in self.arm_joints]
        self._finger_index = [self._joint_index[n] for n in self.finger_joints]
        self._projections: dict[tuple, list[float]] = {}

    def close(self) -> None:
        if getattr(self, "_client", None) is not None:
            pybullet.disconnect(physicsClientId=self._client)
            self._client = None

    def _set_configuration(self, arm: np.ndarray, fingers: np.ndarray) -> None:
        c = self._client
        for index, value in zip(self._arm_index, arm):
            pybullet.resetJointState(self._robot, index, float(value), physicsClientId=c)
        for index, value in zip(self._finger_index, fingers):
            pybullet.resetJointState(self._robot, index, float(value), physicsClientId=c)

    def _link_pose(self, link: str) -> np.ndarray:
        index = self.link_names.index(link) - 1
        T = np.eye(4)
        if index < 0:  # the base link frame is the base frame
            return T
        state = pybullet.getLinkState(self._robot, index, computeForwardKinematics=True,
                                      physicsClientId=self._client)
        T[:3, :3] = np.asarray(pybullet.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        T[:3, 3] = state[4]
        return T

    def _projection(self, camera: CameraSpec) -> list[float]:
        key = (camera.width, camera.height, camera.K.tobytes())
        if key not in self._projections:
            self._projections[key] = projection_matrix(camera).T.ravel().tolist()
        return self._projections[key]

    def _draw(self, camera: CameraSpec, T_base_camera: np.ndarray, rgb: np.ndarray,
              depth: np.ndarray, segmentation: np.ndarray | None) -> None:
        H, W = camera.height, camera.width
        flags = pybullet.ER_NO_SEGMENTATION_MASK if segmentation is None \
            else pybullet.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX
        _, _, color, zbuffer, seg = pybullet.getCameraImage(
            W, H, viewMatrix=view_matrix(T_base_camera).T.ravel().tolist(),
            projectionMatrix=self._projection(camera),
            renderer=pybullet.ER_TINY_RENDERER, flags=flags,
            **LIGHTING, lightDirection=(-T_base_camera[:3, 2]).tolist(), physicsClientId=self._client)
        z = image_array(zbuffer, "d")
        robot = np.flatnonzero(z < 1.0)
        # TinyRenderer's background is white: start black and copy only the robot's pixels
        # (it covers a small part of the image, so this beats masking the background)
        rgb[:] = 0
        rgb.reshape(-1, 3)[robot] = image_array(color, "B").reshape(-1, 4)[robot, :3]
        depth[:] = 0
        depth.reshape(-1)[robot] = NEAR * FAR / (FAR - (FAR - NEAR) * z[robot])
        if segmentation is not None:
            labels = image_array(seg, "i").reshape(H, W)
            # label = object id + (link index + 1) << 24; the robot is object 0, background -1
            np.right_shift(labels, 24, out=segmentation, casting="unsafe")
