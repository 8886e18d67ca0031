"""Robot-only rendering with MuJoCo's OpenGL renderer, offscreen and headless.

The embodiment's MJCF is loaded as is; its visual-only geoms (contype = conaffinity = 0)
are drawn, or every geom if it has none, never a floor plane; only MuJoCo's default visible
groups (0-2) are shown; model lights are switched off and a neutral headlight follows the
camera.

Cameras: MuJoCo's free camera cannot express an OpenCV K, so after ``mjv_updateScene`` the
scene's GL camera is overwritten: position, forward (OpenCV +z) and up (OpenCV -y), and a
frustum whose top/bottom come from fy and cy and whose centre comes from cx. MuJoCo sets
the frustum's left/right from the viewport's aspect ratio, which only fits square pixels:
for fx != fy the view is drawn at width W * fy / fx and resampled to W columns.

One ``mjr_render`` gives RGB and depth together, and the robot mask comes from the depth
buffer (nothing else is drawn). Per-link segmentation, when asked for, is a second pass with
MuJoCo's id colours, so it is off by default.
"""

from __future__ import annotations

import atexit
import warnings
import weakref
from pathlib import Path

import numpy as np

from anchordream.camera import CameraSpec
from anchordream.errors import AnchorDreamError
from anchordream.gl import select_gl_backend
from anchordream.rendering import Renderer

select_gl_backend()

import mujoco  # noqa: E402  (the GL backend must be chosen before this import)

#: MuJoCo's geom groups drawn by default; collision geoms conventionally live in 3+
VISIBLE_GROUPS = (0, 1, 2)
HIDDEN_GROUP = 5


def set_gl_camera(scene: mujoco.MjvScene, camera: CameraSpec, T_base_camera: np.ndarray,
                  drawn_width: int, near: float, far: float) -> None:
    """Overwrite the scene's GL camera with an OpenCV camera's pose and K (see the module doc);
    call after ``mjv_updateScene``, which resets it."""
    f, T = camera.fy, T_base_camera
    cx = camera.cx * drawn_width / camera.width
    for gl_camera in scene.camera:  # both eyes; mono rendering averages them
        gl_camera.pos[:] = T[:3, 3]
        gl_camera.forward[:] = T[:3, 2]
        gl_camera.up[:] = -T[:3, 1]
        # pixel centres at integer coordinates: the image spans [-0.5, W - 0.5]
        gl_camera.frustum_center = near * ((drawn_width - 1) / 2 - cx) / f
        gl_camera.frustum_width = near * drawn_width / (2 * f)
        gl_camera.frustum_top = near * (camera.cy + 0.5) / f
        gl_camera.frustum_bottom = -near * (camera.height - 0.5 - camera.cy) / f
        gl_camera.frustum_near = near
        gl_camera.frustum_far = far
        gl_camera.orthographic = 0


def view_width(camera: CameraSpec) -> int:
    """Columns drawn for ``camera``: MuJoCo's frustum assumes square pixels (fx = fy)."""
    return max(1, round(camera.width * camera.fy / camera.fx))


def load_model(path: Path) -> mujoco.MjModel:
    with warnings.catch_warnings():
        # texture coordinates are never used: the robot is drawn in its material colours
        warnings.filterwarnings("ignore", message=".*texture coordinate")
        return mujoco.MjModel.from_xml_path(str(path))


#: renderers holding a GL context: closed at exit, while the GL modules are still there (an
#: EGL context left to the garbage collector at interpreter teardown prints an AttributeError).
#: The handler is registered after the first context is made: mujoco's EGL backend registers
#: eglTerminate then, and exit handlers run last-registered first
_LIVE: weakref.WeakSet = weakref.WeakSet()
_closing_at_exit = False


def _close_live_renderers() -> None:
    for renderer in list(_LIVE):
        try:
            renderer.close()
        except Exception:  # a GL library already gone: nothing left to free
            pass


def _track(renderer) -> None:
    global _closing_at_exit
    _LIVE.add(renderer)
    if not _closing_at_exit:
        atexit.register(_close_live_renderers)
        _closing_at_exit = True


