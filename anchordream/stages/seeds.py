"""The seed demonstrations, read once the same way for expansion, rendering and training.

The manifest's ``dataset_reader`` reads ``seed.path`` (only ``seed.episodes`` when given).
Every seed is then labelled with the run's embodiment (a reader knows the dataset, not which
robot model the user renders it with), given its task text (the dataset's own, else
``seed.task``, else ``task``) and cleaned (:mod:`.cleaning`: repeated frames, outliers,
readings a hair past a limit); a seed that cannot be cleaned is left out with its reason.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import AnchorDreamError
from ..plugins import get_manager
from ..trajectory import Trajectory
from .cleaning import CleaningReport, clean_seeds


def seed_reader(run) -> Any:
    """The manifest's reader; one that takes ``recording`` / ``max_opening`` parameters gets the
    embodiment descriptor's ``recording:`` and gripper opening as defaults the manifest overrides."""
    m = run.manifest
    component = get_manager().get("dataset_reader", m.seed.reader)
    fields = getattr(component.params_model(), "model_fields", {})
    descriptor = getattr(run.embodiment, "descriptor", None)
    params = dict(m.seed.params)
    if "recording" in fields and getattr(descriptor, "recording", None) is not None:
        params.setdefault("recording", descriptor.recording.model_dump())
    if "max_opening" in fields and getattr(descriptor, "gripper", None) is not None:
        params.setdefault("max_opening", descriptor.gripper.max_opening)
    return component.create(**params)


def read_seeds(run) -> list[Trajectory]:
    """The seed trajectories of ``run``, checked against its embodiment and cleaned."""
    return read_seeds_report(run)[0]


def read_seeds_report(run) -> tuple[list[Trajectory], CleaningReport]:
    """The seeds as :func:`read_seeds` gives them, and what cleaning did (which seeds it kept,
    in read order, and why it left any out). Every seed left out: a one-line error."""
    m = run.manifest
    episodes = m.seed.episodes
    seeds = list(seed_reader(run).read(m.seed.path, episodes))
    if episodes is not None and len(seeds) < len(set(episodes)):
        raise AnchorDreamError(f"seed.episodes {episodes}: only {len(seeds)} of them are in {m.seed.path}; "
                               "list episodes the dataset has (numbered from 0)")
    if not seeds:
        raise AnchorDreamError(f"the seed dataset {m.seed.path} has no episodes")
    short = [t.id for t in seeds if len(t) < 2]
    if short:
        raise AnchorDreamError(f"seed demo(s) {', '.join(short)} have fewer than 2 frames; leave them "
                               "out with seed.episodes")
    robot = run.embodiment
    wrong = [t for t in seeds if t.joints.shape[1] != robot.dof]
    if wrong:
        raise AnchorDreamError(
            f"seed demo {wrong[0].id} has {wrong[0].joints.shape[1]} joint values per frame but "
            f"{robot.name} has {robot.dof} ({', '.join(robot.joint_names)}); map the arm joints in "
            "seed.params.joints")
    task = m.seed.task or m.task or ""
    seeds = [t.replace(embodiment=robot.name, task=t.task or task) for t in seeds]
    kept, report = clean_seeds(seeds, robot, m.seed.cleaning)
    if not kept:
        reasons = "; ".join(f"{s.id}: {s.rejected}" for s in report.seeds[:3])
        more = f" (and {len(seeds) - 3} more)" if len(seeds) > 3 else ""
        raise AnchorDreamError(f"every seed demo was rejected on read: {reasons}{more}")
    return kept, report


def seed_episode_numbers(run, cleaning: CleaningReport) -> list[int]:
    """The dataset's own episode number of each seed cleaning kept (the reader numbers from 0
    in read order; ``seed.episodes`` picks which)."""
    order = list(run.manifest.seed.episodes) if run.manifest.seed.episodes is not None else None
    return [order[i] if order is not None else i for i in cleaning.kept]


def read_seed_videos(run, cameras: list[str]) -> list[dict[str, np.ndarray]]:
    """Per seed (in :func:`read_seeds`' order), ``{camera: (T, H, W, 3) uint8}`` real frames."""
    m = run.manifest
    reader = seed_reader(run)
    if not hasattr(reader, "read_videos"):
        raise AnchorDreamError(f"dataset_reader {m.seed.reader!r} cannot read videos; training needs the "
                               "seed demos' real camera videos (the lerobot reader reads them)")
    return reader.read_videos(m.seed.path, m.seed.episodes, cameras=cameras)
