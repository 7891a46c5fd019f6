"""Both robots in floor plans unlike the generator's (its plans are axis-aligned rectangles whose
movers never stop, none in a corridor under 2.2 m): slanted walls, hexagonal rooms, a zigzag
corridor, a big hall, a dead end, a corridor of the generator's narrowest width entered straight
from a room; a loop corridor with a person walking it, a T of corridors with a cart shuttling in
its stem, a hall of pillars crossed on its diagonals, an octagon with doors in its slanted walls; a
furnished flat (and the same with the generator's narrowest hall and doors), a cafe of tables and
chairs on thin legs, a shop's aisles with a cart.
Lock-step, three seeds, 10 sim-minutes each; prints the README's table and writes a contact sheet of
each world's seed-1 runs.

    python benchmarks/probes.py [--seeds 3] [--duration 600] [--jobs 2] [-o docs/probes.png]
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from subsume import robustness  # noqa: E402

WORLDS = (
    *("slanted", "hexagons", "zigzag", "big-hall", "dead-end", "narrow-mouth"),
    *("ring", "tee", "pillars", "octagon"),
    *("flat", "flat-narrow", "cafe", "aisles"),
)
SYSTEMS = ("doors", "explore")


def one(args: tuple[str, str, int, float]) -> dict[str, Any]:
    name, system, seed, duration = args
    row = robustness.run_job(robustness.Job(system, name, "probe", seed, duration))
    if "error" in row:
        raise RuntimeError(f"{row['key']}: {row['error']}")
    return row


def cell(rows: list[dict[str, Any]]) -> str:
    rooms = rows[0]["rooms_in_world"]
    every = sum(len(r["rooms_visited"]) == rooms for r in rows)
    two = sum(len(r["rooms_visited"]) >= 2 for r in rows)
    kinds: dict[str, int] = {}
    for r in rows:
        for k, v in robustness.kinds_of(r).items():
            kinds[k] = kinds.get(k, 0) + v
    hits = ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in kinds.items() if v) or "no collision"
    stall = max(r["longest_stall_s"] for r in rows)
    return f"all {rooms} rooms in {every}/{len(rows)}, >= 2 in {two}/{len(rows)}; {hits}; longest stall {stall:.0f} s"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("-o", "--out", default=str(ROOT / "docs" / "probes.png"))
    args = ap.parse_args()
    jobs = [(w, s, seed, args.duration) for w in WORLDS for s in SYSTEMS for seed in range(1, args.seeds + 1)]
    rows: list[dict[str, Any]] = []
    with ProcessPoolExecutor(args.jobs) as pool:
        for i, row in enumerate(pool.map(one, jobs), 1):
            rows.append(row)
            print(f"\r{i}/{len(jobs)} runs", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    print("| world | " + " | ".join(f"`{s}`" for s in SYSTEMS) + " |")
    print("| --- | " + " | ".join("---" for _ in SYSTEMS) + " |")
    for w in WORLDS:
        mine = [r for r in rows if Path(r["world"]).stem == w]
        print(f"| `{w}` | " + " | ".join(cell([r for r in mine if r["system"] == s]) for s in SYSTEMS) + " |")
    robustness.contact_sheet([r for r in rows if r["seed"] == 1], Path(args.out), cols=4)
    print(f"contact sheet: {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
