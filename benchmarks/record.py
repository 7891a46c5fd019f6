"""Recording and replay, measured: how many messages a second the recorder keeps without loss
(against a raw zenoh-python subscriber on the same key in the same run), whether it disturbs the
reflex (level 0's sonar -> motor command, in alternating blocks with and without a recorder running),
how big a sim-minute of the explore robot is, and how fast a recording replays.

    python benchmarks/record.py [--seconds 3] [--frames 300]
"""

from __future__ import annotations

import argparse
import math
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import ROOT, bus_with_router, line, wait_tokens
from subsume import record, replay, wiring
from subsume.bus import keys
from subsume.bus.messages import Force, Header, Odometry, Sonar, encode

RATES = (5_000, 20_000, 40_000, 80_000)
FLOOD = keys.out("robot", "bench", "flood")


def wait_file(path: Path, recorder: subprocess.Popen[bytes], timeout: float = 15.0) -> None:
    """The recorder has started its file: it is subscribed (it opens the file after subscribing)."""
    deadline = time.monotonic() + timeout
    while not path.is_file():
        if recorder.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError("the recorder did not start")
        time.sleep(0.02)  # another process's file: no event to await
    time.sleep(0.5)  # its subscriber's declaration reaches the router and the publisher


def throughput(tmp: Path, seconds: float) -> list[tuple[int, int, int, int, float]]:
    """Per rate asked: sent, kept by the recorder, kept by raw zenoh, the rate achieved."""
    rows = []
    with bus_with_router("peer") as (kids, bus, _):
        for rate in RATES:
            out = tmp / f"flood-{rate}.mcap"
            rec = kids.subsume("record", "-o", str(out), "--keys", FLOOD)
            raw = subprocess.Popen(
                [sys.executable, str(ROOT / "benchmarks" / "raw_count.py"), FLOOD],
                env=kids.env,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
            try:
                wait_file(out, rec)
                wait_tokens(bus, "bench/counter/alive", 1)
                pub = bus.publisher(FLOOD)
                n = int(rate * seconds)
                t0 = time.perf_counter()
                for i in range(n):
                    pub.put(encode(Force(float(i), 0.0), Header("bench", i, time.time(), 1)))
                    ahead = (i + 1) / rate - (time.perf_counter() - t0)
                    if ahead > 0.002:
                        time.sleep(ahead)
                took = time.perf_counter() - t0
                time.sleep(1.0)  # let the last messages land (both subscribers alike)
            finally:
                rec.send_signal(signal.SIGINT)
                rec.wait(30)
                raw.send_signal(signal.SIGTERM)
                counted, _ = raw.communicate(timeout=10)
            rows.append((rate, n, record.read(out)[1]["messages"], int(counted.decode().strip() or 0), n / took))
            kids.procs.remove(rec)
    return rows


def reflex(frames: int, tmp: Path) -> dict[str, list[float]]:
    """The reflex to the motor wire (sonar -> FEELFORCE -> RUNAWAY -> mediator -> TURN's heading input),
    the wandering robot's levels 0-1 running, answering sonar frames at 20 Hz, in blocks of ``frames``
    alternately without and with a recorder of every key running."""
    lat: dict[str, list[float]] = {"without": [], "with": []}
    with bus_with_router("peer") as (kids, bus, _):
        modules = [m for m in wiring.load("wander").modules if m != wiring.ROBOT]
        for m in modules:
            kids.procs_("node", m, "--system", "wander", "--clock", "wall")
        kids.procs_("mediator", "--system", "wander", "--clock", "wall")  # AVOID suppresses turn.heading
        wait_tokens(bus, keys.alive("robot"), len(modules) + 1)
        time.sleep(1.0)  # warm-up: peer links form
        got: list[float] = []
        cv = threading.Condition()

        def on_turn(_k: str, _p: bytes) -> None:
            with cv:
                got.append(time.perf_counter())
                cv.notify_all()

        bus.subscribe(keys.mediated("robot", "turn", "heading"), on_turn)
        bus.put(keys.out("robot", "robot", "odometry"), encode(Odometry(0, 0, 0, 0, 0, 0), Header("robot", 0, 0.0, 1)))
        ranges = [3.0] * 12
        ranges[0] = ranges[11] = 0.2
        frame = Sonar(tuple(ranges), 6.0, math.radians(15))
        seq = 0
        for cycle in range(6):
            which = "with" if cycle % 2 else "without"
            rec = None
            if which == "with":
                out = tmp / f"reflex-{cycle}.mcap"
                rec = kids.subsume("record", "-o", str(out))
                wait_file(out, rec)
            for _ in range(frames):
                with cv:
                    got.clear()
                    t = time.perf_counter()
                    bus.put(keys.out("robot", "robot", "sonar"), encode(frame, Header("robot", seq, time.time(), 1)))
                    seq += 1
                    if cv.wait_for(lambda: bool(got), 0.025):
                        lat[which].append(got[0] - t)
                time.sleep(0.05)
            if rec is not None:
                rec.send_signal(signal.SIGINT)
                rec.wait(30)
                kids.procs.remove(rec)
    return lat


def sim_minute(tmp: Path) -> tuple[Path, float]:
    out = tmp / "explore.mcap"
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "subsume", "sim", "run", "--system", "explore", "--duration", "60", "--speed", "4",
         "--record", str(out), "--plot", "", "--report", str(tmp / "r.json")],
        check=True, capture_output=True, cwd=ROOT,
    )  # fmt: skip
    return out, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=3.0, help="of flooding per rate")
    ap.add_argument("--frames", type=int, default=300, help="reflex frames per block (3 blocks each way)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="subsume-bench-record-") as d:
        tmp = Path(d)
        print("recorder throughput: one key flooded at each rate; kept by the recorder and by raw zenoh")
        for rate, n, kept, raw, got in throughput(tmp, args.seconds):
            kept_by = f"recorder kept {kept:>7} ({kept / n:6.1%})  raw kept {raw:>7} ({raw / n:6.1%})"
            print(f"  {rate:>6}/s asked, {got:>8,.0f}/s sent  {n:>7}  {kept_by}  ratio {kept / max(raw, 1):.3f}")
        lat = reflex(args.frames, tmp)
        print(line("reflex to the motor wire, no recorder", lat["without"]))
        print(line("the same, a recorder of every key running", lat["with"], lat["without"]))
        path, _ = sim_minute(tmp)
        messages, s = record.read(path)
        size = path.stat().st_size
        print(f"explore, 60 sim-s at 4x: {size / 1e6:.2f} MB, {s['messages']} messages, {len(s['channels'])} keys")
        sysm = wiring.load("explore")
        for module in ("avoid", "turn", "feelforce"):
            t0 = time.perf_counter()
            replay.into(messages, sysm, module)
            dt = time.perf_counter() - t0
            print(f"  replay --into {module:<10} {dt:6.2f} s for 60 sim-s ({60 / dt:5.0f}x real time)")
        with bus_with_router("peer") as (_kids, bus, _):
            chosen = replay.select(messages)
            t0 = time.perf_counter()
            n = replay.republish(bus, chosen, speed=1e9)
            dt = time.perf_counter() - t0
            rate = f"{n / dt:,.0f}/s, {60 / dt:.0f}x real time"
            print(f"  replay onto the bus, unpaced: {n} messages in {dt:.2f} s ({rate})")


if __name__ == "__main__":
    main()
