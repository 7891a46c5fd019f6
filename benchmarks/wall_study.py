"""How far the wall-hugging robot settles from a straight wall, and how that depends on WALL's
strength and the distance it bends in towards (Brooks 1986: the normal components of the repulsive
and attractive vectors cancel at the right distance). Lock-step runs in the `longwall` world; the
distance is the robot surface's distance to the wall over the last 40 of 60 sim seconds.

    python benchmarks/wall_study.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import RESULTS
from subsume import wiring
from subsume.hardware.simbase import sim_base
from subsume.lockstep import Lockstep
from subsume.sim import world

STRENGTHS = (0.6, 1.0, 1.5, 2.0, 3.0)
DISTANCES = (0.2, 0.3, 0.4, 0.6, 0.8)


def settle(strength: float, distance: float, seed: int = 0, seconds: float = 60.0) -> tuple[float, float]:
    s = wiring.load("wall")
    s.modules["wall"].params.update(strength=strength, distance=distance)
    L = Lockstep(s, sim_base(world.load("longwall"), seed=seed))
    L.run(seconds)
    tr = L.base.sim.track
    t = np.asarray(tr.t)
    d = np.asarray(tr.y)[t > seconds - 40.0] - L.base.sim.spec.radius
    return float(d.mean()), float(d.std())


def main() -> None:
    rows = {a: [settle(k, a) for k in STRENGTHS] for a in DISTANCES}
    print("distance from the wall [m], mean ± std over the last 40 s; rows: WALL's distance, columns: strength")
    print("dist.  " + "".join(f"{k:>14}" for k in STRENGTHS))
    for a, vals in rows.items():
        print(f"{a:5.2f}  " + "".join(f"{m:8.2f} ±{s:4.2f}" for m, s in vals))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6))
    for a, vals in rows.items():
        ax.errorbar(
            STRENGTHS, [m for m, _ in vals], yerr=[s for _, s in vals], marker="o", capsize=3, label=f"{a:.1f} m"
        )
    ax.set_xlabel("WALL strength")
    ax.set_ylabel("distance to the wall [m]")
    ax.set_title("where the wall-hugging robot settles", fontsize=10)
    ax.legend(title="WALL's distance", fontsize=8)
    fig.tight_layout()
    RESULTS.mkdir(parents=True, exist_ok=True)
    fig.savefig(RESULTS / "wall_study.png", dpi=100)
    print(f"plot: {RESULTS / 'wall_study.png'}")


if __name__ == "__main__":
    main()
