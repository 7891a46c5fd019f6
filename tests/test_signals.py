"""Stopping on SIGINT/SIGTERM (subsume.signals): a child flooded with SIGTERM always stops."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading

from conftest import ROOT

from subsume.signals import StopSignals

CHILD = """
import sys, threading
from subsume.signals import stop_event_on_signals
stop = threading.Event()
stop_event_on_signals(stop)
print("ready", flush=True)
while not stop.wait(0.0001):  # the main thread keeps taking and leaving the event's lock
    pass
print("stopped", flush=True)
"""


def test_a_flood_of_stop_signals_never_hangs_the_process() -> None:
    """A handler that set the Event itself hung in about 1 of 10 such floods (an earlier handler, or
    Event.wait, held the lock); the pipe-and-thread handler must stop every time."""
    for _ in range(20):
        p = subprocess.Popen(
            [sys.executable, "-c", CHILD],
            stdout=subprocess.PIPE,
            text=True,
            cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            start_new_session=True,
        )
        try:
            assert p.stdout is not None and p.stdout.readline() == "ready\n"
            for _ in range(200):
                try:
                    os.kill(p.pid, signal.SIGTERM)
                except ProcessLookupError:
                    break
            p.wait(5)
            assert p.stdout.read() == "stopped\n"
        finally:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
            p.stdout.close()  # type: ignore[union-attr]


def test_restore_puts_the_handlers_back_and_runs_nothing() -> None:
    ran = threading.Event()
    before = signal.getsignal(signal.SIGTERM)
    s = StopSignals(ran.set)
    assert signal.getsignal(signal.SIGTERM) is not before
    s.restore()
    assert signal.getsignal(signal.SIGTERM) is before
    assert not ran.is_set()
