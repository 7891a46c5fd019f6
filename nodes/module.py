"""The paper's module (Brooks 1986, Figure 2), as a pure class.

A module has declared input ports, each a single-slot register that holds the latest message; declared
outputs; a finite-state controller with a few geometric functions; and two special inputs: *reset*
(back to the initial state, "nil") and *inhibit* (no output while active). A module never touches the
bus: :meth:`Module.step` gets the ports and the bus-clock time and returns the messages to send. The
runner (``subsume.bus.runner``) owns the process, the session and the loop, and implements reset and
inhibit around ``step``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple, TypeVar

from ..bus.messages import Header, Message, Sonar
from ..errors import ConfigError, PortError

M = TypeVar("M", bound=Message)

NIL = "nil"


class Slot(NamedTuple):
    """What an input port holds: the latest message, its header and when it arrived (bus time)."""

    msg: Message
    header: Header
    at: float


class Ports:
    """The input registers of one module at one step. Undeclared ports fail loudly."""

    def __init__(self, declared: Mapping[str, type[Message]]) -> None:
        self._declared = declared
        self._slots: dict[str, tuple[Message, Header, float]] = {}  # a Slot's fields: no call to build
        self._new: frozenset[str] = frozenset()

    def _check(self, port: str) -> None:
        if port not in self._declared:
            raise PortError(f"port {port!r} is not declared; inputs are {sorted(self._declared)}")

    # put, get and new run on every message: the declared check is inlined, and a present slot was
    # checked when it was put

    def put(self, port: str, msg: Message, header: Header, at: float) -> None:
        """File ``msg`` (with its header, arrived at bus time ``at``) into ``port``'s register."""
        if port not in self._declared:
            self._check(port)
        self._slots[port] = (msg, header, at)

    def begin_step(self, new: set[str] | frozenset[str]) -> None:
        self._new = frozenset(new)

    def get(self, port: str, kind: type[M]) -> M | None:
        """The latest message on ``port`` (None until one arrives)."""
        slot = self._slots.get(port)
        if slot is None:
            self._check(port)
            return None
        msg = slot[0]
        if not isinstance(msg, kind):
            raise PortError(f"port {port!r} holds {msg.kind}, not {kind.kind}")
        return msg

    def restamp(self, at: float) -> None:
        """Say every message held arrived at ``at``: the clock changed (wall to simulator time), and an
        arrival time on the old clock would make a port look fresh or stale for ever."""
        self._slots = {p: (msg, h, at) for p, (msg, h, _) in self._slots.items()}

    def header(self, port: str) -> Header | None:
        """Who sent the latest message on ``port`` and its sequence number (None until one arrives)."""
        slot = self._slots.get(port)
        return None if slot is None else slot[1]

    def new(self, port: str) -> bool:
        """Whether ``port`` received a message since the previous step."""
        if port in self._new:
            return True
        self._check(port)
        return False

    def age(self, port: str, now: float) -> float:
        """Bus seconds since ``port`` last received a message (inf if never)."""
        self._check(port)
        slot = self._slots.get(port)
        return math.inf if slot is None else now - slot[2]

    def fresh(self, port: str, kind: type[M], now: float, within: float) -> M | None:
        """The latest message on ``port`` if it arrived within ``within`` bus seconds, else None."""
        msg = self.get(port, kind)
        return msg if msg is not None and now - self._slots[port][2] <= within else None


Outputs = dict[str, Message]


class Module:
    """Base of every behaviour module.

    Subclasses declare ``inputs`` and ``outputs`` (port name → message class), an optional ``period``
    (bus seconds between timer steps; None: step only when an input arrives), and a nested ``Params``
    dataclass. ``reset()`` must put every piece of state back to its initial value.
    """

    inputs: ClassVar[Mapping[str, type[Message]]] = {}
    outputs: ClassVar[Mapping[str, type[Message]]] = {}
    period: float | None = None

    @dataclass
    class Params:
        pass

    def __init__(self, **params: Any) -> None:
        self.p = self.make_params(params)
        self.state = NIL
        self.reset()

    @classmethod
    def make_params(cls, params: Mapping[str, Any], *, where: str | None = None) -> Any:
        """Build ``Params`` from a mapping; unknown names and wrong types are ConfigErrors."""
        known = {f.name: f for f in dataclasses.fields(cls.Params)}
        values: dict[str, Any] = {}
        for name, value in params.items():
            if name not in known:
                raise ConfigError(
                    f"{cls.__name__.lower()} has no parameter {name!r}; it has {sorted(known) or 'none'}",
                    entry=where or name,
                )
            default = getattr(cls.Params(), name)
            values[name] = _coerce(value, type(default), where or name)
        return cls.Params(**values)

    def reset(self) -> None:
        """The paper's reset input: back to state nil."""
        self.state = NIL

    def step(self, ports: Ports, now: float) -> Outputs:
        """React to the inputs at bus time ``now``; never block. Return {output port: message}."""
        raise NotImplementedError


