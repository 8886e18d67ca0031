"""Kinematics of one robot with pinocchio: FK, Jacobians, IK, trajectory IK, collisions.

The arm model is pinocchio's reduced model of the URDF with every non-arm joint (the
fingers) locked, so ``q`` is exactly the arm joints, in the order given. Named frames
(``flange``, ``tcp``, a camera mount) are added to that model as operational frames.

IK is Levenberg-Marquardt damped least squares on the frame error expressed in the frame
itself (position error ``R^T (p* - p)``, rotation error ``log3(R^T R*)``), with weights on
position and orientation, projected onto the joint limits after every step; a joint held
at a limit that the step pushes further is left out of that step. The rotation weight may
be one per axis (x, y, z) of the IK frame or of another frame (``rot_axes``, a link or named
frame): an arm with fewer than six joints cannot reach every orientation, and a zero weight
leaves the rotation about that axis free (neither solved for nor checked; ``rot_err`` is
the error about the weighted axes). On a 5-joint arm whose pitch joints are parallel (the
SO-101) the rotation it cannot make is about the axis in the arm's plane normal to the tool
axis, fixed in the wrist link, not in the TCP frame that turns with the wrist roll: hence
``rot_axes``. The rotation rows of the Jacobian are the identity approximation of
``d log3`` while the weights are equal: along the error itself it is exact (the error is
the rotation's own axis), so the step still descends; unequal weights need the other
directions too and get the exact ``Jlog3(E) E^T`` (E = R^T R*), without which a large
error about a free axis turns the steps about the others. A warm start
(the previous waypoint) makes it converge in one or two steps along a trajectory. From a
far seed (the home pose) a local solver ends against a joint limit for 28% of random
reachable targets on PiPER, 11% on Panda: the basin is wrong, not the step (adaptive
damping or more iterations do not change it). So when the seed fails, ``ik`` tries a fixed list of
canonical seeds, in order, derived from the limits and the target: postures (the seed's
own, mid-range, then the 8 rows of an L8 orthogonal array at a quarter and three quarters
of each joint's range), each with joint 1 turned toward the target's azimuth and then away
from it (when joint 1 turns about the base z axis, as on most arms). Only then come random
restarts (``restarts``), drawn from a generator seeded by the caller so results repeat. It
never returns a wrong ``q``: on failure ``q`` is ``None`` and ``reason`` says why
(``best_q`` holds the closest configuration found, for diagnosis).

Collisions use the URDF's collision geometry through coal on the full model (fingers set
from the gripper opening): self-collision between links that are not adjacent and not in
the allowed list, and contact with the table, a half-space below ``z = table_height`` (a
mesh meets it as its convex hull: see :meth:`Kinematics._collision_model`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import AnchorDreamError

TABLE = "table"
#: the L8(2^7) orthogonal array: 8 rows in which every pair of columns meets each level
#: pair equally often, so 8 postures spread over the joint ranges of up to 8 joints
L8 = np.array([[0, 0, 0, 0, 0, 0, 0], [0, 0, 0, 1, 1, 1, 1], [0, 1, 1, 0, 0, 1, 1], [0, 1, 1, 1, 1, 0, 0],
               [1, 0, 1, 0, 1, 0, 1], [1, 0, 1, 1, 0, 1, 0], [1, 1, 0, 0, 1, 1, 0], [1, 1, 0, 1, 0, 0, 1]])


def _solve_spd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x = b`` for a symmetric positive definite ``a`` (Cholesky, LAPACK's dposv: a
    fraction of numpy.linalg.solve's overhead on a 7x7 system)."""
    global _dposv
    if _dposv is None:
        from scipy.linalg.lapack import dposv as _dposv
    _, x, info = _dposv(a, b)
    return x if info == 0 else np.linalg.solve(a, b)


_dposv = None


class KinematicsError(AnchorDreamError):
    """A robot description pinocchio cannot use as an arm."""


