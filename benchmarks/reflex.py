"""Reflex latency: from a sonar frame published by the robot to the motor command it causes arriving
back at the robot — FEELFORCE → RUNAWAY → mediator → TURN → robot, 5 hops — with the whole level-2
wandering system (14 module processes and the mediator) running on these 2 cores. Beside it, raw
Zenoh through 5 relay processes in the same run, interleaved frame by frame.

    python benchmarks/reflex.py [--frames 1000]

The benchmark plays the robot: it publishes sonar frames at 20 Hz with an obstacle 0.2 m ahead (so
RUNAWAY fires on every frame) and listens to TURN's motor output. As ``subsume up`` runs them, level 0's
modules and the mediator run at real-time priority (subsume.realtime); so do this process, as a motor
base's adapter would, and the five raw relays. ``--no-realtime`` runs everything at normal priority.

A frame is answered by the first motor command it causes: a turn, or a drive when the way out is
straight back (FORWARD reverses rather than turn round). A frame unanswered within 25 ms is counted
as such, not timed.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import RESULTS, Answers, bus_with_router, histogram, line, reflex_frames, wait_tokens
from subsume import realtime, wiring
from subsume.bus import keys
from subsume.bus.messages import Header, encode

SYSTEM = "explore"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=1000, help="frames timed (p99 needs many)")
    ap.add_argument(
        "--realtime", action=argparse.BooleanOptionalAction, default=True, help="level 0 at SCHED_FIFO, as deployed"
    )
    args = ap.parse_args()
    if not args.realtime:
        os.environ[realtime.ENV] = "off"  # for this process and every child
    sched = realtime.enter("reflex bench (the robot)") or "normal"  # before its bus session opens
    system = wiring.load(SYSTEM)
    modules = [m for m in system.modules if m != wiring.ROBOT]
    with bus_with_router("peer") as (kids, bus, _):
        kids.procs_("mediator", "--system", SYSTEM, "--clock", "wall")
        for m in modules:
            kids.procs_("node", m, "--system", SYSTEM, "--clock", "wall")
        raw = [f"bench/raw/{i}" for i in range(6)]
        for i in range(5):
            relay = [sys.executable, str(Path(__file__).parent / "raw_relay.py"), raw[i], raw[i + 1]]
            kids.start(relay, env={"RAW_RELAY_REALTIME": "1"})
        wait_tokens(bus, keys.alive("robot"), len(modules) + 1)
        time.sleep(1.0)  # warm-up: peer links form

        a = Answers(["reflex", "raw"])
        for motors in system.routes(wiring.ROBOT).values():  # a turn or a drive, whichever comes first
            bus.subscribe(motors, lambda _k, _p: a.arrived("reflex"))
        bus.subscribe(raw[-1], lambda _k, _p: a.arrived("raw"))
        odometry, frame = reflex_frames()
        bus.put(keys.out("robot", "robot", "odometry"), encode(odometry, Header("robot", 0, 0.0, 1)))
        t_next = time.perf_counter()
        for k in range(args.frames + 40):
            payload = encode(frame, Header("robot", k, time.time(), 1))
            a.send("reflex", bus.put, keys.out("robot", "robot", "sonar"), payload)
            time.sleep(0.025)  # half a frame later, the raw chain gets the same payload
            a.expire("reflex")
            a.send("raw", bus.put, raw[0], payload)
            t_next += 0.05
            time.sleep(max(0.0, t_next - time.perf_counter()))
            a.expire("raw")
            if k == 39:
                a.clear()  # the first 2 s are warm-up
    lat = a.lat
    print(f"priority of level 0, the mediator, the robot and the raw relays: {sched}")
    print(line(f"raw zenoh, 5 hops, 20 Hz, beside {len(modules) + 1} processes", lat["raw"]))
    print(line("reflex: sonar -> motor command, 5 hops", lat["reflex"], lat["raw"]))
    print(f"frames answered: reflex {len(lat['reflex'])}/{args.frames}, raw {len(lat['raw'])}/{args.frames}")
    histogram(
        RESULTS / "reflex.png",
        {"reflex": lat["reflex"], "raw zenoh": lat["raw"]},
        "sonar frame to motor command, 20 Hz",
    )
    print(f"plot: {RESULTS / 'reflex.png'}")


if __name__ == "__main__":
    main()
