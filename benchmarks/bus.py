"""Bus benchmark: one message through a chain of 5 module processes, against raw Zenoh over the same
5 hops in the same run; idle RSS per module process; time for 16 module processes to come up.

    python benchmarks/bus.py [--mode peer|client|both] [--rate 200] [--n 1000] [--breakdown]

Blocks of subsume and raw messages alternate, so both see the same machine load.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import RESULTS, bus_with_router, histogram, line, rss_mb, wait_tokens
from subsume.bus import keys
from subsume.bus.messages import Header, Sonar, decode, encode

HOPS = 5


def chain_system(n: int, folder: Path) -> Path:
    lines = ['layer = "chain"']
    for i in range(1, n + 1):
        lines += [f"[modules.r{i}]", 'node = "benchmarks.relay:Relay"']
    src = "robot.sonar"
    for i in range(1, n + 1):
        lines += ["[[wire]]", f'from = "{src}"', f'to = "r{i}.sonar"']
        src = f"r{i}.sonar"
    p = folder / "chain.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


class Probe:
    """Sends numbered messages into a chain and times their arrival at its end."""

    counter = 0  # ids (and sequence numbers) never repeat within a run

    def __init__(self, bus: object, first: str, last: str) -> None:
        self.bus, self.first = bus, first
        self.sent: dict[int, float] = {}
        self.lat: list[float] = []
        self.ev = threading.Event()
        self.want = -1
        bus.subscribe(last, self.on)  # type: ignore[attr-defined]

    def on(self, _k: str, payload: bytes) -> None:
        t = time.perf_counter()
        _, m = decode(payload)
        r = m.ranges  # type: ignore[attr-defined]
        i = int(r[0]) + 97 * int(r[1]) + 9409 * int(r[2])
        t0 = self.sent.pop(i, None)
        if t0 is not None:
            self.lat.append(t - t0)
        if i == self.want:
            self.ev.set()

    def send(self, i: int) -> None:
        ident = (float(i % 97), float(i // 97 % 97), float(i // 9409))  # a sonar range is at most 100
        payload = encode(Sonar((*ident, *([1.5] * 9)), 6.0, 0.26), Header("robot", i, 0.0, 1))
        self.sent[i] = time.perf_counter()
        self.bus.put(self.first, payload)  # type: ignore[attr-defined]


def run_blocks(probes: dict[str, Probe], n: int, rate: float, block: int = 50) -> None:
    period = 1.0 / rate
    sent = 0
    while sent < n:
        for p in probes.values():
            for _ in range(block):
                t = time.perf_counter()
                p.send(Probe.counter)
                Probe.counter += 1
                sent += 1
                while time.perf_counter() - t < period:
                    time.sleep(period / 4)  # pacing the sender at the benchmark rate
    time.sleep(0.2)  # let the tail of the last block arrive (a measurement window, not a sync)


def measure(mode: str, rate: float, n: int, tmp: Path, breakdown: bool = False) -> dict[str, list[float]]:
    """Latencies of the subsume chain and the raw chain; with ``breakdown`` also raw relays that only decode
    and encode with subsume's codec, and raw relays that do a module's whole per-message work."""
    with bus_with_router(mode) as (kids, bus, _ep):
        system = chain_system(HOPS, tmp)
        for i in range(1, HOPS + 1):
            kids.procs_("node", f"r{i}", "--system", str(system), "--clock", "wall")
        probes = {"subsume": Probe(bus, keys.out("robot", "robot", "sonar"), keys.out("robot", f"r{HOPS}", "sonar"))}
        for name in ("raw", "codec", "work") if breakdown else ("raw",):
            chain = [f"bench/{name}/{i}" for i in range(HOPS + 1)]
            kids.env["RAW_RELAY_CODEC"] = "1" if name == "codec" else ""
            kids.env["RAW_RELAY_WORK"] = "1" if name == "work" else ""
            for i in range(HOPS):
                kids.start([sys.executable, str(Path(__file__).parent / "raw_relay.py"), chain[i], chain[i + 1]])
            probes[name] = Probe(bus, chain[0], chain[-1])
        kids.env["RAW_RELAY_CODEC"] = kids.env["RAW_RELAY_WORK"] = ""
        wait_tokens(bus, keys.alive("robot"), HOPS)
        time.sleep(1.0)  # let gossip finish forming the peer links before timing (warm-up)
        run_blocks(probes, 100, rate)
        for p in probes.values():
            p.lat.clear()
        run_blocks(probes, n, rate)
        return {name: p.lat for name, p in probes.items()}


def startup(mode: str, tmp: Path) -> tuple[float, list[float]]:
    """Time from spawning 16 module processes to all 16 liveliness tokens seen, and their idle RSS."""
    with bus_with_router(mode) as (kids, bus, _ep):
        system = chain_system(16, tmp)
        t0 = time.monotonic()
        ps = [kids.procs_("node", f"r{i}", "--system", str(system), "--clock", "wall") for i in range(1, 17)]
        wait_tokens(bus, keys.alive("robot"), 16, 30)
        up = time.monotonic() - t0
        time.sleep(2.0)  # idle for a while before reading memory
        return up, [rss_mb(p.pid) for p in ps]


def failure_detection(mode: str, tmp: Path, trials: int = 5) -> tuple[list[float], list[float]]:
    """Seconds from SIGKILL to the liveliness token's withdrawal, and from SIGSTOP to the last
    heartbeat being older than the stale threshold (what `subsume ps` shows as STALE)."""
    import os
    import signal

    from subsume.bus.process import STALE_AFTER

    killed, frozen = [], []
    with bus_with_router(mode) as (kids, bus, _ep):
        system = chain_system(1, tmp)
        for _ in range(trials):
            for how in ("kill", "stop"):
                p = kids.procs_("node", "r1", "--system", str(system), "--clock", "wall")
                wait_tokens(bus, keys.alive("robot", "r1"), 1)
                gone = threading.Event()
                beats: list[float] = []
                sub_a = bus.watch_alive(
                    keys.alive("robot", "r1"), lambda _k, a, gone=gone: None if a else gone.set(), history=False
                )  # type: ignore[attr-defined]
                sub_s = bus.subscribe(
                    keys.status("robot", "r1"), lambda _k, _p, beats=beats: beats.append(time.monotonic())
                )  # type: ignore[attr-defined]
                time.sleep(0.5)  # a few heartbeats first
                t0 = time.monotonic()
                os.kill(p.pid, signal.SIGKILL if how == "kill" else signal.SIGSTOP)
                if how == "kill":
                    gone.wait(5)
                    killed.append(time.monotonic() - t0)
                else:
                    time.sleep(STALE_AFTER + 0.5)  # watch the silence for longer than the threshold
                    last = max(b for b in beats if b <= t0 + 0.3)
                    frozen.append(last + STALE_AFTER - t0)
                    os.kill(p.pid, signal.SIGKILL)
                sub_a.undeclare()
                sub_s.undeclare()
                p.wait()
    return killed, frozen


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", default="both", choices=["peer", "client", "both"])
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--n", type=int, default=3000, help="messages per chain at --rate (p99 needs thousands)")
    ap.add_argument("--breakdown", action="store_true", help="also raw relays doing a module's per-message work")
    args = ap.parse_args()
    modes = ["peer", "client"] if args.mode == "both" else [args.mode]
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        series = {}
        for mode in modes:
            for rate in (args.rate, 20.0):
                n = args.n if rate == args.rate else max(100, args.n // 5)
                lat = measure(mode, rate, n, tmp, args.breakdown)
                s, r = lat["subsume"], lat["raw"]
                print(line(f"raw zenoh, {HOPS} hops, {mode}, {rate:g} Hz", r))
                print(line(f"subsume, {HOPS} module processes, {mode}, {rate:g} Hz", s, r))
                if "work" in lat:
                    print(line("  raw relays that decode and encode", lat["codec"], r))
                    print(line("  raw relays doing a module's work, no process", lat["work"], r))
                if rate == args.rate:
                    series[f"subsume {mode}"] = s
                    series[f"raw {mode}"] = r
        killed, frozen = failure_detection(modes[0], tmp)
        print(line("SIGKILLed module gone from liveliness", killed))
        print(line("SIGSTOPped module shown stale (no heartbeat)", frozen))
        up, rss = startup(modes[0], tmp)
        print(f"16 module processes alive (liveliness seen) after {up:.2f} s")
        print(f"idle module RSS: median {sorted(rss)[len(rss) // 2]:.1f} MB, max {max(rss):.1f} MB")
        histogram(RESULTS / "bus_chain.png", series, f"one message through {HOPS} processes at {args.rate:g} Hz")
        print(f"plot: {RESULTS / 'bus_chain.png'}")


if __name__ == "__main__":
    main()
