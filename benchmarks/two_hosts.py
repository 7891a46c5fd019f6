"""Two hosts in network namespaces (root): what the link between a robot and its workstation costs,
and what a cut, a slow and a late link do to control.

    sudo python benchmarks/two_hosts.py [--n 1000] [--cycles 3]

1. One wire across the veth link, robot -> off-board -> robot: a subsume module relaying on the
   workstation vs a raw Zenoh relay there, over the same two routers and link, in the same run.
2. Partitions, with `explore` split as deploy/explore-two-hosts.toml splits it (level 2 off board),
   driving in the suite: cut -> the robot's own layers hold every mediated wire again (target
   <= T + lease + 100 ms); heal -> the off-board processes heard again and level 2 steering again
   (target <= 2 s); the same over a 256 kbit/s link and a 50 +- 20 ms each-way link, with how late
   level 2's commands arrive there.
Writes benchmarks/results/two_hosts.json and docs/two-hosts-timeline.png.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import RESULTS, ROOT, line
from subsume import partition, timeline
from subsume.bus.config import LEASE_MS
from subsume.netns import OFFBOARD_IP, ROBOT_IP, TwoHosts

LEASE = LEASE_MS / 1000


def probe_main(n: int, rate: float) -> None:
    """In the robot's namespace: time both relays on the workstation, blocks alternating."""
    from benchmarks.bus import Probe, run_blocks
    from benchmarks.common import wait_tokens
    from subsume.bus import keys
    from subsume.bus.config import resolve
    from subsume.bus.session import Bus

    bus = Bus.open(resolve(connect=["tcp/127.0.0.1:7447"], mode="peer"))
    probes = {
        "subsume": Probe(bus, keys.out("robot", "robot", "sonar"), keys.out("robot", "r1", "sonar")),
        "raw": Probe(bus, "bench/raw/0", "bench/raw/1"),
    }
    wait_tokens(bus, keys.alive("robot"), 1, 30)
    for key in ("bench/raw/0", keys.out("robot", "robot", "sonar")):
        bus.wait_subscribed(key, 10)
    run_blocks(probes, 100, rate)  # warm-up
    for p in probes.values():
        p.lat.clear()
    run_blocks(probes, n, rate)
    print(json.dumps({k: p.lat for k, p in probes.items()}))
    bus.close()


def round_trip(net: TwoHosts, work: Path, n: int, rate: float) -> dict[str, list[float]]:
    py = sys.executable
    env = {"PYTHONPATH": str(ROOT), "SUBSUME_LOG": "WARNING"}
    net.start(net.robot, [py, "-m", "subsume", "router", "-l", "tcp/127.0.0.1:7447", "-l", f"tcp/{ROBOT_IP}:7447"])
    net.start(
        net.offboard,
        [py, "-m", "subsume", "router", "-l", "tcp/127.0.0.1:7447", "-l", f"tcp/{OFFBOARD_IP}:7447",
         "-e", f"tcp/{ROBOT_IP}:7447"],
    )  # fmt: skip
    chain = work / "chain.toml"
    chain.write_text(
        'layer = "chain"\n[modules.r1]\nnode = "benchmarks.relay:Relay"\n'
        '[[wire]]\nfrom = "robot.sonar"\nto = "r1.sonar"\n'
    )
    here = {**env, "SUBSUME_ZENOH_CONNECT": "tcp/127.0.0.1:7447"}
    net.start(
        net.offboard, [py, "-m", "subsume.procs", "node", "r1", "--system", str(chain), "--clock", "wall"], env=here
    )
    net.start(net.offboard, [py, str(ROOT / "benchmarks" / "raw_relay.py"), "bench/raw/0", "bench/raw/1"], env=here)
    r = net.run(net.robot, [py, __file__, "--probe", "--n", str(n), "--rate", str(rate)], timeout=600)
    if r.returncode != 0:
        raise RuntimeError(f"probe failed: {r.stderr[-800:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def cycle(d: partition.Deployed, outage: float) -> tuple[partition.Outage, float, float, float]:
    """Wait for level 2 to steer, cut for ``outage`` s, heal, wait for it to steer again."""
    d.wait_holder(time.monotonic(), "avoid.attract", {"pathplan"}, 120)
    cut = d.mark("cut")
    d.net.cut()
    time.sleep(outage)  # the outage itself: what it does is read off the recording
    heal = d.mark("heal")
    d.net.heal()
    d.wait_heard(d.off_procs, heal, 30)
    with contextlib.suppress(TimeoutError):  # level 2 had no goal to pursue this time: the figure says so
        d.wait_holder(heal, "avoid.attract", {"pathplan"}, 60)
    end = d.mark("end")
    return partition.outage(d, d.rows(), cut, heal, end), cut, heal, end


def fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f} s"


