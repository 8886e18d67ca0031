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

    from matplotlib.collections import LineCollection

    fig, (ax, side) = plt.subplots(1, 2, figsize=(13, 6.5), dpi=110, width_ratios=[1, 1.2])
    colors = plt.get_cmap("tab10")
    index = {s.id: i for i, s in enumerate(seeds)}

    def views(traj):
        """(xy from above, (distance, z) from the side, key-state indices on the side, object key xy)."""
        xyz = tcp_path(embodiment, traj.joints)[:, :3, 3]
        along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xyz[:, :2], axis=0).T))])
        frames = [k.frame for k in traj.key_states if k.frame < len(xyz)]
        keys = [k.pose()[:2, 3] for k in traj.key_states if k.object_pose is not None]
        return xyz[:, :2], np.stack([along, xyz[:, 2]], axis=1), frames, np.reshape(keys, (-1, 2))

    # every expanded path in one collection per view, their key states in one scatter each:
    # a plot and a scatter per trajectory took 16 s for 500 of them
    top, sides, side_keys, top_keys, line_colors, side_key_colors, top_key_colors = [], [], [], [], [], [], []
    for traj in expanded:
        c = colors(index.get(traj.provenance.get("seed_id"), 0) % 10)
        xy, profile, frames, keys = views(traj)
        top.append(xy)
        sides.append(profile)
        line_colors.append(c)
        side_keys.append(profile[frames])
        side_key_colors += [c] * len(frames)
        top_keys.append(keys)
        top_key_colors += [c] * len(keys)
    if expanded:
        for axis, lines in ((ax, top), (side, sides)):
            axis.add_collection(LineCollection(lines, colors=line_colors, linewidths=0.6, alpha=0.35))
        side.scatter(*np.concatenate(side_keys).T, s=7, color=side_key_colors, alpha=0.35, marker="o")
        if top_key_colors:
            ax.scatter(*np.concatenate(top_keys).T, s=10, color=top_key_colors, alpha=0.7, marker="o")
    for i, seed in enumerate(seeds):
        xy, profile, frames, keys = views(seed)
        ax.plot(xy[:, 0], xy[:, 1], color="black", lw=1.6, alpha=0.9,
                label="seed demos" if i == 0 else None)
        side.plot(profile[:, 0], profile[:, 1], color="black", lw=1.6, alpha=0.9)
        side.scatter(*profile[frames].T, s=19, color="black", marker="x")
        if len(keys):
            ax.scatter(keys[:, 0], keys[:, 1], s=60, color="black", marker="x",
                       label="seed key states" if i == 0 else None)
    side.autoscale_view()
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