class MujocoRenderer(Renderer):
    name = "mujoco"

    def __init__(self, embodiment, background=(0, 0, 0), segmentation: bool = False, key_state_ghost: float = 0.0):
        super().__init__(embodiment, background, segmentation, key_state_ghost)
        path = embodiment.mjcf_path
        try:
            self.model = load_model(Path(path))
        except Exception as exc:
            raise AnchorDreamError(f"mujoco cannot load {path} for {embodiment.name}: "
                                   f"{str(exc).splitlines()[0]}") from None
        m = self.model
        self.data = mujoco.MjData(m)
        self._arm_qpos = self._qpos_addresses(self.arm_joints)
        self._finger_qpos = self._qpos_addresses(self.finger_joints)
        body_names = [m.body(i).name for i in range(m.nbody)]
        self.link_names = body_names[1:]
        # robot-only: hide the floor, and collision geoms when the model has visual-only ones
        floor = np.isin(m.geom_type, [mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_HFIELD])
        visual = (m.geom_contype == 0) & (m.geom_conaffinity == 0) & ~floor
        hidden = floor | (~visual if visual.any() else np.zeros_like(floor))
        m.geom_group[hidden] = HIDDEN_GROUP
        # geom id -> link index (segmentation); geoms on the world body belong to the base
        self._geom_link = np.maximum(m.geom_bodyid - 1, 0).astype(np.int16)
        # no multisampling: edge pixels are either robot or background, exactly as the
        # depth buffer (the mask) says (and llvmpipe renders faster)
        m.vis.quality.offsamples = 0
        m.light_active[:] = 0
        m.vis.headlight.active = 1
        m.vis.headlight.ambient[:] = 0.4
        m.vis.headlight.diffuse[:] = 0.6
        m.vis.headlight.specular[:] = 0.1
        self._near = float(m.vis.map.znear * m.stat.extent)
        self._far = float(m.vis.map.zfar * m.stat.extent)
        self._option = mujoco.MjvOption()
        self._option.geomgroup[:] = 0
        self._option.geomgroup[list(VISIBLE_GROUPS)] = 1
        self._perturb = mujoco.MjvPerturb()
        self._free_camera = mujoco.MjvCamera()
        self._scene = mujoco.MjvScene(m, maxgeom=max(1000, 2 * m.ngeom))
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                     mujoco.mjtRndFlag.mjRND_SKYBOX, mujoco.mjtRndFlag.mjRND_FOG,
                     mujoco.mjtRndFlag.mjRND_HAZE):
            self._scene.flags[flag] = 0
        self._gl = None
        self._context = None
        self._buffer_size = (0, 0)
        self._scene_stale = True
        self._buffers: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._column_maps: dict[tuple[int, int], np.ndarray] = {}
        self._segid_link = np.zeros(0, np.int16)

    def _qpos_addresses(self, names: list[str]) -> np.ndarray:
        addresses = []
        for name in names:
            jid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                raise AnchorDreamError(
                    f"{self.embodiment.mjcf_path} has no joint {name!r} (embodiment "
                    f"{self.embodiment.name}); the MJCF must use the URDF's joint names")
            addresses.append(self.model.jnt_qposadr[jid])
        return np.asarray(addresses, dtype=int)

    # -- GL ------------------------------------------------------------------------------
    def _prepare(self, cameras: list[CameraSpec]) -> None:
        width = max(view_width(c) for c in cameras)
        height = max(c.height for c in cameras)
        if width <= self._buffer_size[0] and height <= self._buffer_size[1]:
            # another renderer in this process may have made its own context current
            self._gl.make_current()
            return
        self._free_gl()
        self.model.vis.global_.offwidth = max(width, self._buffer_size[0])
        self.model.vis.global_.offheight = max(height, self._buffer_size[1])
        try:
            self._gl = mujoco.GLContext(self.model.vis.global_.offwidth, self.model.vis.global_.offheight)
            self._gl.make_current()
        except Exception as exc:
            raise AnchorDreamError(
                f"cannot create a headless OpenGL context ({type(exc).__name__}: {exc}); on a CPU "
                "install libegl-mesa0 or libosmesa6 (apt-get install), or choose one with "
                "ANCHORDREAM_GL=egl|osmesa") from None
        _track(self)
        self._context = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._buffer_size = (self.model.vis.global_.offwidth, self.model.vis.global_.offheight)

    def _free_gl(self) -> None:
        if self._context is not None:
            # MjrContext.free deletes GL objects by id in whatever context is current: make it
            # ours, or another renderer's framebuffer and meshes would be deleted instead
            self._gl.make_current()
            self._context.free()
            self._context = None
        if self._gl is not None:
            self._gl.free()
            self._gl = None

    def close(self) -> None:
        self._free_gl()
        self._buffer_size = (0, 0)
        _LIVE.discard(self)

    # -- engine steps ----------------------------------------------------------------------
    def _set_configuration(self, arm: np.ndarray, fingers: np.ndarray) -> None:
        self.data.qpos[self._arm_qpos] = arm
        self.data.qpos[self._finger_qpos] = fingers
        mujoco.mj_kinematics(self.model, self.data)
        self._scene_stale = True

    def _link_pose(self, link: str) -> np.ndarray:
        body = self.link_names.index(link) + 1
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[body].reshape(3, 3)
        T[:3, 3] = self.data.xpos[body]
        return T

    def _columns(self, camera: CameraSpec, drawn_width: int) -> np.ndarray | None:
        """Source column of each output column when the view is drawn wider (fx != fy)."""
        if drawn_width == camera.width:
            return None
        key = (camera.width, drawn_width)
        if key not in self._column_maps:
            u = np.round((np.arange(camera.width) + 0.5) * drawn_width / camera.width - 0.5)
            self._column_maps[key] = np.clip(u, 0, drawn_width - 1).astype(int)
        return self._column_maps[key]

    def _update_scene(self) -> None:
        mujoco.mjv_updateScene(self.model, self.data, self._option, self._perturb, self._free_camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        self._scene_stale = False
        if self.segmentation:
            # segmentation colour (segid + 1, 0 = background) -> link index
            scene = self._scene
            self._segid_link = np.full(scene.ngeom + 2, -1, np.int16)
            for i in range(scene.ngeom):
                g = scene.geoms[i]
                if g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                    self._segid_link[g.segid + 1] = self._geom_link[g.objid]

    def _draw(self, camera: CameraSpec, T_base_camera: np.ndarray, rgb: np.ndarray,
              depth: np.ndarray, segmentation: np.ndarray | None) -> None:
        scene, ctx = self._scene, self._context
        if self._scene_stale:
            self._update_scene()
        width, height = view_width(camera), camera.height
        set_gl_camera(scene, camera, T_base_camera, width, self._near, self._far)
        viewport = mujoco.MjrRect(0, 0, width, height)
        key = (width, height)
        if key not in self._buffers:
            self._buffers[key] = (np.empty((height, width, 3), np.uint8), np.empty((height, width), np.float32),
                                  np.empty((height, width), bool))
        rgb_buf, depth_buf, robot_buf = self._buffers[key]
        # ours again, right before drawing: since _prepare another context may have been
        # collected, and EGL's free() releases the thread's current context, whoever owns it
        self._gl.make_current()
        mujoco.mjr_render(viewport, scene, ctx)
        mujoco.mjr_readPixels(rgb_buf, depth_buf, viewport, ctx)
        near, far = self._near, self._far
        # the depth buffer is cleared to 1 and only the robot is drawn: < 1 is the robot
        np.less(depth_buf, 1.0, out=robot_buf)
        # metres = near * far / (far - z * (far - near)), in place in the contiguous buffer
        np.multiply(depth_buf, near - far, out=depth_buf)
        np.add(depth_buf, far, out=depth_buf)
        np.divide(near * far, depth_buf, out=depth_buf)
        columns = self._columns(camera, width)
        # GL rows run bottom-up
        src_rgb, src_depth, src_robot = rgb_buf[::-1], depth_buf[::-1], robot_buf[::-1]
        if columns is not None:
            src_rgb, src_depth, src_robot = src_rgb[:, columns], src_depth[:, columns], src_robot[:, columns]
        rgb[:] = src_rgb
        np.multiply(src_depth, src_robot, out=depth)  # flip, resample and zero the background at once
        if segmentation is not None:
            scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 1
            scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 1
            try:
                self._gl.make_current()
                mujoco.mjr_render(viewport, scene, ctx)
                mujoco.mjr_readPixels(rgb_buf, None, viewport, ctx)
            finally:
                scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 0
                scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 0
            ids = rgb_buf[::-1].astype(np.int32)
            if columns is not None:
                ids = ids[:, columns]
            segid = ids[..., 0] | (ids[..., 1] << 8) | (ids[..., 2] << 16)
            lookup = self._segid_link
            segmentation[:] = lookup[np.minimum(segid, len(lookup) - 1)]
