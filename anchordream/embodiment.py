"""A robot embodiment, built from a descriptor file (YAML) that points at its URDF.

The descriptor (format documented in ``docs/embodiments.md``) names the arm joints, the
home pose, the named frames (``flange`` and ``tcp`` at least), the gripper joints and the
map from opening width to finger joint values, the visible links, collision settings and
the default cameras. Joint limits and velocity limits are read from the URDF (the
descriptor may override the velocities). Everything here is light: the URDF is parsed with
the standard library; pinocchio is imported by :mod:`anchordream.kinematics` the first time
FK, IK or a collision check is asked for, MuJoCo only if an MJCF has to be generated.

The MJCF a renderer loads has one body per URDF link, with the same names, so that MuJoCo,
PyBullet and pinocchio see the same robot: when the descriptor gives none, it is generated
from the URDF by :func:`write_mjcf` (our converter: MuJoCo's own URDF import fuses fixed
links and drops their names).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import inspect
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .errors import AnchorDreamError
from .manifest import CameraConfig

if TYPE_CHECKING:
    from .kinematics import IKResult, Kinematics, TrajectoryIKResult

DESCRIPTOR_VERSION = 1
#: slack on joint limits when checking a configuration (float round-off of a clipped IK)
LIMIT_SLACK = 1e-9


class EmbodimentError(AnchorDreamError):
    """A bad descriptor, robot description or configuration for an embodiment."""


# -- the descriptor ------------------------------------------------------------------------
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


Vector3 = Annotated[list[float], Field(min_length=3, max_length=3)]


class FrameSpec(_Strict):
    """A named frame rigidly attached to a link: ``link`` then translate ``xyz``, rotate ``rpy``."""

    link: str
    xyz: Vector3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy: Vector3 = Field(default_factory=lambda: [0.0, 0.0, 0.0], description="URDF roll-pitch-yaw")


class GripperJoint(_Strict):
    """One finger joint: ``value = offset + scale * opening_width``."""

    name: str
    scale: float
    offset: float = 0.0


class GripperSpec(_Strict):
    joints: list[GripperJoint] = Field(min_length=1)
    max_opening: float = Field(gt=0, description="widest opening between the fingers, metres")


class CollisionSpec(_Strict):
    allowed_pairs: list[Annotated[list[str], Field(min_length=2, max_length=2)]] = Field(
        default_factory=list,
        description="link pairs never checked (adjacent links are always allowed)")
    table_height: float | None = Field(0.0, description="table plane z in the base frame; null: no table")
    table_ignore: list[str] = Field(default_factory=list, description="links that rest on the table")


class Descriptor(_Strict):
    format: Literal[1] = Field(description="descriptor format version")
    name: str
    description: str = ""
    urdf: str = Field(description="path relative to the descriptor, or python://<package>/<path>")
    mjcf: str | None = Field(None, description="same forms; generated from the URDF when omitted")
    package_dirs: list[str] = Field(default_factory=list, description="where package:// meshes resolve")
    joints: list[str] = Field(min_length=1, description="arm joints, in the order of q")
    home: list[float]
    velocity_limits: list[float] | None = Field(None, description="rad/s; from the URDF if omitted")
    frames: dict[str, FrameSpec]
    gripper: GripperSpec | None = None
    visual_links: list[str] = Field(min_length=1)
    collision: CollisionSpec = Field(default_factory=CollisionSpec)
    cameras: list[CameraConfig] = Field(default_factory=list)


class EmbodimentParams(_Strict):
    """What a manifest's ``embodiment.params`` may override (a vendor's own mesh URDF)."""

    urdf: Path | None = Field(None, description="robot URDF to use instead of the bundled one")
    mjcf: Path | None = Field(None, description="MJCF to use; generated from the URDF if omitted")
    package_dirs: list[Path] = Field(default_factory=list, description="where its package:// meshes are")


def resolve_location(value: str, base: Path) -> Path:
    """A descriptor path: ``python://pkg/sub/file`` is inside an installed package."""
    if value.startswith("python://"):
        package, _, rest = value.removeprefix("python://").partition("/")
        spec = importlib.util.find_spec(package)
        if spec is None or not spec.submodule_search_locations:
            raise EmbodimentError(f"{value}: Python package {package!r} is not installed; "
                                  f"pip install {package}")
        return Path(next(iter(spec.submodule_search_locations))) / rest
    path = Path(value).expanduser()
    return path if path.is_absolute() else base / path


