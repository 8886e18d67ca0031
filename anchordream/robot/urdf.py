"""The parts of a URDF the core needs, read with the standard library (no pinocchio)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from ..errors import EmbodimentError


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
    # the robot's own joints only: a <transmission> names joints too, with no parent or child
    for j in root.findall("joint"):
        limit = j.find("limit")
        get = (lambda k, d: float(limit.get(k, d))) if limit is not None else (lambda k, d: d)
        joints[j.get("name")] = UrdfJoint(
            name=j.get("name"), type=j.get("type"), parent=j.find("parent").get("link"),
            child=j.find("child").get("link"), lower=get("lower", -math.inf),
            upper=get("upper", math.inf), velocity=get("velocity", math.inf))
    return joints


def descendants(joints: dict[str, UrdfJoint], links: list[str]) -> list[str]:
    out, todo = [], list(links)
    while todo:
        link = todo.pop(0)
        out.append(link)
        todo += [j.child for j in joints.values() if j.parent == link]
    return out


def read_urdf_links(urdf: Path) -> list[str]:
    return [link.get("name") for link in ET.parse(urdf).getroot().findall("link")]



def mesh_file(filename: str, urdf: Path, package_dirs: list[Path]) -> Path:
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
