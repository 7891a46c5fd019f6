"""The baseline: a raw zenoh-python relay, put→callback→put, with the same session config as subsume's.

Usage: python raw_relay.py IN_KEY OUT_KEY   (bus settings from the SUBSUME_ZENOH_* environment)

RAW_RELAY_REALTIME=1: at the real-time priority subsume gives level 0 (for a baseline of the reflex).
"""

from __future__ import annotations

import os
import signal
import sys
import threading

import zenoh

from subsume.bus import config


def main() -> None:
    src, dst = sys.argv[1], sys.argv[2]
    if os.environ.get("RAW_RELAY_REALTIME"):
        from subsume import realtime

        realtime.enter("raw relay")  # before the session opens, so that Zenoh's threads inherit it
    session = zenoh.open(config.build(config.resolve()))
    pub = session.declare_publisher(dst)

    if os.environ.get("RAW_RELAY_CODEC"):  # for finding where the time goes: raw Zenoh + the codec
        from subsume.bus.messages import decode, encode

        def relay(sample: zenoh.Sample) -> None:
            h, m = decode(sample.payload.to_bytes())
            pub.put(encode(m, h))
    elif os.environ.get("RAW_RELAY_WORK"):  # ... + a module's per-message work, without its process around it
        import time

        from benchmarks.relay import Relay
        from subsume.bus.mediation import SeqFilter
        from subsume.bus.messages import Header, Sonar, decode, encode
        from subsume.nodes.module import Ports

        module, ports, seq, out = Relay(), Ports(Relay.inputs), SeqFilter(), [0]

        def relay(sample: zenoh.Sample) -> None:
            h, m = decode(sample.payload.to_bytes())
            if not isinstance(m, Sonar) or not seq.accept(h):
                return
            ports.put("sonar", m, h, time.time())
            ports.begin_step({"sonar"})
            for msg in module.step(ports, time.time()).values():
                out[0] += 1
                pub.put(encode(msg, Header("relay", out[0], time.time(), 1)))
    else:

        def relay(sample: zenoh.Sample) -> None:
            pub.put(sample.payload.to_bytes())

    session.declare_subscriber(src, relay)
    token = session.liveliness().declare_token(dst.replace("/", "_") + "/alive")  # noqa: F841 - kept alive
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    done.wait()
    session.close()


if __name__ == "__main__":
    main()