def ms(late: list[float]) -> str:
    """Median (p90) lateness in ms, or '-' without messages."""
    if not late:
        return "-"
    s = sorted(late)
    return f"{s[len(s) // 2] * 1e3:.1f} ms (p90 {s[int(len(s) * 0.9)] * 1e3:.1f})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1000, help="round trips per relay")
    ap.add_argument("--rate", type=float, default=50.0)
    ap.add_argument("--cycles", type=int, default=3, help="cuts over the plain link (1 each over slow and late)")
    ap.add_argument("--probe", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.probe:
        probe_main(args.n, args.rate)
        return
    results: dict[str, object] = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        net = TwoHosts()
        try:
            lat = round_trip(net, work, args.n, args.rate)
        finally:
            net.close()
        print(line(f"raw zenoh relay across the link, round trip, {args.rate:g} Hz", lat["raw"]))
        print(line("subsume module relay across the link, round trip", lat["subsume"], lat["raw"]))
        results["round_trip_ms"] = {k: statistics.median(v) * 1e3 for k, v in lat.items()}

        net = TwoHosts()
        d = partition.Deployed(net, work / "deployed")
        try:
            d.start()
            T = d.T
            print(f"explore over two hosts; level 2's suppression T = {T:g} s, lease {LEASE:g} s")
            outage = T + LEASE + 1.0
            rows_out = []
            plotted = None
            for link in ["direct"] * args.cycles + ["slow", "late"]:
                relay = None
                if link == "slow":
                    net.slow("256kbit")
                if link == "late":
                    relay = net.start(
                        net.robot,
                        [sys.executable, "-m", "subsume.netns", f"{ROBOT_IP}:{partition.RELAY_PORT}",
                         f"{ROBOT_IP}:7447", "0.05", "0.02"],
                    )  # fmt: skip
                    d.restart_offboard("late")
                before = time.monotonic()
                o, cut, heal, end = cycle(d, outage)
                late = partition.lateness(d, d.rows(), before, cut)
                if plotted is None:
                    plotted = (cut, heal, end)
                rows_out.append(
                    {"link": link, **o.__dict__, "late_median_s": statistics.median(late) if late else None}
                )
                print(
                    f"{link:<7} released {fmt(o.released_s)} after the cut (target <= {T + LEASE + 0.1:.1f} s); "
                    f"off board heard {fmt(o.rejoined_s)} and steering {fmt(o.level2_back_s)} after the heal "
                    f"(target <= 2 s); level 2's commands {ms(late)} late; "
                    f"collisions {o.collisions}; restarted {o.restarted or 'none'}"
                )
                if link == "slow":
                    net.unslow()
                if relay is not None:
                    net.stop(relay)
                    d.restart_offboard("direct")
            results["cycles"] = rows_out
            if plotted is not None:
                cut, heal, end = plotted
                png = ROOT / "docs" / "two-hosts-timeline.png"
                timeline.plot(
                    d.rows(), png, cut - 15.0, end + 5.0, {"cut": cut, "heal": heal},
                    "explore over two hosts: who held each mediated wire of the robot, second by second",
                )  # fmt: skip
                print(f"plot: {png}")
        finally:
            net.close()
            if d.recording.is_file():  # kept, to look into any odd cycle afterwards
                RESULTS.mkdir(parents=True, exist_ok=True)
                shutil.copy(d.recording, RESULTS / "two_hosts_timeline.jsonl")
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "two_hosts.json").write_text(json.dumps(results, indent=2))
    print(f"results: {RESULTS / 'two_hosts.json'}")


if __name__ == "__main__":
    if subprocess.run(["id", "-u"], capture_output=True, text=True).stdout.strip() != "0":
        sys.exit("needs root (network namespaces)")
    main()
