"""What security costs, each against the default peers on a plain router in the same run:

- a chain: one message through 5 module processes that are clients of the secure router (mTLS,
  user/password, the access rules compiled from the wiring), blocks alternating;
- the reflex: a sonar frame to the motor command it causes (FEELFORCE -> RUNAWAY -> mediator -> TURN,
  with wander's levels 0-1 running), every process a client of the secure router, frames alternating
  with the same system as peers.

    python benchmarks/secure.py [--rate 200] [--n 2000] [--frames 1000]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.bus import HOPS, Probe, chain_system, run_blocks
from benchmarks.common import RESULTS, Answers, Children, free_port, histogram, line, reflex_frames, wait_tokens
from subsume import acl, certs, secure, wiring
from subsume.bus import keys
from subsume.bus.config import BusSettings
from subsume.bus.session import Bus


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--frames", type=int, default=1000, help="reflex frames timed")
    args = ap.parse_args()
    chain(args)
    reflex(args)


def secure_bus(d: Path, system: Path | str) -> tuple[Path, dict[str, Path], str]:
    """A secure router config for ``system`` (one host), the robot's and the observer's client configs."""
    gs = acl.grants(wiring.load(str(system)))
    m = certs.make(d, list(gs), ["127.0.0.1"])
    sep = f"tls/127.0.0.1:{free_port()}"
    rc = secure.write(
        d / "router.json5",
        secure.router_config([sep], m["ca"], m["router"].key, m["router"].cert, m["users"], acl.access_control(gs)),
    )
    conf = {}
    for role in ("robot", "observer"):
        mat = m["roles"][role]
        conf[role] = secure.write(
            d / f"{role}.json5", secure.client_config([sep], m["ca"], mat.key, mat.cert, role, m["passwords"][role])
        )
    return rc, conf, sep


def chain(args: argparse.Namespace) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        system = chain_system(HOPS, d)
        rc, conf, _ = secure_bus(d, system)
        pep = f"tcp/127.0.0.1:{free_port()}"
        secure_kids = Children({"SUBSUME_ZENOH_CONFIG": str(conf["robot"])})
        plain_kids = Children({"SUBSUME_ZENOH_CONNECT": pep, "SUBSUME_ZENOH_MODE": "peer"})
        try:
            secure_kids.subsume("router", "--zenoh-config", str(rc))
            plain_kids.subsume("router", "--listen", pep)
            time.sleep(1.0)  # both routers listening (a failed start shows as no tokens below)
            for i in range(1, HOPS + 1):
                for kids in (secure_kids, plain_kids):
                    kids.procs_("node", f"r{i}", "--system", str(system), "--clock", "wall")
            sender = Bus.open(BusSettings(config_file=str(conf["robot"])))
            listener = Bus.open(BusSettings(config_file=str(conf["observer"])))
            plain = Bus.open(BusSettings(mode="peer", connect=[pep]))
            wait_tokens(listener, keys.alive("robot"), HOPS)
            wait_tokens(plain, keys.alive("robot"), HOPS)
            first, last = keys.out("robot", "robot", "sonar"), keys.out("robot", f"r{HOPS}", "sonar")
            sp = Probe(listener, first, last)
            sp.bus = sender  # sent as the robot's host, heard as the observer: both as the rules allow
            probes = {"secure": sp, "peers": Probe(plain, first, last)}
            time.sleep(1.0)  # the peer mesh forms its direct links (warm-up)
            run_blocks(probes, 200, args.rate)
            for p in probes.values():
                p.lat.clear()
            run_blocks(probes, args.n, args.rate)
            s, p = probes["secure"].lat, probes["peers"].lat
            print(line(f"default peers, {HOPS} module processes, {args.rate:g} Hz", p))
            print(line(f"secure: clients of the mTLS router with the ACL, {HOPS} hops", s, p))
            histogram(RESULTS / "secure_chain.png", {"secure": s, "peers": p}, f"{HOPS} hops, {args.rate:g} Hz")
            print(f"plot: {RESULTS / 'secure_chain.png'}")
            for b in (sender, listener, plain):
                b.close()
        finally:
            secure_kids.close()
            plain_kids.close()


REFLEX_SYSTEM = "wander"


def reflex(args: argparse.Namespace) -> None:
    """The sonar-to-motor reflex, secure against peers, frames alternating 25 ms apart at 20 Hz."""
    from subsume.bus.messages import Header, encode

    modules = [m for m in wiring.load(REFLEX_SYSTEM).modules if m != wiring.ROBOT]
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        rc, conf, _ = secure_bus(d, REFLEX_SYSTEM)
        pep = f"tcp/127.0.0.1:{free_port()}"
        stacks = {
            "secure": Children({"SUBSUME_ZENOH_CONFIG": str(conf["robot"])}),
            "peers": Children({"SUBSUME_ZENOH_CONNECT": pep, "SUBSUME_ZENOH_MODE": "peer"}),
        }
        buses: dict[str, Bus] = {}
        try:
            stacks["secure"].subsume("router", "--zenoh-config", str(rc))
            stacks["peers"].subsume("router", "--listen", pep)
            time.sleep(1.0)  # both routers listening (a failed start shows as no tokens below)
            for kids in stacks.values():
                kids.procs_("mediator", "--system", REFLEX_SYSTEM, "--clock", "wall")
                for mod in modules:
                    kids.procs_("node", mod, "--system", REFLEX_SYSTEM, "--clock", "wall")
            buses = {
                "secure": Bus.open(BusSettings(config_file=str(conf["robot"]))),  # the bench plays the robot
                "peers": Bus.open(BusSettings(mode="peer", connect=[pep])),
            }
            for b in buses.values():
                wait_tokens(b, keys.alive("robot"), len(modules) + 1)
            time.sleep(1.0)  # warm-up: peer links form
            a = Answers(list(buses))
            odometry, frame = reflex_frames()
            for kind, b in buses.items():
                for motors in wiring.load(REFLEX_SYSTEM).routes(wiring.ROBOT).values():  # turn or drive: first counts
                    b.subscribe(motors, lambda _k, _p, kind=kind: a.arrived(kind))
                b.put(keys.out("robot", "robot", "odometry"), encode(odometry, Header("robot", 0, 0.0, 1)))
            t_next = time.perf_counter()
            for k in range(args.frames + 40):
                payload = encode(frame, Header("robot", k, time.time(), 1))
                for kind, b in buses.items():
                    a.send(kind, b.put, keys.out("robot", "robot", "sonar"), payload)
                    t_next += 0.025
                    time.sleep(max(0.0, t_next - time.perf_counter()))  # an unanswered frame is not timed
                    a.expire(kind)
                if k == 39:
                    a.clear()  # the first 2 s are warm-up
        finally:
            for b in buses.values():
                b.close()
            for kids in stacks.values():
                kids.close()
    n, lat = len(modules) + 1, a.lat
    print(line(f"reflex, default peers ({n} processes), 20 Hz", lat["peers"]))
    print(line("reflex, secure: clients of the mTLS router", lat["secure"], lat["peers"]))
    answered = ", ".join(f"{k} {len(v)}/{args.frames}" for k, v in lat.items())
    print(f"frames answered within 25 ms: {answered}")
    histogram(RESULTS / "secure_reflex.png", lat, "sonar frame to motor command, 20 Hz")
    print(f"plot: {RESULTS / 'secure_reflex.png'}")


if __name__ == "__main__":
    main()
