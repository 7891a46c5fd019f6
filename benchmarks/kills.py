"""Kill benchmark: SIGKILL a suppressing module ``--kills`` times and time, on the motor wire (the
mediated forward input of the robot), from the kill to the first command of the layer below, minus the
suppression's time constant T; then SIGKILL the mediator ``--mediator-kills`` times and time from the
last motor command the robot received to its motors at zero (the adapter's watchdog), and from
starting a new mediator to the wire carrying commands again (a supervised restart).

    python benchmarks/kills.py [--kills 20] [--mediator-kills 8]

The system: the real adapter (sim backend, world ``jump``) fed on ``robot.forward`` by a lower
``cruise`` module at 0.1 m/s, suppressed by an upper one at 0.2 m/s with T = 0.3 s, both sending every
20 ms. Baseline in the same run: T itself (the ideal reversion is exactly T after the last message
of the killed module, so kill - last message, 0..20 ms, is the floor) and the watchdog interval.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import RESULTS, Recorder, bus_with_router, histogram, line, pct, wait_tokens
from subsume.bus import keys
from subsume.bus.messages import decode

T = 0.3
WATCHDOG = 0.3
LOW, HIGH = 0.1, 0.2

SYSTEM = f"""layer = "bench"
[modules.low]
node = "benchmarks.cruise:Cruise"
params = {{ v = {LOW} }}
[modules.high]
node = "benchmarks.cruise:Cruise"
params = {{ v = {HIGH} }}
[[wire]]
from = "low.cmd"
to = "robot.forward"
[[suppress]]
at = "robot.forward"
by = "high.cmd"
T = {T}
"""


def tape(bus: object, key: str) -> Recorder:
    """What arrives on a key, as (time, src, v)."""
    rec = Recorder()

    def on(_k: str, p: bytes) -> None:
        h, m = decode(p)
        rec.add(h.src, m.v)  # type: ignore[attr-defined]

    bus.subscribe(key, on)  # type: ignore[attr-defined]
    return rec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--mediator-kills", type=int, default=8)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        sysfile = Path(d) / "bench.toml"
        sysfile.write_text(SYSTEM)
        common = ["--system", str(sysfile)]
        with bus_with_router("peer") as (kids, bus, _):
            wire = tape(bus, keys.mediated("robot", "robot", "forward"))
            motors = tape(bus, keys.out("robot", "robot", "motors"))
            med = kids.procs_("mediator", *common)
            kids.procs_("adapter", *common, "--world", "jump", "--no-noise", "--watchdog", str(WATCHDOG))
            kids.procs_("node", "low", *common)
            wait_tokens(bus, keys.alive("robot"), 3)
            reversion: list[float] = []
            floor: list[float] = []
            for i in range(args.kills):
                n = len(wire.items)
                high = kids.procs_("node", "high", *common)
                assert wire.first(lambda x: x[1] == "high", n, 30), "the upper layer never took over"
                time.sleep(0.2)  # let it hold the wire for a while, as a running layer does
                n = len(wire.items)
                t_kill = time.perf_counter()
                os.killpg(high.pid, signal.SIGKILL)
                high.wait()
                last_high = max((t for t, src, _ in wire.items if src == "high"), default=t_kill)
                got = wire.first(lambda x, t_kill=t_kill: x[1] == "low" and x[0] > t_kill, n, 10)
                if got is None:
                    print(f"kill {i}: no reversion within 10 s")
                    continue
                reversion.append(got[0] - t_kill - T)
                floor.append(last_high - t_kill)  # <= 0: the ideal is T after the last message
                print(f"\rkill {i + 1}/{args.kills}: reverted {reversion[-1] * 1e3:6.1f} ms after T", end="")
            print()
            to_zero: list[float] = []
            restored: list[float] = []
            for i in range(args.mediator_kills):
                n = len(motors.items)
                assert motors.first(lambda x: abs(x[2] - LOW) < 1e-9, n, 30), "the robot is not driving"
                t_kill = time.perf_counter()
                os.killpg(med.pid, signal.SIGKILL)
                med.wait()
                n = len(motors.items)
                got = motors.first(lambda x: x[2] == 0.0, n, 10)
                if got is None:
                    print(f"mediator kill {i}: the motors did not stop within 10 s")
                    continue
                to_zero.append(got[0] - max(t for t, _, _ in wire.items))
                # the supervisor's restart (delay 0 for a first failure): time to full behaviour again
                t_restart = time.perf_counter()
                n = len(wire.items)
                med = kids.procs_("mediator", *common)
                back = wire.first(lambda x: True, n, 30)
                if back is not None:
                    restored.append(back[0] - t_restart)
                print(f"\rmediator kill {i + 1}/{args.mediator_kills}: motors at zero {to_zero[-1] * 1e3:6.1f} ms "
                      "after the last command", end="")  # fmt: skip
            print()
    print(line(f"kill -> first lower-layer command, minus T={T}s", reversion))
    print(line("  floor: last message of the killed module - kill", floor))
    print(line(f"mediator kill: last command -> motors 0 (watchdog {WATCHDOG}s)", to_zero))
    print(line("mediator restarted -> wire carries commands again", restored))
    print(
        f"{'targets':<44} reversion p99 <= T + 50 ms: {'met' if pct(reversion, 99) <= 0.05 else 'MISSED'};  "
        f"motors 0 p99 <= watchdog + 50 ms: {'met' if pct(to_zero, 99) <= WATCHDOG + 0.05 else 'MISSED'};  "
        f"restored p99 <= 1 s: {'met' if pct(restored, 99) <= 1.0 else 'MISSED'}"
    )
    histogram(
        RESULTS / "kills.png",
        {"kill -> lower layer, minus T": [max(0.0, x) for x in reversion], "mediator kill -> motors 0": to_zero},
        f"SIGKILL, {len(reversion)} suppressor kills, {len(to_zero)} mediator kills",
        counted="kills",
    )
    print(f"plot: {RESULTS / 'kills.png'}")


if __name__ == "__main__":
    main()