def task_weights(pos_weight: float, rot_weight: float | Sequence[float], name: str = "robot") -> np.ndarray:
    """The 6 weights of the frame error [position x y z, rotation x y z], frame axes."""
    rot = np.broadcast_to(np.asarray(rot_weight, dtype=float), (3,)) if np.ndim(rot_weight) in (0, 1) \
        and np.size(rot_weight) in (1, 3) else None
    if rot is None or not np.all(np.isfinite(rot)) or np.any(rot < 0):
        raise KinematicsError(f"{name}: rot_weight is one weight >= 0 or three (about the x, y, z axes), "
                              f"got {rot_weight!r}")
    if not (math.isfinite(pos_weight) and pos_weight > 0):
        raise KinematicsError(f"{name}: pos_weight must be a positive number, got {pos_weight!r}")
    return np.concatenate([[pos_weight] * 3, rot])


@dataclass
class IKResult:
    """``q`` is ``None`` unless ``success``; errors are metres and radians at ``best_q``."""

    q: np.ndarray | None
    success: bool
    reason: str
    pos_err: float
    rot_err: float
    iterations: int = 0
    best_q: np.ndarray | None = field(default=None, repr=False)


@dataclass
class TrajectoryIKResult:
    """``q`` (T, n) is ``None`` unless every waypoint succeeded within the joint-step bound."""

    q: np.ndarray | None
    success: bool
    reason: str
    failed_step: int | None
    pos_err: np.ndarray
    rot_err: np.ndarray
    iterations: int = 0


def _placement(xyz: Sequence[float], rpy: Sequence[float]) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(*map(float, rpy)), np.asarray(xyz, dtype=float))


