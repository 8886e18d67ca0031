"""The robot-only renderer interface, shared by every engine plugin.

A renderer is built once for an embodiment (it loads the robot's meshes) and then renders
any number of trajectories from any cameras (:class:`anchordream.camera.CameraSpec`). The
loop lives here; an engine plugin subclasses :class:`Renderer` and supplies three steps:
pose the robot, give a link's pose, draw one view into preallocated arrays. Inputs are
checked here, once, so every engine fails the same way on bad input.

Output per camera: RGB (T, H, W, 3) uint8 on a plain background, the robot mask (T, H, W)
bool, depth (T, H, W) float32 in metres along the optical axis (0 where there is no robot)
and, when asked for (``segmentation=True``) and the engine gives it, per-link segmentation
(T, H, W) int16 indexing :attr:`RenderResult.link_names` (-1 for background). Without it
the mask is where the depth is non-zero: only the robot is drawn, so that needs no extra
pass, while segmentation costs MuJoCo a second one. With ``key_state_ghost`` the RGB also
shows, faintly, the robot at its next grasp or release (:mod:`anchordream.key_state_ghost`);
the mask, depth and segmentation stay the robot's own.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from .camera import CameraSpec
from .errors import AnchorDreamError
from .key_state_ghost import draw_ghost, next_event_frames
from .trajectory import Trajectory

RGB = tuple[int, int, int]


@dataclass
class CameraRender:
    camera: CameraSpec
    rgb: np.ndarray
    mask: np.ndarray
    depth: np.ndarray
    segmentation: np.ndarray | None

    @property
    def coverage(self) -> np.ndarray:
        """Fraction of the image the robot covers, per frame."""
        return self.mask.mean(axis=(1, 2))


@dataclass
class RenderResult:
    views: dict[str, CameraRender]
    link_names: list[str]
    fps: float
    renderer: str

    def __getitem__(self, camera: str) -> CameraRender:
        if camera not in self.views:
            raise AnchorDreamError(f"no camera {camera!r} in this render; cameras: {', '.join(self.views)}")
        return self.views[camera]

    @property
    def cameras(self) -> list[str]:
        return list(self.views)

    def __len__(self) -> int:
        return len(next(iter(self.views.values())).rgb)

    def blind_cameras(self) -> list[str]:
        """Cameras that see none of the robot in any frame."""
        return [name for name, v in self.views.items() if not v.mask.any()]

    def tiled(self, mode: str = "auto") -> np.ndarray:
        """All views' RGB in one frame per time step (see :mod:`anchordream.tiling`)."""
        from .tiling import TileLayout, tile

        views = [v.rgb for v in self.views.values()]
        t, h, w, _ = views[0].shape
        return tile(views, TileLayout.for_views(len(views), h, w, mode))


class RendererParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    background: tuple[int, int, int] = Field((0, 0, 0), description="background RGB, 0-255")
    segmentation: bool = Field(False, description="also return per-link segmentation (slower)")
    key_state_ghost: float = Field(0.0, ge=0, le=1, description=(
        "draw the robot at its next grasp or release, in blue at this share of its grey level, "
        "where the robot is not (anchordream.key_state_ghost); 0: no ghost"))


