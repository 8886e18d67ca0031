"""The expansion's picture: seed and expanded TCP paths seen from above, with key states, and
from the side: TCP height against the horizontal distance it has travelled, where a held
object dragged along the table shows as a run along the bottom."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import atomic
from ..trajectory import Trajectory
from .poses import tcp_path


def plot_paths(seeds: list[Trajectory], expanded: list[Trajectory], embodiment, path: Path,
               title: str = "") -> Path:
    """Write a PNG: left, from above (x forward, y left, metres in the robot base frame);
    right, height against horizontal distance travelled, key states marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, side) = plt.subplots(1, 2, figsize=(13, 6.5), dpi=110, width_ratios=[1, 1.2])
    colors = plt.get_cmap("tab10")
    index = {s.id: i for i, s in enumerate(seeds)}

    def profile(traj, **style):
        xyz = tcp_path(embodiment, traj.joints)[:, :3, 3]
        along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xyz[:, :2], axis=0).T))])
        side.plot(along, xyz[:, 2], **style)
        frames = [k.frame for k in traj.key_states if k.frame < len(xyz)]
        side.scatter(along[frames], xyz[frames, 2], s=style.get("lw", 1) * 12, color=style["color"],
                     marker="x" if style.get("lw", 1) > 1 else "o", alpha=style.get("alpha", 1))
        return xyz

    for traj in expanded:
        c = colors(index.get(traj.provenance.get("seed_id"), 0) % 10)
        xy = profile(traj, color=c, lw=0.6, alpha=0.35)[:, :2]
        ax.plot(xy[:, 0], xy[:, 1], color=c, lw=0.6, alpha=0.35)
        keys = np.array([k.pose()[:2, 3] for k in traj.key_states if k.object_pose is not None])
        if len(keys):
            ax.scatter(keys[:, 0], keys[:, 1], s=10, color=c, alpha=0.7, marker="o")
    for i, seed in enumerate(seeds):
        xy = profile(seed, color="black", lw=1.6, alpha=0.9)[:, :2]
        ax.plot(xy[:, 0], xy[:, 1], color="black", lw=1.6, alpha=0.9,
                label="seed demos" if i == 0 else None)
        keys = np.array([k.pose()[:2, 3] for k in seed.key_states if k.object_pose is not None])
        if len(keys):
            ax.scatter(keys[:, 0], keys[:, 1], s=60, color="black", marker="x",
                       label="seed key states" if i == 0 else None)
    ax.scatter([], [], s=10, color="grey", label="expanded key states")
    ax.plot([], [], color="grey", lw=0.6, label="expanded paths")
    ax.scatter([0], [0], s=80, marker="s", color="dimgrey", label="robot base")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("TCP paths from above")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    side.set_xlabel("horizontal distance travelled (m)")
    side.set_ylabel("TCP height z (m)")
    side.set_title("from the side: a held object dragged shows as travel near the bottom")
    side.grid(alpha=0.3)
    fig.suptitle(title or "seed and expanded TCP paths")
    fig.tight_layout()
    with atomic.replacing(path, suffix=".png") as tmp:
        fig.savefig(tmp)
    plt.close(fig)
    return Path(path)
