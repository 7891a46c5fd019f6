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
import contextlib
import sys
import tempfile
import time
from collections.abc import Iterator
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


@contextlib.contextmanager
def side_by_side(d: Path, system: Path | str) -> Iterator[tuple[dict[str, Children], dict[str, Path], str]]:
    """Two buses for ``system`` (one host): a secure router with its rules, whose children are clients
    as the robot's host, and a plain router whose children are peers. Yields the two Children
    factories ("secure", "peers"), the robot's and the observer's client configs, and the plain
    endpoint; stops every child at the end."""
    gs = acl.grants(wiring.load(str(system)))
    m = certs.make(d, list(gs), ["127.0.0.1"])
    sep, pep = f"tls/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}"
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
    stacks = {
        "secure": Children({"SUBSUME_ZENOH_CONFIG": str(conf["robot"])}),
        "peers": Children({"SUBSUME_ZENOH_CONNECT": pep, "SUBSUME_ZENOH_MODE": "peer"}),
    }
    try:
        stacks["secure"].subsume("router", "--zenoh-config", str(rc))
        stacks["peers"].subsume("router", "--listen", pep)
        time.sleep(1.0)  # both routers listening (a failed start shows as no tokens below)
        yield stacks, conf, pep
    finally:
        for kids in stacks.values():
            kids.close()


def chain(args: argparse.Namespace) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        system = chain_system(HOPS, d)
        with side_by_side(d, system) as (stacks, conf, pep):
            for i in range(1, HOPS + 1):
                for kids in stacks.values():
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


REFLEX_SYSTEM = "wander"


def reflex(args: argparse.Namespace) -> None:
    """The sonar-to-motor reflex, secure against peers, frames alternating 25 ms apart at 20 Hz."""
    from subsume.bus.messages import Header, encode

    system = wiring.load(REFLEX_SYSTEM)
    modules = [m for m in system.modules if m != wiring.ROBOT]
    with tempfile.TemporaryDirectory() as tmp, side_by_side(Path(tmp), REFLEX_SYSTEM) as (stacks, conf, pep):
        buses: dict[str, Bus] = {}
        try:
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
                for motors in system.routes(wiring.ROBOT).values():  # a turn or a drive: the first counts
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
    n, lat = len(modules) + 1, a.lat
    print(line(f"reflex, default peers ({n} processes), 20 Hz", lat["peers"]))
    print(line("reflex, secure: clients of the mTLS router", lat["secure"], lat["peers"]))
    answered = ", ".join(f"{k} {len(v)}/{args.frames}" for k, v in lat.items())
    print(f"frames answered within 25 ms: {answered}")
    histogram(RESULTS / "secure_reflex.png", lat, "sonar frame to motor command, 20 Hz")
    print(f"plot: {RESULTS / 'secure_reflex.png'}")


if __name__ == "__main__":
    main()
