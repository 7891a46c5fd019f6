"""What security costs: one message through 5 module processes that are clients of the secure router
(mTLS, user/password, the access rules compiled from the wiring) against the same 5 modules as the
default peers on a plain router, in the same run, blocks alternating.

    python benchmarks/secure.py [--rate 200] [--n 2000]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.bus import HOPS, Probe, chain_system, run_blocks
from benchmarks.common import RESULTS, Children, free_port, histogram, line, wait_tokens
from subsume import acl, certs, secure, wiring
from subsume.bus import keys
from subsume.bus.config import BusSettings
from subsume.bus.session import Bus


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--n", type=int, default=2000)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        system = chain_system(HOPS, d)
        gs = acl.grants(wiring.load(str(system)))
        m = certs.make(d, list(gs), ["127.0.0.1"])
        sport, pport = free_port(), free_port()
        sep, pep = f"tls/127.0.0.1:{sport}", f"tcp/127.0.0.1:{pport}"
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


if __name__ == "__main__":
    main()
