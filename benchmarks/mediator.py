"""Mediator benchmark: the added latency of the mediator hop against a direct wire (same run), the
highest aggregate rate one mediator sustains across 100 mediated wires with no loss, and reversion
time (suppressor silent → first original message through) minus T.

    python benchmarks/mediator.py [--n 1000] [--wires 100] [--kills 20]

Latency: the bench publishes, an echo process (raw Zenoh) sends each message back. Direct: bench →
echo → bench. Mediated: bench → mediator → echo → bench. The difference is the mediator's hop.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import RESULTS, bus_with_router, histogram, line, pct, wait_tokens
from subsume.bus import keys
from subsume.bus.messages import Header, Sonar, decode, encode

T = 0.5


def system_file(folder: Path, wires: int) -> Path:
    """``wires`` sinks, each fed by its own source and suppressed by its own suppressor."""
    out = ['layer = "bench"']
    for i in range(wires):
        out += [
            f"[modules.a{i}]",
            'node = "benchmarks.relay:Relay"',
            f"[modules.b{i}]",
            'node = "benchmarks.relay:Relay"',
        ]
        out += [f"[modules.c{i}]", 'node = "benchmarks.relay:Relay"']
        out += ["[[wire]]", f'from = "a{i}.sonar"', f'to = "b{i}.sonar"']
        out += ["[[suppress]]", f'at = "b{i}.sonar"', f'by = "c{i}.sonar"', f"T = {T}"]
    p = folder / f"bench{wires}.toml"
    p.write_text("\n".join(out) + "\n")
    return p


def payload(i: int) -> bytes:
    ident = (float(i % 97), float(i // 97 % 97), float(i // 9409))
    return encode(Sonar((*ident, *([1.5] * 9)), 6.0, 0.26), Header("bench", i, time.time(), 1))


def ident(p: bytes) -> int:
    r = decode(p)[1].ranges  # type: ignore[attr-defined]
    return int(r[0]) + 97 * int(r[1]) + 9409 * int(r[2])


def latency(kids, bus, folder: Path, n: int) -> tuple[list[float], list[float]]:  # type: ignore[no-untyped-def]
    sysfile = system_file(folder, 1)
    kids.procs_("mediator", "--system", str(sysfile), "--clock", "wall")
    raw = str(Path(__file__).parent / "raw_relay.py")
    kids.start([sys.executable, raw, keys.mediated("robot", "b0", "sonar"), "bench/back/m"])
    kids.start([sys.executable, raw, "bench/direct", "bench/back/d"])
    wait_tokens(bus, keys.alive("robot"), 1)
    time.sleep(1.0)  # warm-up: let the peer links form before timing
    sent: dict[int, float] = {}
    lat: dict[str, list[float]] = {"m": [], "d": []}

    def on(key: str, p: bytes) -> None:
        t = time.perf_counter()
        t0 = sent.pop(ident(p), None)
        if t0 is not None:
            lat[key[-1]].append(t - t0)

    bus.subscribe("bench/back/*", on)
    src = keys.out("robot", "a0", "sonar")
    i = 0
    for rnd in range(2 * n // 50 + 2):
        key = src if rnd % 2 == 0 else "bench/direct"
        for _ in range(50):
            sent[i] = time.perf_counter()
            bus.put(key, payload(i))
            i += 1
            time.sleep(0.005)  # 200 Hz pacing
        if rnd == 1:
            lat["m"].clear()
            lat["d"].clear()  # the first blocks are warm-up
    time.sleep(0.2)  # the tail of the last block
    return lat["m"], lat["d"]


def throughput(kids, bus, folder: Path, wires: int, rate: float, seconds: float) -> tuple[int, int]:  # type: ignore[no-untyped-def]
    """The bench sends round-robin over ``wires`` sources; a separate raw process counts what comes out."""
    import subprocess

    sysfile = system_file(folder, wires)
    kids.procs_("mediator", "--system", str(sysfile), "--clock", "wall")
    counter = subprocess.Popen(
        [sys.executable, str(Path(__file__).parent / "raw_count.py"), keys.mediated("robot", "*", "sonar")],
        env=kids.env,
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    kids.procs.append(counter)  # cleaned up with the rest, whatever happens
    wait_tokens(bus, keys.alive("robot"), 1)
    wait_tokens(bus, "bench/counter/alive", 1)
    time.sleep(1.0)  # warm-up: subscriptions propagate
    pubs = [bus.publisher(keys.out("robot", f"a{i}", "sonar")) for i in range(wires)]
    total = int(rate * seconds)
    msg = Sonar((1.0,) * 12, 6.0, 0.26)
    t0 = time.perf_counter()
    batch = max(1, int(rate / 1000))
    for k in range(total):
        rnd, w = divmod(k, wires)  # each source's sequence numbers increase, round by round
        pubs[w].put(encode(msg, Header("bench", rnd, 0.0, 1)))
        if k % batch == batch - 1:
            delay = t0 + (k + 1) / rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
    time.sleep(1.0)  # the mediator drains what is in flight (a bounded window, then count)
    counter.terminate()
    out, _ = counter.communicate(10)
    return total, int(out.strip() or 0)


def reversion(kids, bus, folder: Path, trials: int) -> list[float]:  # type: ignore[no-untyped-def]
    """The suppressor stops dead (as a killed one does); time to the first original message through."""
    sysfile = system_file(folder, 1)
    kids.procs_("mediator", "--system", str(sysfile), "--clock", "wall")
    wait_tokens(bus, keys.alive("robot"), 1)
    out: list[float] = []
    got: list[tuple[float, str]] = []
    ev = threading.Event()

    def on(_k: str, p: bytes) -> None:
        h, _ = decode(p)
        got.append((time.perf_counter(), h.src))
        ev.set()

    bus.subscribe(keys.mediated("robot", "b0", "sonar"), on)
    orig = keys.out("robot", "a0", "sonar")
    sup = keys.out("robot", "c0", "sonar")
    seq = 0
    for _ in range(trials):
        # the suppressor: the bench publishes as c0 at 50 Hz, the original at 1 kHz
        stop = threading.Event()
        last = [0.0]

        def suppress(stop: threading.Event = stop, last: list[float] = last, boot: int = 7 + seq) -> None:
            k = 0  # each trial is a new "boot" of the suppressor, as a restarted module would be
            while not stop.wait(0.02):
                bus.put(sup, encode(Sonar((1.0,) * 12, 6.0, 0.0), Header("c0", k, 0.0, boot)))
                last[0] = time.perf_counter()
                k += 1

        th = threading.Thread(target=suppress, daemon=True)
        th.start()
        t_end = time.perf_counter() + 0.5
        while time.perf_counter() < t_end:
            bus.put(orig, encode(Sonar((1.0,) * 12, 6.0, 0.0), Header("a0", seq, 0.0, 1)))
            seq += 1
            time.sleep(0.001)
        stop.set()
        th.join()
        t_kill = last[0]
        got.clear()
        while True:
            bus.put(orig, encode(Sonar((1.0,) * 12, 6.0, 0.0), Header("a0", seq, 0.0, 1)))
            seq += 1
            time.sleep(0.001)
            firsts = [t for t, src in got if src == "a0" and t > t_kill]
            if firsts:
                out.append(firsts[0] - t_kill - T)
                break
            if time.perf_counter() - t_kill > 5:
                break
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--wires", type=int, default=100)
    ap.add_argument("--rate", type=float, default=20000)
    ap.add_argument("--kills", type=int, default=20)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        with bus_with_router("peer") as (kids, bus, _):
            m, direct = latency(kids, bus, folder, args.n)
        print(line("direct wire (bench -> echo -> bench)", direct))
        print(line("mediated wire (bench -> mediator -> echo -> bench)", m, direct))
        print(
            f"{'added by the mediator hop':<44} p50 {(pct(m, 50) - pct(direct, 50)) * 1e3:7.3f} ms  "
            f"p99 {(pct(m, 99) - pct(direct, 99)) * 1e3:7.3f} ms"
        )
        histogram(
            RESULTS / "mediator_hop.png", {"direct": direct, "mediated": m}, "mediator hop vs direct wire, 200 Hz"
        )
        for rate in (args.rate / 2, args.rate, args.rate * 1.5):
            with bus_with_router("peer") as (kids, bus, _):
                sent, got = throughput(kids, bus, folder, args.wires, rate, 3.0)
            print(f"{args.wires} mediated wires at {rate:8.0f} msg/s for 3 s: {got}/{sent} through ({sent - got} lost)")
        with bus_with_router("peer") as (kids, bus, _):
            rev = reversion(kids, bus, folder, args.kills)
        print(line(f"reversion after the suppressor stops, minus T={T}s", rev))
        print(f"plot: {RESULTS / 'mediator_hop.png'}")


if __name__ == "__main__":
    main()