def _coerce(value: Any, kind: type, where: str) -> Any:
    if kind is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.lower() in ("true", "1", "yes")
    elif kind is float:
        try:
            f = float(value)
        except (TypeError, ValueError):
            pass
        else:
            if math.isfinite(f) and not isinstance(value, bool):
                return f
    elif kind is int:
        try:
            if not isinstance(value, bool) and float(value) == int(float(value)):
                return int(float(value))
        except (TypeError, ValueError, OverflowError):
            pass
    elif kind is str:
        return str(value)
    else:
        return value
    raise ConfigError(f"{value!r} is not a valid {kind.__name__}", entry=where)


def wrap_angle(a: float) -> float:
    """An angle folded into (-π, π]."""
    a = math.fmod(a + math.pi, 2 * math.pi)
    if a <= 0:
        a += 2 * math.pi
    return a - math.pi


def nearest_clear(ring: Sonar, angle: float, clearance: float, widest: float) -> float | None:
    """The direction nearest ``angle`` (robot frame) that the robot can drive along: once it faces it
    (nose or tail first), the pair of sonars either side of that end, which COLLIDE watches, sees
    nothing nearer than ``clearance``. ``angle`` itself when that way is clear; None when no way
    within ``widest`` [rad] of it is (fleeing into something that halts the robot is standing still:
    ``Flight`` says what then).

    ``angle`` itself is judged by the sonar nearest it and that sonar's clockwise neighbour (the pair
    either side of it half the time; else one of them and a sonar 45° off). Judged by the pair either
    side, the wanderer was hit 9 times in 100 worlds of crates and movers, against once: the wider
    check sends more flights sideways, out of a mover's line."""
    step = 2 * math.pi / len(ring.ranges)
    nearest = math.floor((angle - ring.angle0) / step + 0.5)  # the sonar nearest ``angle``
    if way_clear(ring, ring.angle0 + (nearest - 0.5) * step, clearance):  # it and its clockwise neighbour
        return angle
    best: tuple[float, float] | None = None
    for j in range(len(ring.ranges)):
        a = ring.angle0 + (j + 0.5) * step
        off = abs(wrap_angle(a - angle))
        if off <= widest and way_clear(ring, a, clearance) and (best is None or off < best[0]):
            best = (off, a)
    return None if best is None else wrap_angle(best[1])


def longest_return(ring: Sonar, angle: float, clearance: float, widest: float) -> float | None:
    """The bearing of the longest single return over ``clearance`` within ``widest`` of ``angle``."""
    best: tuple[float, float] | None = None
    for i, d in enumerate(ring.ranges):
        a = ring.bearing(i)
        if d >= clearance and abs(wrap_angle(a - angle)) <= widest and (best is None or d > best[0]):
            best = (d, a)
    return None if best is None else wrap_angle(best[1])


class Flight:
    """Where RUNAWAY (and AVOID, fleeing) sends the robot: along the force, or the nearest clear way
    (``nearest_clear``); along the force when none is; and once no way all round has been clear for
    ``patience`` seconds, the longest single return over the clearance within the widest turn.
    Turned across a nook a little wider than the robot, every end is halted and only one sonar sees
    out of the mouth: fleeing along the force, the robot stood there for the whole run; facing the
    mouth, the pair COLLIDE watches sees down the nook and it drives out. Boxed in by things on the
    move, a way opens within the second, and the flight waits for it as before (taking the longest
    return at once turned wanderers in a crowd towards gaps closing on them: 8 hits in 100 runs
    against 6)."""

    def __init__(self, patience: float, clearance: float, widest: float) -> None:
        self.patience, self.clearance, self.widest = patience, clearance, widest  # [s], [m], [rad]
        self.since: float | None = None  # no way all round clear since
        self.opened: float | None = None  # and a way clear since, if one is

    def see(self, ring: Sonar, now: float) -> None:
        """Each sonar frame: is any way all round clear? A way that shows for a frame or two (a beam
        finding the far end of the nook it is turning in) is not yet a way out: one must stay clear
        for half the patience before the wait begins again."""
        n = len(ring.ranges)
        mids = (ring.angle0 + (i + 0.5) * 2 * math.pi / n for i in range(n))  # each pair's way
        if n >= 2 and not any(way_clear(ring, a, self.clearance) for a in mids):
            self.opened = None
            self.since = now if self.since is None else self.since
            return
        self.opened = now if self.opened is None else self.opened
        if now - self.opened >= self.patience / 2:
            self.since = None

    def way(self, ring: Sonar | None, angle: float, now: float) -> float:
        """The heading to flee on from a force along ``angle`` (robot frame); ``angle`` itself with no
        sonar frame yet."""
        if ring is None or len(ring.ranges) < 2:
            return angle
        way = nearest_clear(ring, angle, self.clearance, self.widest)
        if way is None and self.since is not None and now - self.since >= self.patience:
            way = longest_return(ring, angle, self.clearance, self.widest)
        return angle if way is None else way


def way_clear(ring: Sonar, angle: float, clearance: float) -> bool:
    """Whether the pair of sonars either side of ``angle`` (robot frame), the pair COLLIDE watches
    once the robot faces that way, sees nothing nearer than ``clearance``. A ring of fewer than two
    sonars has no pair: no way is clear."""
    ranges, n = ring.ranges, len(ring.ranges)
    if n < 2:
        return False
    k = math.floor((angle - ring.angle0) / (2 * math.pi / n))  # the pair is sonars k and k+1
    return min(ranges[k % n], ranges[(k + 1) % n]) >= clearance
