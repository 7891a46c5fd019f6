"""Top-down plots of a run in the style of the paper's Figure 9: walls, the robot's path, its start."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from .world import World


def draw(ax: Any, world: World, track: dict[str, Any], title: str = "") -> None:
    for a, b in world.walls:
        ax.plot([a[0], b[0]], [a[1], b[1]], color="black", lw=2.2, solid_capstyle="butt")
    for box in world.boxes:
        c = box.corners()
        ax.fill([p[0] for p in c], [p[1] for p in c], color="0.55")
    for m in world.movers:
        ax.plot([p[0] for p in m.path], [p[1] for p in m.path], color="tab:orange", lw=1, ls=":")
    for room in world.rooms:
        xs = [p[0] for p in room.polygon]
        ys = [p[1] for p in room.polygon]
        ax.text(sum(xs) / len(xs), sum(ys) / len(ys), room.name, color="0.6", ha="center", va="center", fontsize=9)
    xs, ys = track.get("x", []), track.get("y", [])
    if xs:
        ax.plot(xs, ys, color="tab:blue", lw=0.9)
        ax.plot(xs[0], ys[0], marker="o", ms=8, mfc="white", mec="tab:blue", mew=2)
        ax.plot(xs[-1], ys[-1], marker="s", ms=5, color="tab:blue")
    for event in track.get("collision_events", []):
        ax.plot(event[1], event[2], marker="x", color="red", ms=9, mew=2)
    x0, y0, x1, y1 = world.bounds()
    ax.set_xlim(x0 - 0.5, x1 + 0.5)
    ax.set_ylim(y0 - 0.5, y1 + 0.5)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    if title:
        ax.set_title(title, fontsize=10)


def save(path: str, panels: Sequence[tuple[World, dict[str, Any], str]], suptitle: str = "") -> None:
    """Write one or more runs side by side to a PNG (or any format matplotlib knows)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(panels)
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 5.2), squeeze=False)
    for ax, (world, track, title) in zip(axes[0], panels, strict=True):
        draw(ax, world, track, title)
    if suptitle:
        fig.suptitle(suptitle)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
