"""Top-down plots of a run in the style of the paper's Figure 9: walls, the robot's path, its start."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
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


def hits_path(plot: str) -> str:
    """Where ``save_hits`` draws beside a run's plot: run.png -> run-hits.png."""
    p = Path(plot)
    return str(p.with_name(f"{p.stem}-hits{p.suffix or '.png'}"))


def save_hits(path: str, runs: Sequence[tuple[World, dict[str, Any]]]) -> int:
    """For each hit on a robot not getting away in ``runs`` (world, full track; at most four hits), a
    close-up of the ways out there were, as the report counts them (``score.ways_out``): the plans
    that kept clear in green, some that did not in grey, the movers over those seconds in orange and
    the robot's own path in blue. Returns how many hits were drawn (0: nothing written)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .score import ESCAPE_AFTER as after
    from .score import ESCAPE_LEAD as lead
    from .score import hits_not_fleeing, ways_out

    hits = [(world, track, t) for world, track in runs for t in hits_not_fleeing(track)][:4]
    found = [(world, track, t, esc) for world, track, t in hits if (esc := ways_out(world, track, t, paths=True))]
    if not found:
        return 0
    fig, axes = plt.subplots(1, len(found), figsize=(4.6 * len(found), 4.8), squeeze=False)
    for ax, (world, track, t, esc) in zip(axes[0], found, strict=True):
        ts = np.asarray(track["t"])
        k0, k1 = np.searchsorted(ts, t - 2 * lead), np.searchsorted(ts, t)
        draw(ax, world, {})
        if esc.paths is None:
            continue
        xs, ys = esc.paths
        shut = np.flatnonzero(~esc.clear)[:: max(1, int((~esc.clear).sum()) // 150)]
        ax.plot(xs[:, shut], ys[:, shut], color="0.75", lw=0.4)
        ways = np.flatnonzero(esc.clear)[:: max(1, esc.ways_out // 300)]
        ax.plot(xs[:, ways], ys[:, ways], color="tab:green", lw=0.6)
        for m in world.movers:
            seen = [m.position(u) for u in np.arange(t - lead, t + after, 0.05)]
            ax.plot([p[0] for p in seen], [p[1] for p in seen], color="tab:orange", lw=2)
            c = m.corners(t)
            ax.fill([p[0] for p in c], [p[1] for p in c], color="tab:orange", alpha=0.6)
        ax.plot(track["x"][k0 : k1 + 1], track["y"][k0 : k1 + 1], color="tab:blue", lw=2)
        ax.plot(track["x"][k1], track["y"][k1], marker="x", color="red", ms=10, mew=2)
        ax.set_xlim(xs[0, 0] - 1.6, xs[0, 0] + 1.6)
        ax.set_ylim(ys[0, 0] - 1.6, ys[0, 0] + 1.6)
        ax.set_title(f"{world.name}, {t:.1f} s\n{esc.ways_out} of {esc.plans} ways out {lead:g} s before", fontsize=10)
    fig.suptitle("hits on a robot not getting away (green: the plans of the base that kept clear)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return len(found)
