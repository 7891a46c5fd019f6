"""The bus clock: sim time when a simulator publishes one, monotonic wall time otherwise.

Every timer of every module and of the mediator runs on this clock, so the same control system behaves
the same at any simulation speed. A simulator publishes ``Clock(t, speed)`` a few dozen times per sim
second; between two ticks a process extrapolates at ``speed``, never further than two tick periods (a
paused or stalled simulator freezes time instead of letting timers run away), and never backwards.
"""

from __future__ import annotations

import threading
import time

from ..errors import MessageError
from .messages import Clock, decode

#: How far past the last tick a process may extrapolate, in wall seconds.
MAX_EXTRAPOLATION = 0.1


class BusClock:
    """``now()`` in bus seconds; ``wall(dt)`` converts a bus interval into a wall-clock timeout."""

    def __init__(self, mode: str = "auto") -> None:
        if mode not in ("auto", "sim", "wall"):
            raise ValueError(f"clock mode {mode!r}: expected auto, sim or wall")
        self.mode = mode
        self._offset = time.time() - time.monotonic()
        self._lock = threading.Lock()
        self._sim_t: float | None = None
        self._sim_mono = 0.0
        self._speed = 1.0
        self._last = 0.0
        self.ticks = 0
        #: Incremented when the clock switches from wall to sim time: timers must be re-armed.
        self.epoch = 0
        self.ready = threading.Event()
        if mode != "sim":
            self.ready.set()

    @property
    def simulated(self) -> bool:
        return self._sim_t is not None

    @property
    def speed(self) -> float:
        return self._speed if self._sim_t is not None else 1.0

    def on_payload(self, _key: str, payload: bytes) -> str | None:
        """Clock subscriber handler; a malformed tick, or another kind, cannot move time: it is
        ignored, and what was wrong with it returned for the caller to count as a drop."""
        try:
            _, msg = decode(payload)
        except MessageError as err:
            return str(err)
        if not isinstance(msg, Clock):
            return f"{msg.kind} message on the clock key"
        self.tick(msg.t, msg.speed)
        return None

    def tick(self, t: float, speed: float) -> None:
        if self.mode == "wall":
            return
        with self._lock:
            if self._sim_t is None:
                self.epoch += 1
                self._last = t
            elif t < self._sim_t - 1.0:
                # The simulator restarted: follow it, and let timers re-arm.
                self.epoch += 1
                self._last = t
            self._sim_t = t
            self._sim_mono = time.monotonic()
            self._speed = speed
            self.ticks += 1
        self.ready.set()

    def now(self) -> float:
        if self._sim_t is None:  # wall time (so far): nothing to guard
            return time.monotonic() + self._offset
        with self._lock:
            dt = min(time.monotonic() - self._sim_mono, MAX_EXTRAPOLATION)
            t = max(self._sim_t + dt * self._speed, self._last)
            self._last = t
            return t

    def wall(self, bus_dt: float) -> float:
        """Wall seconds that ``bus_dt`` bus seconds should take."""
        return max(bus_dt, 0.0) / self.speed