class Kinematics:
    """FK / IK / collision for the arm joints ``joint_names`` of ``urdf``."""

    def __init__(self, urdf: Path, joint_names: Sequence[str],
                 frames: dict[str, tuple[str, Sequence[float], Sequence[float]]], *,
                 name: str = "robot", package_dirs: Sequence[Path] = (),
                 gripper_joints: Sequence[str] = (), allowed_pairs: Sequence[tuple[str, str]] = (),
                 table_ignore: Sequence[str] = ()):
        self.name, self.urdf = name, Path(urdf)
        self.package_dirs = [str(p) for p in (*package_dirs, self.urdf.parent)]
        self.full = pin.buildModelFromUrdf(str(self.urdf))
        for j in self.full.joints[1:]:
            if j.nq != 1 or j.nv != 1:
                raise KinematicsError(f"{name}: joint {self.full.names[j.id]} has {j.nq} coordinates; "
                                      "only revolute and prismatic joints are supported")
        keep = set(joint_names)
        lock = [self.full.getJointId(n) for n in self.full.names[1:] if n not in keep]
        self.model = pin.buildReducedModel(self.full, lock, pin.neutral(self.full))
        # the reduced model orders joints as the kinematic tree does; q follows joint_names
        order = [self.model.idx_qs[self.model.getJointId(n)] for n in joint_names]
        if order != list(range(len(joint_names))):
            raise KinematicsError(f"{name}: list the arm joints in kinematic-tree order: "
                                  f"{', '.join(self.model.names[1:])}")
        self.n = self.model.nq
        self._eye = np.eye(self.n)
        self.lower = self.model.lowerPositionLimit.copy()
        self.upper = self.model.upperPositionLimit.copy()
        for fname, (link, xyz, rpy) in frames.items():
            self._add_frame(self.model, fname, link, _placement(xyz, rpy))
        self.data = self.model.createData()  # after the frames: Data is sized for them
        self._azimuth_sign = self._base_yaw_axis()
        mid, span = (self.lower + self.upper) / 2, self.upper - self.lower
        levels = L8[:, np.arange(self.n - 1) % L8.shape[1]]  # past 8 joints columns repeat
        #: joints 2..n of the canonical postures after the seed's own
        self._postures = [mid[1:], *(self.lower[1:] + (0.25 + 0.5 * row) * span[1:] for row in levels)]
        self._frame_ids: dict[str, int] = {}
        self._gripper_joints = list(gripper_joints)
        self._allowed = {frozenset(p) for p in allowed_pairs}
        self._table_ignore = set(table_ignore)
        self._collision: tuple | None = None

    def _base_yaw_axis(self) -> float:
        """+1 or -1 when joint 1 turns about the base z axis through the origin, else 0."""
        q = pin.neutral(self.model)
        pin.computeJointJacobians(self.model, self.data, q)
        column = pin.getJointJacobian(self.model, self.data, 1, pin.WORLD)[:, 0]
        linear, angular = column[:3], column[3:]
        if np.linalg.norm(linear) < 1e-9 and abs(abs(angular[2]) - 1) < 1e-9:
            return float(np.sign(angular[2]))
        return 0.0

    def _canonical_seeds(self, target: pin.SE3, q_seed: np.ndarray, fid: int):
        """Seeds tried after ``q_seed``, in order (see the module docstring); lazily built."""
        p = target.translation
        for rest in (q_seed[1:], *self._postures):
            q = np.concatenate([[0.0], rest])
            if not self._azimuth_sign:
                q[0] = q_seed[0]
                yield q
                continue
            # turn the posture so that the frame's azimuth is the target's, then opposite
            pin.forwardKinematics(self.model, self.data, q)
            reach = pin.updateFramePlacement(self.model, self.data, fid).translation
            turn = math.atan2(p[1], p[0]) - math.atan2(reach[1], reach[0])
            for angle in (turn, turn + math.pi):
                angle = (angle + math.pi) % (2 * math.pi) - math.pi
                q = q.copy()
                q[0] = min(max(self._azimuth_sign * angle, self.lower[0]), self.upper[0])
                yield q

    def _random_seeds(self, count: int, seed: int):
        if count:
            rng = np.random.default_rng(seed)
            for _ in range(count):
                yield rng.uniform(self.lower, self.upper)

    @staticmethod
    def _add_frame(model: pin.Model, name: str, link: str, offset: pin.SE3) -> None:
        parent = model.frames[model.getFrameId(link)]
        model.addFrame(pin.Frame(name, parent.parentJoint, model.getFrameId(link),
                                 parent.placement * offset, pin.FrameType.OP_FRAME))

    def frame_id(self, frame: str) -> int:
        fid = self._frame_ids.get(frame)
        if fid is None:
            if not self.model.existFrame(frame):
                raise KinematicsError(f"{self.name}: unknown frame {frame!r}")
            # a named frame shadows a link of the same name: take the last one added
            fid = max(i for i, f in enumerate(self.model.frames) if f.name == frame)
            self._frame_ids[frame] = fid
        return fid

    # -- forward kinematics -----------------------------------------------------------------
    def fk(self, q: np.ndarray, frame: str) -> np.ndarray:
        fid = self.frame_id(frame)
        if q.ndim == 2:
            return np.stack([self.fk(qi, frame) for qi in q])
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, fid).homogeneous.copy()

    def fk_with_fingers(self, q: np.ndarray, fingers: np.ndarray, frame: str) -> np.ndarray:
        """FK on the full model, for links that move with the fingers."""
        self._collision_model()
        fdata = self._collision[2]
        pin.forwardKinematics(self.full, fdata, self._full_q(q, fingers))
        return pin.updateFramePlacement(self.full, fdata, self.full.getFrameId(frame)).homogeneous.copy()

    def jacobian(self, q: np.ndarray, frame: str) -> np.ndarray:
        return pin.computeFrameJacobian(self.model, self.data, q, self.frame_id(frame),
                                        pin.LOCAL_WORLD_ALIGNED)

    # -- inverse kinematics -----------------------------------------------------------------
    def _solve(self, target: pin.SE3, q0: np.ndarray, fid: int, w: np.ndarray, pos_tol: float,
               rot_tol: float, max_iters: int, axes_fid: int | None = None
               ) -> tuple[np.ndarray, float, float, int, bool]:
        """Levenberg-Marquardt from ``q0``; returns (q, pos_err, rot_err, iterations, converged).

        ``w`` from :func:`task_weights`, its rotation part about the axes of frame
        ``axes_fid`` (``None``: of ``fid``); ``rot_err`` is about the axes of positive weight.
        """
        model, data, lower, upper = self.model, self.data, self.lower, self.upper
        eye = self._eye
        q = np.minimum(np.maximum(q0, lower), upper)
        err = np.empty(6)
        checked = (w[3:] > 0).astype(float)
        exact_rotation = not (w[3] == w[4] == w[5])
        if not exact_rotation:
            axes_fid = None  # equal weights: the axes they are about do not matter
        pe = re = math.inf
        # (a warm-started solve takes about one step: the small-array numpy calls of each,
        # not pinocchio, are its cost, hence LAPACK's dposv and plain floats below)
        for it in range(max_iters + 1):
            pin.computeJointJacobians(model, data, q)
            placement = pin.updateFramePlacement(model, data, fid)
            dM = placement.actInv(target)
            err[:3] = dM.translation
            err[3:] = pin.log3(dM.rotation)
            # the rotation error in the weights' axes: a rotation, so its norm stays
            to_axes = None if axes_fid is None else \
                pin.updateFramePlacement(model, data, axes_fid).rotation.T @ placement.rotation
            if to_axes is not None:
                err[3:] = to_axes @ err[3:]
            pe = math.sqrt(err[0] ** 2 + err[1] ** 2 + err[2] ** 2)
            re = math.sqrt(checked[0] * err[3] ** 2 + checked[1] * err[4] ** 2 + checked[2] * err[5] ** 2)
            if pe <= pos_tol and re <= rot_tol:
                return q, pe, re, it, True
            if it == max_iters:
                break
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL)
            if exact_rotation:
                J = J.copy()
                J[3:] = pin.Jlog3(dM.rotation) @ dM.rotation.T @ J[3:]
                if to_axes is not None:
                    J[3:] = to_axes @ J[3:]
            JtW = J.T * w
            we = w * err
            # Sugihara's damping: the squared weighted error plus a small bias keeps steps
            # short far from the target and Gauss-Newton fast close to it
            lam = 0.5 * float(err @ we) + 1e-6
            dq = _solve_spd(JtW @ J + lam * eye, JtW @ err)
            # a joint held at its limit and pushed further would only be clipped back: solve
            # again without it so the other joints take over its share of the motion
            blocked = ((q <= lower) & (dq < 0)) | ((q >= upper) & (dq > 0))
            if blocked.any():
                J = J.copy()
                J[:, blocked] = 0.0
                JtW = J.T * w
                dq = _solve_spd(JtW @ J + lam * eye, JtW @ err)
            q = np.minimum(np.maximum(q + dq, lower), upper)
        return q, pe, re, max_iters, False

    def ik(self, T: np.ndarray, q_seed: np.ndarray, frame: str, *, pos_weight: float = 1.0,
           rot_weight: float | Sequence[float] = 1.0, pos_tol: float = 1e-4, rot_tol: float = 1e-3,
           max_iters: int = 60, canonical_seeds: bool = True, restarts: int = 0,
           seed: int = 0, rot_axes: str | None = None) -> IKResult:
        """Solve for ``frame`` at ``T`` from ``q_seed``; ``rot_weight=0`` solves position only.

        ``rot_weight`` is one weight or three, about the x, y, z axes of ``frame`` (or of the
        frame ``rot_axes``); a zero leaves that rotation free (``[1, 1, 0]``: position and
        tool z axis, roll free).
        If that fails, the canonical seeds (``canonical_seeds``), then ``restarts`` random
        in-limit seeds are tried, in order; the first solution found is returned.
        """
        fid = self.frame_id(frame)
        target = pin.SE3(T[:3, :3], T[:3, 3]) if not isinstance(T, pin.SE3) else T
        w = task_weights(pos_weight, rot_weight, self.name)
        axes_fid = None if rot_axes is None or rot_axes == frame else self.frame_id(rot_axes)
        starts = itertools.chain(
            [q_seed], self._canonical_seeds(target, q_seed, fid) if canonical_seeds else (),
            self._random_seeds(restarts, seed))
        best = None
        total = attempts = 0
        for q0 in starts:
            attempts += 1
            q, pe, re, its, ok = self._solve(target, q0, fid, w, pos_tol, rot_tol, max_iters, axes_fid)
            total += its
            if ok:
                return IKResult(q.copy(), True, "ok", pe, re, total, q.copy())
            if best is None or pe + 0.1 * re < best[1] + 0.1 * best[2]:
                best = (q.copy(), pe, re)
        q, pe, re = best
        at_limit = [self.model.names[j + 1] for j in range(self.n)
                    if q[j] <= self.lower[j] + 1e-6 or q[j] >= self.upper[j] - 1e-6]
        why = (f"joint(s) {', '.join(at_limit)} at their limits" if at_limit
               else "no convergence (target out of reach or near a singularity)")
        reason = (f"{self.name}: IK for {frame!r} did not converge after {attempts} attempt(s): "
                  f"{why}; closest {pe * 1000:.2f} mm / {math.degrees(re):.2f} deg")
        return IKResult(None, False, reason, pe, re, total, q)

    def ik_trajectory(self, poses: np.ndarray, q_seed: np.ndarray, frame: str, *,
                      max_joint_step: float | np.ndarray = 0.5, pos_weight: float = 1.0,
                      rot_weight: float | Sequence[float] = 1.0, pos_tol: float = 1e-4, rot_tol: float = 1e-3,
                      max_iters: int = 60, canonical_seeds: bool = True, restarts: int = 8,
                      seed: int = 0, rot_axes: str | None = None,
                      posture_gain: float = 0.2) -> TrajectoryIKResult:
        """Follow ``poses`` (T, 4, 4); each waypoint is warm-started from the last two.

        Only the first waypoint may use canonical seeds and random restarts; afterwards a step larger than
        ``max_joint_step`` (rad, scalar or per joint) is a branch flip and fails the trajectory.
        On an arm with joints to spare (Panda: 7 for a 6-D pose) each solution is also pulled,
        within the null space of the task, a fraction ``posture_gain`` of the way back towards
        the first waypoint's configuration: the warm start's extrapolation otherwise carries
        the self-motion on, and over a few seconds the elbow drifts into a joint limit.
        """
        fid = self.frame_id(frame)
        w = task_weights(pos_weight, rot_weight, self.name)
        axes_fid = None if rot_axes is None or rot_axes == frame else self.frame_id(rot_axes)
        n_steps = len(poses)
        out = np.empty((n_steps, self.n))
        pos_err, rot_err = np.full(n_steps, np.nan), np.full(n_steps, np.nan)
        first = self.ik(poses[0], q_seed, frame, pos_weight=pos_weight, rot_weight=rot_weight,
                        pos_tol=pos_tol, rot_tol=rot_tol, max_iters=max_iters,
                        canonical_seeds=canonical_seeds, restarts=restarts, seed=seed,
                        rot_axes=rot_axes)
        pos_err[0], rot_err[0] = first.pos_err, first.rot_err
        if not first.success:
            return TrajectoryIKResult(None, False, f"waypoint 0: {first.reason}", 0, pos_err, rot_err,
                                      first.iterations)
        out[0] = first.q
        total = first.iterations
        step_bound = np.broadcast_to(np.asarray(max_joint_step, dtype=float), (self.n,))
        task = w > 0
        redundant = posture_gain > 0 and axes_fid is None and self.n > int(task.sum())
        for k in range(1, n_steps):
            # constant-velocity extrapolation: the next solution is usually closer to it
            guess = out[k - 1] if k == 1 else 2 * out[k - 1] - out[k - 2]
            target = pin.SE3(poses[k, :3, :3], poses[k, :3, 3])
            q, pe, re, its, ok = self._solve(target, guess, fid, w, pos_tol, rot_tol, max_iters, axes_fid)
            total += its
            pos_err[k], rot_err[k] = pe, re
            if not ok and k > 1:  # the extrapolation may overshoot at a turn: retry from the last q
                q, pe, re, its, ok = self._solve(target, out[k - 1], fid, w, pos_tol, rot_tol, max_iters, axes_fid)
                total += its
                pos_err[k], rot_err[k] = pe, re
            if ok and redundant:
                q, its = self._towards_posture(q, out[0], target, fid, w, task, posture_gain, pos_tol,
                                               rot_tol, max_iters)
                total += its
            if not ok:
                return TrajectoryIKResult(
                    None, False, f"{self.name}: waypoint {k}: IK did not converge "
                    f"({pe * 1000:.2f} mm / {math.degrees(re):.2f} deg off); the path leaves the "
                    "reachable workspace or the joint limits", k, pos_err, rot_err, total)
            jump = np.abs(q - out[k - 1])
            if np.any(jump > step_bound):
                j = int(np.argmax(jump - step_bound))
                return TrajectoryIKResult(
                    None, False, f"{self.name}: waypoint {k}: joint {self.model.names[j + 1]} would jump "
                    f"{jump[j]:.3f} rad (> {step_bound[j]:.3f}): a branch flip; slow the path down or "
                    "change it", k, pos_err, rot_err, total)
            out[k] = q
        return TrajectoryIKResult(out, True, "ok", None, pos_err, rot_err, total)

    def _towards_posture(self, q: np.ndarray, q_ref: np.ndarray, target: pin.SE3, fid: int, w: np.ndarray,
                         task: np.ndarray, gain: float, pos_tol: float, rot_tol: float,
                         max_iters: int) -> tuple[np.ndarray, int]:
        """``q`` moved ``gain`` of the way to ``q_ref`` in the null space of the task's Jacobian,
        then solved again onto the target (a step or two); ``q`` itself if that fails."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        J = pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL)[task]
        # the projector onto the task's null space, I - J+ J, with J+ = J^T (J J^T)^-1 (5x
        # cheaper than an SVD pseudo-inverse), slightly damped so that it stays bounded at a
        # singularity (the solve onto the target below corrects what the damping leaves)
        null = self._eye - J.T @ _solve_spd(J @ J.T + 1e-9 * self._eye[:len(J), :len(J)], J)
        moved = np.minimum(np.maximum(q + null @ (gain * (q_ref - q)), self.lower), self.upper)
        q2, _, _, its, ok = self._solve(target, moved, fid, w, pos_tol, rot_tol, max_iters)
        return (q2, its) if ok else (q, its)

    def reachable(self, T: np.ndarray, q_home: np.ndarray, frame: str, *, restarts: int = 16,
                  seed: int = 0, **options) -> IKResult:
        return self.ik(T, q_home, frame, restarts=restarts, seed=seed, **options)

    # -- collisions -------------------------------------------------------------------------
    def _collision_model(self) -> tuple:
        if self._collision is not None:
            return self._collision
        import coal

        full = self.full
        geom = pin.buildGeomFromUrdf(full, str(self.urdf), pin.GeometryType.COLLISION,
                                     package_dirs=self.package_dirs)

        def link_of(obj) -> str:
            return full.frames[obj.parentFrame].name

        geom.addAllCollisionPairs()
        # adjacent bodies (one pinocchio joint the parent of the other's) touch by design
        skip = []
        for cp in geom.collisionPairs:
            a, b = geom.geometryObjects[cp.first], geom.geometryObjects[cp.second]
            ja, jb = a.parentJoint, b.parentJoint
            if (full.parents[ja] == jb or full.parents[jb] == ja
                    or frozenset((link_of(a), link_of(b))) in self._allowed):
                skip.append((cp.first, cp.second))
        for first, second in skip:
            geom.removeCollisionPair(pin.CollisionPair(first, second))
        table = pin.GeometryObject(TABLE, 0, 0, pin.SE3.Identity(),
                                   coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0))
        table_id = geom.addGeometryObject(table)
        table_pairs = []
        # a mesh meets the table plane when one of its vertices is below it, that is when its
        # convex hull does: coal tests a half-space against every triangle of a mesh (no
        # bounding volume excludes it, 5-15 ms per 10k-triangle mesh such as the SO-101's)
        # and against a convex hull by its support point, so each mesh meets the table as
        # its hull (the same answer), a geometry of its own that no other pair uses
        for i, obj in enumerate(list(geom.geometryObjects[:table_id])):
            if link_of(obj) in self._table_ignore or obj.parentJoint == 0:
                continue
            if isinstance(obj.geometry, coal.BVHModelBase):
                obj.geometry.buildConvexHull(False, "Qt")
                i = geom.addGeometryObject(pin.GeometryObject(
                    f"{obj.name}/hull", obj.parentJoint, obj.parentFrame, obj.placement,
                    obj.geometry.convex))
            geom.addCollisionPair(pin.CollisionPair(i, table_id))
            table_pairs.append(len(geom.collisionPairs) - 1)
        gdata = geom.createData()
        fdata = full.createData()
        arm_idx = [full.idx_qs[full.getJointId(n)] for n in self.model.names[1:]]
        finger_idx = [full.idx_qs[full.getJointId(n)] for n in self._gripper_joints]
        self._collision = (geom, gdata, fdata, table_id, table_pairs, arm_idx, finger_idx, link_of)
        return self._collision

    def _full_q(self, q: np.ndarray, fingers: np.ndarray) -> np.ndarray:
        geom, gdata, fdata, table_id, table_pairs, arm_idx, finger_idx, *_ = self._collision_model()
        qf = pin.neutral(self.full)
        qf[arm_idx] = q
        qf[finger_idx] = fingers
        return qf

    def _prepare(self, q: np.ndarray, fingers: np.ndarray, table_height: float | None) -> tuple:
        geom, gdata, fdata, table_id, table_pairs, *_ = self._collision_model()
        geom.geometryObjects[table_id].placement = pin.SE3(
            np.eye(3), np.array([0.0, 0.0, table_height or 0.0]))
        for k in table_pairs:
            gdata.activeCollisionPairs[k] = table_height is not None
        pin.updateGeometryPlacements(self.full, fdata, geom, gdata, self._full_q(q, fingers))
        return geom, gdata

    def collisions(self, q: np.ndarray, fingers: np.ndarray, table_height: float | None) -> list[tuple[str, str]]:
        # most configurations asked about are free: the early-stopping check tells them (at the
        # home pose 3.7x faster than listing every pair on PiPER, 2x on Panda)
        if not self.in_collision(q, fingers, table_height):
            return []
        geom, gdata = self._prepare(q, fingers, table_height)
        pin.computeCollisions(geom, gdata, False)
        link_of = self._collision[-1]
        hits = []
        for k, cp in enumerate(geom.collisionPairs):
            if gdata.activeCollisionPairs[k] and gdata.collisionResults[k].isCollision():
                a, b = geom.geometryObjects[cp.first], geom.geometryObjects[cp.second]
                pair = (link_of(a) if a.name != TABLE else TABLE, link_of(b) if b.name != TABLE else TABLE)
                if pair not in hits:
                    hits.append(pair)
        return hits

    def in_collision(self, q: np.ndarray, fingers: np.ndarray, table_height: float | None) -> bool:
        geom, gdata = self._prepare(q, fingers, table_height)
        return bool(pin.computeCollisions(geom, gdata, True))