def load_descriptor(path: Path) -> Descriptor:
    """Read and validate a descriptor; errors name the file and the field."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise EmbodimentError(f"cannot read embodiment descriptor {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise EmbodimentError(f"{path}: invalid YAML: {exc}") from None
    try:
        return Descriptor.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first["loc"]) or "(root)"
        raise EmbodimentError(f"{path} [{loc}]: {first['msg']}") from None


# -- the URDF, read with the standard library ---------------------------------------------
@dataclass(frozen=True)
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    lower: float
    upper: float
    velocity: float


def read_urdf_joints(urdf: Path) -> dict[str, UrdfJoint]:
    try:
        root = ET.parse(urdf).getroot()
    except (OSError, ET.ParseError) as exc:
        raise EmbodimentError(f"cannot read URDF {urdf}: {exc}") from None
    joints = {}
    for j in root.iter("joint"):
        limit = j.find("limit")
        get = (lambda k, d: float(limit.get(k, d))) if limit is not None else (lambda k, d: d)
        joints[j.get("name")] = UrdfJoint(
            name=j.get("name"), type=j.get("type"), parent=j.find("parent").get("link"),
            child=j.find("child").get("link"), lower=get("lower", -math.inf),
            upper=get("upper", math.inf), velocity=get("velocity", math.inf))
    return joints


def _descendants(joints: dict[str, UrdfJoint], links: list[str]) -> list[str]:
    out, todo = [], list(links)
    while todo:
        link = todo.pop(0)
        out.append(link)
        todo += [j.child for j in joints.values() if j.parent == link]
    return out


def read_urdf_links(urdf: Path) -> list[str]:
    return [link.get("name") for link in ET.parse(urdf).getroot().iter("link")]


# -- URDF -> MJCF -------------------------------------------------------------------------
def _floats(text: str | None, default: str) -> list[float]:
    return [float(v) for v in (text or default).split()]


def _rpy_to_quat(rpy: list[float]) -> list[float]:
    """URDF fixed-axis roll-pitch-yaw (R = Rz Ry Rx) to a MuJoCo quaternion (w, x, y, z)."""
    r, p, y = (a / 2 for a in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


def _rpy_to_matrix(rpy: list[float]) -> np.ndarray:
    w, x, y, z = _rpy_to_quat(rpy)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _fmt(values) -> str:
    return " ".join(f"{v:.10g}" for v in values)


def _mesh_file(filename: str, urdf: Path, package_dirs: list[Path]) -> Path:
    if filename.startswith("package://"):
        rel = filename.removeprefix("package://")
        for base in [*package_dirs, urdf.parent]:
            # package://<pkg>/<path>: the package folder may be given, or the folder above it
            for candidate in (base / rel, base / rel.partition("/")[2]):
                if candidate.exists():
                    return candidate.resolve()
        raise EmbodimentError(f"{urdf}: mesh {filename} not found under {package_dirs or [urdf.parent]}; "
                              f"give package_dirs")
    path = Path(filename.removeprefix("file://"))
    return path if path.is_absolute() else (urdf.parent / path).resolve()


def merged_obj(path: Path, cache: Path) -> Path:
    """``path`` itself, or a copy in ``cache`` with its objects merged into one.

    MuJoCo's OBJ decoder keeps only the first object (``o``/``g``) of a file, so a visual
    mesh exported in parts (pybullet's Panda link3, link5, link6, hand) would lose most of
    its faces. OBJ indices are global to the file, so dropping the object lines merges them.
    Texture coordinates go too: the robot is drawn in its material colours, and MuJoCo warns
    about every merged part whose faces lack them.
    """
    text = path.read_text(errors="replace")
    lines = text.splitlines()
    if sum(line.startswith(("o ", "g ")) for line in lines) <= 1:
        return path
    digest = hashlib.sha1(text.encode()).hexdigest()[:16]
    out = cache / f"{path.stem}-{digest}.obj"
    if not out.exists():
        kept = []
        for line in lines:
            if line.startswith(("o ", "g ", "usemtl ", "mtllib ", "vt ")):
                continue
            if line.startswith("f "):
                line = "f " + " ".join(_without_texture(v) for v in line.split()[1:])
            kept.append(line)
        cache.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=cache, prefix=f".{out.name}.", suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.write("\n".join(kept) + "\n")
        os.replace(tmp, out)
    return out


def _without_texture(vertex: str) -> str:
    """An OBJ face vertex without its texture index: v/vt/vn -> v//vn, v/vt -> v."""
    v, _, rest = vertex.partition("/")
    normal = rest.partition("/")[2]
    return f"{v}//{normal}" if normal else v


def write_mjcf(urdf: Path, out: Path, package_dirs: list[Path] = ()) -> Path:
    """Write an MJCF with one body per URDF link (same names), its joints, limits and geoms.

    Visual geoms go in group 1 without contacts; collision geoms in group 3. Mimic joints
    become equality constraints. Multi-object OBJ meshes point at merged copies (see
    :func:`merged_obj`) kept in an ``obj`` folder beside ``out``. The file is written to a
    temporary name, then renamed.
    """
    package_dirs = [Path(p) for p in package_dirs]
    root = ET.parse(urdf).getroot()
    materials = {m.get("name"): m.find("color").get("rgba") for m in root.iter("material")
                 if m.find("color") is not None}
    links = {link.get("name"): link for link in root.findall("link")}
    children: dict[str, list[ET.Element]] = {}
    for j in root.findall("joint"):
        children.setdefault(j.find("parent").get("link"), []).append(j)
    child_links = {j.find("child").get("link") for j in root.findall("joint")}
    roots = [name for name in links if name not in child_links]
    if len(roots) != 1:
        raise EmbodimentError(f"{urdf}: expected one root link, found {roots}")

    mj = ET.Element("mujoco", model=root.get("name", "robot"))
    ET.SubElement(mj, "compiler", angle="radian", autolimits="true")
    asset = ET.SubElement(mj, "asset")
    meshes: dict[tuple[Path, str], str] = {}
    world = ET.SubElement(mj, "worldbody")
    equality = ET.Element("equality")

    def add_geoms(body: ET.Element, link: ET.Element) -> None:
        for kind, group in (("visual", "1"), ("collision", "3")):
            for i, el in enumerate(link.findall(kind)):
                geom = el.find("geometry")[0]
                origin = el.find("origin")
                attrs = {"name": f"{link.get('name')}_{kind}_{i}", "group": group,
                         "pos": _fmt(_floats(origin.get("xyz") if origin is not None else None, "0 0 0")),
                         "quat": _fmt(_rpy_to_quat(_floats(origin.get("rpy") if origin is not None else None, "0 0 0")))}
                if kind == "visual":
                    attrs.update(contype="0", conaffinity="0", density="0")
                    mat = el.find("material")
                    if mat is not None:
                        color = mat.find("color")
                        rgba = color.get("rgba") if color is not None else materials.get(mat.get("name"))
                        if rgba:
                            attrs["rgba"] = rgba
                else:
                    attrs["rgba"] = "0.8 0.3 0.3 0.4"
                if geom.tag == "box":
                    attrs.update(type="box", size=_fmt(v / 2 for v in _floats(geom.get("size"), "")))
                elif geom.tag == "cylinder":
                    attrs.update(type="cylinder", size=_fmt([float(geom.get("radius")), float(geom.get("length")) / 2]))
                elif geom.tag == "sphere":
                    attrs.update(type="sphere", size=geom.get("radius"))
                elif geom.tag == "mesh":
                    file = _mesh_file(geom.get("filename"), urdf, package_dirs)
                    if file.suffix.lower() == ".obj" and file.is_file():
                        file = merged_obj(file, Path(out).parent / "obj")
                    scale = geom.get("scale", "1 1 1")
                    key = (file, scale)
                    if key not in meshes:
                        meshes[key] = f"mesh{len(meshes)}_{file.stem}"
                        ET.SubElement(asset, "mesh", name=meshes[key], file=str(file), scale=scale)
                    attrs.update(type="mesh", mesh=meshes[key])
                else:
                    raise EmbodimentError(f"{urdf}: link {link.get('name')}: unsupported geometry {geom.tag}")
                ET.SubElement(body, "geom", attrs)

    def add_inertial(body: ET.Element, link: ET.Element, moving: bool) -> None:
        inertial = link.find("inertial")
        mass = float(inertial.find("mass").get("value")) if inertial is not None else 0.0
        if inertial is None or mass <= 0:
            if moving:  # MuJoCo rejects a massless moving body; the mass is irrelevant for rendering
                ET.SubElement(body, "inertial", pos="0 0 0", mass="0.001", diaginertia="1e-6 1e-6 1e-6")
            return
        origin = inertial.find("origin")
        el = inertial.find("inertia")
        ixx, iyy, izz, ixy, ixz, iyz = (float(el.get(k, "0")) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"))
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        # MJCF takes the inertia in the body frame when given in full: rotate it there
        R = _rpy_to_matrix(_floats(origin.get("rpy") if origin is not None else None, "0 0 0"))
        inertia = R @ inertia @ R.T
        ET.SubElement(body, "inertial", mass=f"{mass:.10g}",
                      pos=_fmt(_floats(origin.get("xyz") if origin is not None else None, "0 0 0")),
                      fullinertia=_fmt([*np.maximum(np.diag(inertia), 1e-8), inertia[0, 1],
                                        inertia[0, 2], inertia[1, 2]]))

    def add_body(parent: ET.Element, link_name: str, joint: ET.Element | None) -> None:
        attrs = {"name": link_name}
        moving = joint is not None and joint.get("type") != "fixed"
        if joint is not None:
            origin = joint.find("origin")
            attrs["pos"] = _fmt(_floats(origin.get("xyz") if origin is not None else None, "0 0 0"))
            attrs["quat"] = _fmt(_rpy_to_quat(_floats(origin.get("rpy") if origin is not None else None, "0 0 0")))
        body = ET.SubElement(parent, "body", attrs)
        add_inertial(body, links[link_name], moving)
        if moving:
            jtype = joint.get("type")
            if jtype not in ("revolute", "prismatic", "continuous"):
                raise EmbodimentError(f"{urdf}: joint {joint.get('name')}: unsupported type {jtype}")
            axis = joint.find("axis")
            jattrs = {"name": joint.get("name"), "type": "slide" if jtype == "prismatic" else "hinge",
                      "axis": axis.get("xyz") if axis is not None else "1 0 0"}
            limit = joint.find("limit")
            if jtype != "continuous" and limit is not None:
                jattrs["range"] = f"{float(limit.get('lower', '0')):.10g} {float(limit.get('upper', '0')):.10g}"
            ET.SubElement(body, "joint", jattrs)
            mimic = joint.find("mimic")
            if mimic is not None:
                ET.SubElement(equality, "joint", joint1=joint.get("name"), joint2=mimic.get("joint"),
                              polycoef=f"{float(mimic.get('offset', '0')):.10g} "
                                       f"{float(mimic.get('multiplier', '1')):.10g} 0 0 0")
        add_geoms(body, links[link_name])
        for child in children.get(link_name, []):
            add_body(body, child.find("child").get("link"), child)

    add_body(world, roots[0], None)
    if len(equality):
        mj.append(equality)
    ET.indent(mj)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(f"<!-- generated by anchordream.embodiment.write_mjcf from {urdf.name} -->\n")
        f.write(ET.tostring(mj, encoding="unicode"))
    os.replace(tmp, out)
    return out


#: bumped whenever write_mjcf's output changes, so that cached MJCF files are regenerated
MJCF_FORMAT = 3


@functools.cache
def _keyword_options(cls: type, method: str) -> tuple[str, ...]:
    """The keyword-only parameters of ``cls.method`` (signatures are slow to read: once)."""
    return tuple(p.name for p in inspect.signature(getattr(cls, method)).parameters.values()
                 if p.kind is inspect.Parameter.KEYWORD_ONLY)


def _cache_dir() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "anchordream" / "mjcf"


def _meshes_present(mjcf: Path) -> bool:
    """Whether a cached MJCF exists with every mesh file it names (merged copies can be
    cleared from the cache on their own)."""
    if not mjcf.exists():
        return False
    try:
        meshes = ET.parse(mjcf).getroot().iter("mesh")
        return all(Path(m.get("file", "")).is_file() for m in meshes)
    except ET.ParseError:
        return False


# -- the embodiment -----------------------------------------------------------------------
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
        self.gripper_links = _descendants(urdf_joints, [urdf_joints[g].child for g in self.gripper_joint_names])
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
            out = _cache_dir() / f"{self.name}-{digest}.xml"
            if not _meshes_present(out):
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

    def ik(self, T: Any, q_seed: Any = None, frame: str = "tcp", **options: Any) -> IKResult:
        """Joint values that put ``frame`` at pose ``T``; see :meth:`Kinematics.ik` for options."""
        q_seed = self.home if q_seed is None else self.check_configuration(q_seed)
        self.check_frame(frame)
        options = self._check_options("ik", options)
        return self.kinematics.ik(self._check_target(T), q_seed, frame, **options)

    def ik_trajectory(self, poses: Any, q_seed: Any = None, frame: str = "tcp", **options: Any) -> TrajectoryIKResult:
        """Joint trajectory (T, n) following the (T, 4, 4) ``poses`` without branch flips."""
        q_seed = self.home if q_seed is None else self.check_configuration(q_seed)
        self.check_frame(frame)
        poses = self._check_target(poses)
        if poses.ndim != 3:
            raise EmbodimentError(f"{self.name}: ik_trajectory takes (T, 4, 4) poses, got {poses.shape}")
        options = self._check_options("ik_trajectory", options)
        return self.kinematics.ik_trajectory(poses, q_seed, frame, **options)

    def reachable(self, T: Any, frame: str = "tcp", **options: Any) -> IKResult:
        """Whether ``T`` can be reached inside the limits (IK from home, canonical seeds, random restarts)."""
        self.check_frame(frame)
        options = self._check_options("ik", options)
        return self.kinematics.reachable(self._check_target(T), self.home, frame, **options)

    def collisions(self, q: Any, gripper_width: float = 0.0, table_height: float | None | str = "default"
                   ) -> list[tuple[str, str]]:
        """Link pairs in contact (``"table"`` for the table plane) at ``q``; empty if free."""
        q = self.check_configuration(q)
        fingers = self.finger_positions(gripper_width)
        height = self.descriptor.collision.table_height if table_height == "default" else table_height
        return self.kinematics.collisions(q, fingers, height)

    def in_collision(self, q: Any, gripper_width: float = 0.0, table_height: float | None | str = "default") -> bool:
        q = self.check_configuration(q)
        fingers = self.finger_positions(gripper_width)
        height = self.descriptor.collision.table_height if table_height == "default" else table_height
        return self.kinematics.in_collision(q, fingers, height)
