"""Counts the samples on a key expression with raw zenoh-python; prints the count on SIGTERM.

Usage: python raw_count.py KEYEXPR   (bus settings from the SUBSUME_ZENOH_* environment)
"""

from __future__ import annotations

import os
import signal
import sys
import threading

import zenoh

from subsume.bus import config


def main() -> None:
    session = zenoh.open(config.build(config.resolve()))
    n = [0]

    def count(_sample: zenoh.Sample) -> None:
        n[0] += 1

    session.declare_subscriber(sys.argv[1], count)
    token = session.liveliness().declare_token("bench/counter/alive")  # noqa: F841 - kept alive
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    done.wait()
    print(n[0], flush=True)
    os._exit(0)  # the count is out; do not wait on the session's shutdown


if __name__ == "__main__":
    main()
