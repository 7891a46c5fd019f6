"""Simulator benchmark: sim steps per second with the 12-sonar ring at 20 Hz and a 100 Hz physics
step, as a multiple of real time — the simulator alone, and inside the adapter process publishing on
the bus at full speed. The baseline is pymunk stepping the same world with no sonar, in the same run.

    python benchmarks/sim.py [--seconds 120]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import bus_with_router, wait_tokens
from subsume.bus import keys
from subsume.sim import world
from subsume.sim.simulator import Simulator


def alone(w: world.World, seconds: float, sonar: bool) -> float:
    sim = Simulator(w)
    sim.command(0.3, 0.4)
    steps = int(seconds / sim.dt)
    t0 = time.perf_counter()
    for i in range(steps):
        sim.step()
        if sonar and i % 5 == 4:
            sim.read()
    return seconds / (time.perf_counter() - t0)


def in_adapter(name: str, seconds: float) -> float:
    with tempfile.TemporaryDirectory() as d, bus_with_router("peer") as (kids, bus, _):
        track = Path(d) / "track.json"
        p = kids.procs_(
            "adapter",
            "--system",
            "level0",
            "--world",
            name,
            "--speed",
            "5000",
            "--duration",
            str(seconds),
            "--track",
            str(track),
            "--no-noise",
        )
        wait_tokens(bus, keys.alive("robot"), 1)
        p.wait(600)
        data = json.loads(track.read_text())
        return float(data["sim_time"]) / float(data["wall_time"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=120.0)
    args = ap.parse_args()
    for name in ("suite", "office", "jump"):
        w = world.load(name)
        base = alone(w, args.seconds, sonar=False)
        with_sonar = alone(w, args.seconds, sonar=True)
        print(
            f"{name:<8} pymunk alone {base:7.0f}x real time; with 12 sonars at 20 Hz {with_sonar:6.0f}x "
            f"({with_sonar / base:.2f} of pymunk alone)"
        )
    rt = in_adapter("suite", args.seconds)
    print(
        f"suite    in the adapter process, publishing sonar/odometry/encoders/bump/clock at 20 Hz: {rt:6.0f}x real time"
    )


if __name__ == "__main__":
    main()
