"""A robot embodiment, built from a descriptor file (YAML) that points at its URDF.

The descriptor (:mod:`.descriptor`, format in ``docs/embodiments.md``) names the arm joints,
the home pose, the named frames (``flange`` and ``tcp`` at least), the gripper joints and the
map from opening width to finger joint values, the visible links, collision settings and
the default cameras. Joint limits and velocity limits are read from the URDF (the
descriptor may override the velocities). Everything here is light: the URDF is parsed with
the standard library; pinocchio is imported by :mod:`.kinematics` the first time FK, IK or a
collision check is asked for, MuJoCo never (the MJCF is written by :mod:`.mjcf`).
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import math
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import EmbodimentError
from .descriptor import Descriptor, EmbodimentParams, load_descriptor, resolve_location
from .mjcf import MJCF_FORMAT, cache_dir, meshes_present, write_mjcf
from .urdf import descendants, read_urdf_joints, read_urdf_links

if TYPE_CHECKING:
    from .kinematics import IKResult, Kinematics, TrajectoryIKResult

#: slack on joint limits when checking a configuration (float round-off of a clipped IK)
LIMIT_SLACK = 1e-9


@functools.cache
def _keyword_options(cls: type, method: str) -> tuple[str, ...]:
    """The keyword-only parameters of ``cls.method`` (signatures are slow to read: once)."""
    return tuple(p.name for p in inspect.signature(getattr(cls, method)).parameters.values()
                 if p.kind is inspect.Parameter.KEYWORD_ONLY)



class Embodiment:
    """One robot: joints, limits, frames, gripper, meshes, cameras, FK / IK / collisions."""

    Params = EmbodimentParams

    def __init__(self, descriptor: Descriptor, source: Path, *, urdf: Path | None = None,
                 mjcf: Path | None = None, package_dirs: list[Path] = ()):
        d = descriptor
        base = Path(source).resolve().parent
        self.descriptor, self.source, self.name = d, Path(source), d.name
        self.urdf_path = Path(urdf).resolve() if urdf else resolve_location(d.urdf, base)
        if not self.urdf_path.exists():
            raise EmbodimentError(f"{self.name}: URDF not found: {self.urdf_path}")
        self.package_dirs = [Path(p) for p in package_dirs] + [resolve_location(p, base) for p in d.package_dirs]
        if mjcf:
            self._mjcf = Path(mjcf).resolve()
        elif d.mjcf and not urdf:  # a user's own URDF never gets our bundled MJCF
            self._mjcf = resolve_location(d.mjcf, base)
        else:
            self._mjcf = None

        urdf_joints = read_urdf_joints(self.urdf_path)
        links = read_urdf_links(self.urdf_path)
        wanted = [*d.joints, *(g.name for g in (d.gripper.joints if d.gripper else []))]
        missing = [j for j in wanted if j not in urdf_joints]
        if missing:
            raise EmbodimentError(f"{self.name}: joint(s) {', '.join(missing)} not in {self.urdf_path.name}; "
                                  f"its joints: {', '.join(urdf_joints)}")
        for name, frame in d.frames.items():
            if frame.link not in links:
                raise EmbodimentError(f"{self.name}: frame {name!r} is on link {frame.link!r}, "
                                      f"not in {self.urdf_path.name}")
        for required in ("flange", "tcp"):
            if required not in d.frames:
                raise EmbodimentError(f"{self.source}: frames must include {required!r}")
        unknown = [link for link in d.visual_links if link not in links]
        if unknown:
            raise EmbodimentError(f"{self.name}: visual_links {unknown} not in {self.urdf_path.name}")

        n = len(d.joints)
        arm = [urdf_joints[j] for j in d.joints]
        self.joint_names = list(d.joints)
        self.lower = np.array([j.lower for j in arm])
        self.upper = np.array([j.upper for j in arm])
        if not np.all(np.isfinite(self.lower) & np.isfinite(self.upper)):
            raise EmbodimentError(f"{self.name}: every arm joint needs finite limits in the URDF")
        if d.velocity_limits is not None and len(d.velocity_limits) != n:
            raise EmbodimentError(f"{self.source}: velocity_limits needs {n} values, one per joint")
        self.velocity_limits = np.array(d.velocity_limits or [j.velocity for j in arm], dtype=float)
        self.links = links
        self.visual_links = list(d.visual_links)
        self.default_cameras = list(d.cameras)
        self.frames = [*d.frames, *(link for link in links if link not in d.frames)]
        self.gripper_joint_names = [g.name for g in d.gripper.joints] if d.gripper else []
        self.max_opening = d.gripper.max_opening if d.gripper else 0.0
        self._gripper_limits = [(urdf_joints[g].lower, urdf_joints[g].upper) for g in self.gripper_joint_names]
        #: links carried by the finger joints: their pose depends on the gripper opening
        self.gripper_links = descendants(urdf_joints, [urdf_joints[g].child for g in self.gripper_joint_names])
        if len(d.home) != n:
            raise EmbodimentError(f"{self.source}: home needs {n} values, one per joint")
        self.home = self.check_configuration(np.array(d.home, dtype=float))

    @classmethod
    def from_descriptor(cls, path: str | Path, **params: Any) -> Embodiment:
        return cls(load_descriptor(Path(path)), Path(path), **params)

    def __repr__(self) -> str:
        return f"Embodiment({self.name!r}, {len(self.joint_names)} joints, urdf={self.urdf_path})"

    def __getstate__(self) -> dict:
        # pinocchio and coal objects stay behind: a worker process rebuilds them on first use
        state = self.__dict__.copy()
        state.pop("kinematics", None)
        return state

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    # -- descriptions ----------------------------------------------------------------------
    @property
    def mjcf_path(self) -> Path:
        """The MJCF (same link names as the URDF); generated into the cache on first use."""
        if self._mjcf is None:
            digest = hashlib.sha256(f"{MJCF_FORMAT}|{self.urdf_path}".encode() + self.urdf_path.read_bytes()
                                    + "|".join(map(str, self.package_dirs)).encode()).hexdigest()[:16]
            out = cache_dir() / f"{self.name}-{digest}.xml"
            if not meshes_present(out):
                write_mjcf(self.urdf_path, out, self.package_dirs)
            self._mjcf = out
        return self._mjcf

    def finger_positions(self, width: float) -> np.ndarray:
        """Finger joint values for an opening of ``width`` metres (0 = closed)."""
        width = float(width)
        if not math.isfinite(width) or not (-1e-9 <= width <= self.max_opening + 1e-9):
            raise EmbodimentError(f"{self.name}: gripper opening {width} m is outside "
                                  f"[0, {self.max_opening}] m")
        values = np.array([g.offset + g.scale * width for g in self.descriptor.gripper.joints]) \
            if self.descriptor.gripper else np.zeros(0)
        lo, hi = np.array(self._gripper_limits).reshape(-1, 2).T
        return np.clip(values, lo, hi)

    # -- checks ----------------------------------------------------------------------------
    def check_configuration(self, q: Any) -> np.ndarray:
        """``q`` as a float array (n,) or (T, n), after checking count, finiteness and limits."""
        arr = np.asarray(q, dtype=float)
        n = self.dof
        if arr.ndim not in (1, 2) or arr.shape[-1] != n:
            raise EmbodimentError(f"{self.name}: expected {n} joint values ({', '.join(self.joint_names)}), "
                                  f"got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise EmbodimentError(f"{self.name}: joint values must be finite, got NaN or inf")
        bad = (arr < self.lower - LIMIT_SLACK) | (arr > self.upper + LIMIT_SLACK)
        if bad.any():
            idx = np.argwhere(bad)[0]
            j = idx[-1]
            where = f" at step {idx[0]}" if arr.ndim == 2 else ""
            raise EmbodimentError(
                f"{self.name}: joint {self.joint_names[j]} = {arr[tuple(idx)]:.4f} rad{where} is outside "
                f"its limits [{self.lower[j]:.4f}, {self.upper[j]:.4f}]")
        return arr

    def check_frame(self, frame: str) -> str:
        if frame not in self.frames:
            raise EmbodimentError(f"{self.name}: unknown frame {frame!r}; frames: {', '.join(self.frames)}")
        return frame

    # -- kinematics (pinocchio, imported on first use) --------------------------------------
    @cached_property
    def kinematics(self) -> Kinematics:
        from .kinematics import Kinematics

        frames = {name: (f.link, f.xyz, f.rpy) for name, f in self.descriptor.frames.items()}
        c = self.descriptor.collision
        return Kinematics(
            self.urdf_path, self.joint_names, frames, name=self.name, package_dirs=self.package_dirs,
            gripper_joints=self.gripper_joint_names,
            allowed_pairs=[tuple(p) for p in c.allowed_pairs], table_ignore=c.table_ignore)

    def fk(self, q: Any, frame: str = "flange", gripper_width: float = 0.0) -> np.ndarray:
        """The (4, 4) pose of ``frame`` in the base frame, metres; (T, 4, 4) for (T, n) input.

        ``gripper_width`` matters only for the finger links (:attr:`gripper_links`).
        """
        q = self.check_configuration(q)
        self.check_frame(frame)
        if frame in self.gripper_links:
            fingers = self.finger_positions(gripper_width)
            if q.ndim == 2:
                return np.stack([self.kinematics.fk_with_fingers(qi, fingers, frame) for qi in q])
            return self.kinematics.fk_with_fingers(q, fingers, frame)
        return self.kinematics.fk(q, frame)

    def jacobian(self, q: Any, frame: str = "tcp") -> np.ndarray:
        """The (6, n) Jacobian of ``frame``: [linear; angular] velocity in base-frame axes."""
        q = self.check_configuration(q)
        self.check_frame(frame)
        return self.kinematics.jacobian(q, frame)

    def _check_target(self, T: Any) -> np.ndarray:
        T = np.asarray(T, dtype=float)
        if T.shape[-2:] != (4, 4) or not np.all(np.isfinite(T)):
            raise EmbodimentError(f"{self.name}: an IK target is a finite 4x4 pose (or T x 4 x 4), "
                                  f"got shape {T.shape}")
        return T

    def _check_options(self, method: str, options: dict[str, Any]) -> dict[str, Any]:
        """``options`` of the kinematics ``method``; an unknown one is an error listing them."""
        if not options:
            return options
        known = _keyword_options(type(self.kinematics), method)
        unknown = [k for k in options if k not in known]
        if unknown:
            raise EmbodimentError(f"{self.name}: unknown {method} option(s) {', '.join(map(repr, unknown))}; "
                                  f"options: {', '.join(known)}")
        return options

    def _with_ik_defaults(self, options: dict[str, Any]) -> dict[str, Any]:
        """The descriptor's IK weights (``ik:``) under the caller's own options."""
        options = {**self.descriptor.ik.model_dump(), **options}
        if options["rot_axes"] is not None:
            self.check_frame(options["rot_axes"])
        return options

    def ik(self, T: Any, q_seed: Any = None, frame: str = "tcp", **options: Any) -> IKResult:
        """Joint values that put ``frame`` at pose ``T``; see :meth:`Kinematics.ik` for options."""
        q_seed = self.home if q_seed is None else self.check_configuration(q_seed)
        self.check_frame(frame)
        options = self._with_ik_defaults(self._check_options("ik", options))
        return self.kinematics.ik(self._check_target(T), q_seed, frame, **options)

    def ik_trajectory(self, poses: Any, q_seed: Any = None, frame: str = "tcp", **options: Any) -> TrajectoryIKResult:
        """Joint trajectory (T, n) following the (T, 4, 4) ``poses`` without branch flips."""
        q_seed = self.home if q_seed is None else self.check_configuration(q_seed)
        self.check_frame(frame)
        poses = self._check_target(poses)
        if poses.ndim != 3:
            raise EmbodimentError(f"{self.name}: ik_trajectory takes (T, 4, 4) poses, got {poses.shape}")
        options = self._with_ik_defaults(self._check_options("ik_trajectory", options))
        return self.kinematics.ik_trajectory(poses, q_seed, frame, **options)

    def reachable(self, T: Any, frame: str = "tcp", **options: Any) -> IKResult:
        """Whether ``T`` can be reached inside the limits (IK from home, canonical seeds, random restarts)."""
        self.check_frame(frame)
        options = self._with_ik_defaults(self._check_options("ik", options))
        return self.kinematics.reachable(self._check_target(T), self.home, frame, **options)

    def _table(self, table_height: float | None | str) -> float | None:
        """The table plane z: the descriptor's for ``"default"``; None: no table."""
        return self.descriptor.collision.table_height if table_height == "default" else table_height

    def collisions(self, q: Any, gripper_width: float = 0.0, table_height: float | None | str = "default"
                   ) -> list[tuple[str, str]]:
        """Link pairs in contact (``"table"`` for the table plane) at ``q``; empty if free."""
        q = self.check_configuration(q)
        fingers = self.finger_positions(gripper_width)
        height = self._table(table_height)
        return self.kinematics.collisions(q, fingers, height)

    def collisions_along(self, q: Any, gripper_width: Any = 0.0, table_height: float | None | str = "default",
                         frames: Any = None, first: bool = False) -> dict[int, list[tuple[str, str]]]:
        """The frames of a (T, n) joint trajectory in contact, each with its link pairs as in
        :meth:`collisions`: at every frame, or only at ``frames``; ``gripper_width`` one opening
        or one per frame; ``first``: stop at the first frame in contact. The checks on ``q``
        and the openings run once for the whole trajectory, not once a frame."""
        q = self.check_configuration(q)
        if q.ndim != 2:
            raise EmbodimentError(f"{self.name}: collisions_along takes (T, {self.dof}) joints, got {q.shape}")
        widths = np.broadcast_to(np.asarray(gripper_width, dtype=float), (len(q),))
        bad = ~np.isfinite(widths) | (widths < -1e-9) | (widths > self.max_opening + 1e-9)
        if bad.any():
            t = int(np.argmax(bad))
            raise EmbodimentError(f"{self.name}: gripper opening {widths[t]} m at step {t} is outside "
                                  f"[0, {self.max_opening}] m")
        fingers = {w: self.finger_positions(w) for w in np.unique(widths)}
        height = self._table(table_height)
        found: dict[int, list[tuple[str, str]]] = {}
        for t in range(len(q)) if frames is None else frames:
            pairs = self.kinematics.collisions(q[t], fingers[widths[t]], height)
            if pairs:
                found[int(t)] = pairs
                if first:
                    break
        return found

    def in_collision(self, q: Any, gripper_width: float = 0.0, table_height: float | None | str = "default") -> bool:
        q = self.check_configuration(q)
        fingers = self.finger_positions(gripper_width)
        height = self._table(table_height)
        return self.kinematics.in_collision(q, fingers, height)
