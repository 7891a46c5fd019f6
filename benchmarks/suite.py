"""The paper's Figure 9, reproduced with every module its own process: both robots, levels 0-1 and
0-2, in the suite of rooms; writes docs/suite-wandering.png and docs/suite-wall-hugging.png and prints
the README's table.

    python benchmarks/suite.py [--speed 8] [--seed 1]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from subsume.sim import plot, world  # noqa: E402

RUNS = {"suite-wandering": [("wander", 600), ("explore", 600)], "suite-wall-hugging": [("wall", 1200), ("doors", 1200)]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--speed", type=float, default=8.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=str(ROOT / "docs"))
    args = ap.parse_args()
    suite = world.load("suite")
    print(
        "| system | sim s | rooms visited | door passages | coverage of floor | path m | min clearance m | collisions |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for picture, runs in RUNS.items():
        panels = []
        for system, duration in runs:
            with tempfile.TemporaryDirectory() as d:
                rep_path, track_path = Path(d) / "r.json", Path(d) / "t.json"
                cmd = [sys.executable, "-m", "subsume", "sim", "run", "--system", system, "--world", "suite"]
                cmd += ["--duration", str(duration), "--speed", str(args.speed), "--seed", str(args.seed)]
                cmd += ["--report", str(rep_path), "--track", str(track_path), "--plot", ""]
                subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
                rep, track = json.loads(rep_path.read_text()), json.loads(track_path.read_text())
            rooms = rep["rooms_visited"]
            print(
                f"| `{system}` | {duration} | {', '.join(rooms)} ({len(rooms)}) | {rep['door_passages']} | "
                f"{100 * rep['coverage']:.0f} % | {rep['path_length_m']:.0f} | {rep['min_clearance_m']:.2f} | "
                f"{rep['collisions']} |",
                flush=True,
            )
            panels.append((suite, track, f"{system}, {duration} s, seed {args.seed}"))
        plot.save(str(Path(args.out) / f"{picture}.png"), panels)


if __name__ == "__main__":
    main()
