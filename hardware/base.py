"""The one interface every motor base implements (like python-can's ``BusABC``).

The public methods do the shared bookkeeping — clamping to the base's limits, rejecting non-finite
values, counting, stop-on-close — once, and call a small private hook that each backend overrides.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..errors import ConfigError
from ..sim.readings import Readings

__all__ = ["Limits", "MotorBase", "Readings"]


@dataclass(frozen=True)
class Limits:
    v_max: float  # m/s
    w_max: float  # rad/s


@dataclass
class BaseCounters:
    commands: int = 0
    clamped: int = 0
    rejected: int = 0
    errors: int = 0
    extra: dict[str, float] = field(default_factory=dict)


class MotorBase(ABC):
    """A differential-drive base: velocity commands in, sensor readings out."""

    #: True when the base's time is simulated: the adapter then publishes the bus clock from it.
    simulated = False
    #: what is wrong with the device or its link right now (shown in ``subsume ps``), or None
    fault: str | None = None

    def __init__(self, limits: Limits) -> None:
        self.limits = limits
        self.counters = BaseCounters()
        self.last_command = (0.0, 0.0)
        self._closed = False

    def drive(self, v: float, w: float) -> tuple[float, float]:
        """Command forward speed v [m/s] and turn rate w [rad/s]; returns what was sent."""
        if self._closed:
            return (0.0, 0.0)
        self.counters.commands += 1
        if not (math.isfinite(v) and math.isfinite(w)):
            self.counters.rejected += 1
            v, w = 0.0, 0.0
        cv = max(-self.limits.v_max, min(self.limits.v_max, v))
        cw = max(-self.limits.w_max, min(self.limits.w_max, w))
        if (cv, cw) != (v, w):
            self.counters.clamped += 1
        self._drive(cv, cw)
        self.last_command = (cv, cw)
        return cv, cw

    def stop(self) -> None:
        self.drive(0.0, 0.0)

    def close(self) -> None:
        """Stop the motors, then release the device. Safe to call twice."""
        if self._closed:
            return
        try:
            self.stop()
        finally:
            self._closed = True
            self._close()

    @abstractmethod
    def _drive(self, v: float, w: float) -> None:
        """Send an already clamped, finite command to the device."""

    @abstractmethod
    def poll(self, dt: float) -> Readings | None:
        """Advance by ``dt`` seconds (a simulator) or collect what arrived (a device)."""

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], source: str) -> MotorBase:
        """Build from a hardware file's table for this backend (with command-line values over it)."""
        raise ConfigError(f"the {cls.__name__} backend is not configured from a hardware file", file=source)

    def reset(self) -> None:  # noqa: B027 - optional hook
        """The adapter's reset input: re-arm a base that stopped itself after a fault."""

    def _close(self) -> None:  # noqa: B027 - optional hook: most backends have nothing to release
        """Release the device (the motors are already stopped)."""

    def health(self) -> dict[str, float]:
        """Counters for the heartbeat."""
        c = self.counters
        return {
            "commands": c.commands,
            "clamped": c.clamped,
            "rejected": c.rejected,
            "hw_errors": c.errors,
            **c.extra,
        }