class Renderer(ABC):
    """Renders an embodiment along joint trajectories; subclasses implement the engine."""

    name = "renderer"
    Params = RendererParams

    def __init__(self, embodiment, background: RGB = (0, 0, 0), segmentation: bool = False,
                 key_state_ghost: float = 0.0):
        if any(not 0 <= c <= 255 for c in background) or len(background) != 3:
            raise AnchorDreamError(f"{self.name}: background must be 3 values in 0-255, got {background}")
        if not 0 <= key_state_ghost <= 1:
            raise AnchorDreamError(f"{self.name}: key_state_ghost must be in [0, 1] (0: none), got {key_state_ghost}")
        self.key_state_ghost = key_state_ghost
        self.embodiment = embodiment
        self.background = np.asarray(background, dtype=np.uint8)
        self.segmentation = segmentation
        self.arm_joints = list(embodiment.joint_names)
        self.finger_joints = list(embodiment.gripper_joint_names)

    # -- what an engine provides -------------------------------------------------------
    #: links that can carry a camera or appear in the segmentation, in segmentation order
    link_names: list[str]

    @abstractmethod
    def _set_configuration(self, arm: np.ndarray, fingers: np.ndarray) -> None:
        """Pose the robot: arm joint values (in ``joint_names`` order) and finger values."""

    @abstractmethod
    def _link_pose(self, link: str) -> np.ndarray:
        """The current 4x4 pose of ``link`` in the base frame."""

    @abstractmethod
    def _draw(self, camera: CameraSpec, T_base_camera: np.ndarray, rgb: np.ndarray,
              depth: np.ndarray, segmentation: np.ndarray | None) -> None:
        """Draw one view into ``rgb`` (H, W, 3) on a black background, ``depth`` (H, W)
        (0 off the robot) and ``segmentation`` (H, W) (link index, -1 off the robot) when
        it is not None."""

    def _prepare(self, cameras: list[CameraSpec]) -> None:
        """Called before a render with its cameras (to size buffers); nothing by default."""

    def close(self) -> None:
        """Free engine resources (GL context, physics client)."""

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- the loop ----------------------------------------------------------------------
    def check_cameras(self, cameras: Sequence[CameraSpec]) -> list[CameraSpec]:
        cameras = list(cameras)
        if not cameras:
            raise AnchorDreamError(f"{self.name}: no cameras given; pass at least one CameraSpec")
        names = [c.name for c in cameras]
        for cam in cameras:
            if not isinstance(cam, CameraSpec):
                raise AnchorDreamError(f"{self.name}: cameras must be CameraSpec objects, got {type(cam).__name__}; "
                                       "build them with anchordream.camera.resolve_cameras")
            if names.count(cam.name) > 1:
                raise AnchorDreamError(f"{self.name}: camera name {cam.name!r} is used twice")
            if cam.attach_to is not None and cam.attach_to not in self.link_names:
                raise AnchorDreamError(
                    f"camera {cam.name!r} is attached to unknown link {cam.attach_to!r} of "
                    f"{self.embodiment.name}; links: {', '.join(self.link_names)}")
        return cameras

    def check_trajectory(self, trajectory: Trajectory | np.ndarray,
                         gripper: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, float]:
        """(arm joints (T, n), gripper openings (T,), fps), or a one-line error."""
        if isinstance(trajectory, Trajectory):
            if trajectory.embodiment != self.embodiment.name:
                raise AnchorDreamError(
                    f"trajectory {trajectory.id!r} is for embodiment {trajectory.embodiment!r}, "
                    f"but this renderer draws {self.embodiment.name!r}")
            joints, gripper, fps, what = trajectory.joints, trajectory.gripper, trajectory.fps, \
                f"trajectory {trajectory.id!r}"
        else:
            joints, fps, what = np.asarray(trajectory, dtype=np.float64), 30.0, "joint array"
            if gripper is None:
                gripper = np.full(len(joints) if joints.ndim else 0, self.embodiment.max_opening)
            gripper = np.asarray(gripper, dtype=np.float64)
        n = len(self.arm_joints)
        if joints.ndim != 2 or joints.shape[1] != n or len(joints) == 0:
            raise AnchorDreamError(
                f"{what}: joints must be (T, {n}) for {self.embodiment.name} "
                f"({', '.join(self.arm_joints)}), got shape {joints.shape}")
        if gripper.shape != (len(joints),):
            raise AnchorDreamError(f"{what}: gripper must be ({len(joints)},) openings in metres, "
                                   f"got shape {gripper.shape}")
        bad = ~np.isfinite(joints).all(axis=1) | ~np.isfinite(gripper)
        if bad.any():
            raise AnchorDreamError(f"{what}: NaN or infinite joint/gripper values at frame(s) "
                                   f"{np.flatnonzero(bad)[:5].tolist()}; fix or drop those frames")
        top = self.embodiment.max_opening
        outside = np.flatnonzero((gripper < -1e-9) | (gripper > top + 1e-9))
        if len(outside):
            t = int(outside[0])
            raise AnchorDreamError(
                f"{what}: gripper opening {gripper[t]:.4g} at frame {t} is outside {self.embodiment.name}'s "
                f"[0, {top}] m; map the dataset's gripper unit in seed.params (or clean the seeds: "
                "seed.cleaning.gripper_tolerance)")
        return joints, gripper, fps

    def render(self, trajectory: Trajectory | np.ndarray, cameras: Sequence[CameraSpec],
               gripper: np.ndarray | None = None) -> RenderResult:
        """Render every frame of ``trajectory`` (or a (T, n) joint array) from ``cameras``."""
        joints, openings, fps = self.check_trajectory(trajectory, gripper)
        cameras = self.check_cameras(cameras)
        self._prepare(cameras)
        T = len(joints)
        outputs = {}
        for cam in cameras:
            outputs[cam.name] = CameraRender(
                camera=cam,
                rgb=np.empty((T, cam.height, cam.width, 3), np.uint8),
                mask=np.empty((T, cam.height, cam.width), bool),
                depth=np.empty((T, cam.height, cam.width), np.float32),
                segmentation=np.empty((T, cam.height, cam.width), np.int16) if self.segmentation else None,
            )
        background_black = not self.background.any()
        for t in range(T):
            self._set_configuration(joints[t], np.asarray(self.embodiment.finger_positions(openings[t])))
            for cam in cameras:
                out = outputs[cam.name]
                parent = self._link_pose(cam.attach_to) if cam.attach_to else None
                seg = out.segmentation[t] if out.segmentation is not None else None
                self._draw(cam, cam.world_pose(parent), out.rgb[t], out.depth[t], seg)
                if seg is not None:
                    np.greater_equal(seg, 0, out=out.mask[t])
                else:
                    np.greater(out.depth[t], 0, out=out.mask[t])
                if not background_black:
                    out.rgb[t][~out.mask[t]] = self.background
        if self.key_state_ghost:
            events = next_event_frames(openings)
            for out in outputs.values():
                draw_ghost(out.rgb, out.mask, events, self.key_state_ghost, self.background)
        return RenderResult(outputs, list(self.link_names), fps, self.name)
