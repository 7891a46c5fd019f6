"""Stopping on SIGINT/SIGTERM without ever hanging.

A Python signal handler runs in the main thread between two bytecodes, possibly while that thread
holds the lock the handler needs: an Event's own lock inside ``Event.wait``, or an earlier handler's
when two signals come close together (``timeout`` forwarding one beside ``pkill``'s). ``Event.set`` in a
handler can therefore deadlock the process for good — ``subsume up`` was seen ignoring SIGTERM that
way. So the handler here only writes a byte to a pipe (a system call, no lock), and a thread waiting on
the pipe does the stopping.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Callable
from types import FrameType
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopSignals:
    """Runs ``action`` once, in its own thread, on the first stop signal; :meth:`restore` undoes it."""

    def __init__(self, action: Callable[[], None], signals: tuple[signal.Signals, ...] = STOP_SIGNALS) -> None:
        self._r, self._w = os.pipe()
        os.set_blocking(self._w, False)
        self._thread = threading.Thread(target=self._wait, args=(action,), name="stop-signal", daemon=True)
        self._thread.start()
        self._prev: dict[signal.Signals, Any] = {s: signal.signal(s, self._handler) for s in signals}

    def _handler(self, _signum: int, _frame: FrameType | None) -> None:
        with contextlib.suppress(OSError):  # the pipe is full: a stop is already on its way
            os.write(self._w, b"\0")

    def _wait(self, action: Callable[[], None]) -> None:
        if os.read(self._r, 1):  # b"" when restore() closed the pipe: no signal came
            action()
        os.close(self._r)

    def restore(self) -> None:
        """Put back the handlers there were before, and end the waiting thread."""
        for s, h in self._prev.items():
            signal.signal(s, h)
        os.close(self._w)
        self._thread.join(1.0)


def stop_event_on_signals(*events: threading.Event) -> StopSignals:
    """Set every one of ``events`` on the first SIGINT or SIGTERM."""

    def stop() -> None:
        for e in events:
            e.set()

    return StopSignals(stop)
