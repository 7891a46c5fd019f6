"""Typed messages and their msgpack wire format.

Every message on a subsume key is one msgpack array::

    [kind, src, seq, stamp, boot, field1, field2, ...]

``kind`` names the message class, ``src`` the module that sent it, ``seq`` counts that module's
messages on that port from 0, ``stamp`` is the sender's bus-clock time, and ``boot`` is a random number
drawn once per process start, so a receiver can tell a restarted sender (seq back at 0) from a replay.

Decoding validates everything: array shape, known kind, field types, finite numbers and ranges. Any
failure is a :class:`~subsume.errors.MessageError`; receivers count it as a drop and carry on. Nothing
here knows Zenoh: the codec is plain bytes in, typed objects out.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import msgpack

from ..errors import MessageError

#: Payloads larger than this are dropped before decoding.
MAX_PAYLOAD = 64 * 1024
_MAX_STR = 256
_MAX_SEQ = 4096


class Header(typing.NamedTuple):
    """Who sent a message, its place in the sender's sequence, and when (bus clock).

    A named tuple, not a frozen dataclass: every message builds one, and this is 3x cheaper to make."""

    src: str
    seq: int
    stamp: float
    boot: int = 0


def rng(lo: float = -math.inf, hi: float = math.inf) -> Any:
    """A dataclass field whose value must lie in [lo, hi] (and be finite)."""
    return dataclasses.field(metadata={"range": (lo, hi)})


Validator = Callable[[Any], Any]


def _bad_number(v: Any, lo: float, hi: float) -> MessageError:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return MessageError(f"expected a number, got {type(v).__name__}")
    if not math.isfinite(v):
        return MessageError(f"non-finite number {v!r}")
    return MessageError(f"{v!r} outside [{lo}, {hi}]")


def _check_float(lo: float, hi: float) -> Validator:
    # the hot path of every decode: type() identity checks and one chained comparison (NaN fails it;
    # x - x is 0.0 only for a finite x)
    def check(v: Any) -> float:
        t = type(v)
        if t is not float:
            if t is not int:
                raise _bad_number(v, lo, hi)
            v = float(v)
        if lo <= v <= hi and v - v == 0.0:
            return v
        raise _bad_number(v, lo, hi)

    return check


def _check_floats(lo: float, hi: float) -> Validator:
    def check(v: Any) -> tuple[float, ...]:
        if type(v) is not list and type(v) is not tuple:
            raise MessageError(f"expected a list, got {type(v).__name__}")
        if len(v) > _MAX_SEQ:
            raise MessageError(f"list of {len(v)} items (max {_MAX_SEQ})")
        # the fast path, in C loops: all floats, a finite sum (no NaN, no inf), within [lo, hi]
        if v and set(map(type, v)) == _FLOAT_ONLY:
            try:
                total = math.fsum(v)
            except (OverflowError, ValueError):
                total = math.nan
            if total - total == 0.0 and lo <= min(v) and max(v) <= hi:
                return tuple(v)
        for x in v:  # the slow path finds the culprit (and lets ints through)
            if type(x) is not float or not (lo <= x <= hi and x - x == 0.0):
                if type(x) is int and lo <= x <= hi:
                    continue
                raise _bad_number(x, lo, hi)
        return tuple(map(float, v))

    return check


_FLOAT_ONLY = {float}


def _check_int(lo: float, hi: float) -> Validator:
    def check(v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise MessageError(f"expected an integer, got {type(v).__name__}")
        if not lo <= v <= hi:
            raise MessageError(f"{v!r} outside [{lo}, {hi}]")
        return v

    return check


def _check_bool(v: Any) -> bool:
    if not isinstance(v, bool):
        raise MessageError(f"expected a bool, got {type(v).__name__}")
    return v


def _check_str(v: Any) -> str:
    if not isinstance(v, str):
        raise MessageError(f"expected a string, got {type(v).__name__}")
    if len(v) > _MAX_STR:
        raise MessageError(f"string of {len(v)} characters (max {_MAX_STR})")
    return v


def _check_scalar(v: Any) -> Any:
    if isinstance(v, float):
        return _check_float(-math.inf, math.inf)(v)
    if isinstance(v, (bool, int)):
        return v
    return _check_str(v)


def _check_seq(item: Validator) -> Validator:
    def check(v: Any) -> tuple[Any, ...]:
        if not isinstance(v, (list, tuple)):
            raise MessageError(f"expected a list, got {type(v).__name__}")
        if len(v) > _MAX_SEQ:
            raise MessageError(f"list of {len(v)} items (max {_MAX_SEQ})")
        return tuple(item(x) for x in v)

    return check


def _check_map(v: Any) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise MessageError(f"expected a map, got {type(v).__name__}")
    if len(v) > _MAX_SEQ:
        raise MessageError(f"map of {len(v)} entries (max {_MAX_SEQ})")
    return {_check_str(k): _check_scalar(x) for k, x in v.items()}


def _validator(tp: Any, lo: float, hi: float) -> Validator:
    if tp is float:
        return _check_float(lo, hi)
    if tp is int:
        return _check_int(lo, hi)
    if tp is bool:
        return _check_bool
    if tp is str:
        return _check_str
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        if args[0] is float:
            return _check_floats(lo, hi)
        return _check_seq(_validator(args[0], lo, hi))
    if origin is dict:
        return _check_map
    if origin in (typing.Union, types.UnionType):
        return _check_scalar
    raise TypeError(f"unsupported message field type {tp!r}")


class Message:
    """Base of all message bodies. Subclasses are frozen dataclasses declared with ``kind=``."""

    kind: ClassVar[str] = ""
    _validators: ClassVar[tuple[Validator, ...]] = ()
    _fields: ClassVar[tuple[str, ...]] = ()

    def values(self) -> list[Any]:
        return [getattr(self, f) for f in self._fields]


KINDS: dict[str, type[Message]] = {}
M = typing.TypeVar("M", bound=Message)


@typing.dataclass_transform(frozen_default=True, field_specifiers=(dataclasses.field, rng))
def message(kind: str) -> Callable[[type[M]], type[M]]:
    """Register a message class under ``kind`` and derive its validators from its annotations."""

    def wrap(cls: type[M]) -> type[M]:
        dc: Any = dataclass(frozen=True, slots=True)(cls)
        hints = typing.get_type_hints(dc)
        validators = []
        names = []
        for f in dataclasses.fields(dc):
            lo, hi = f.metadata.get("range", (-math.inf, math.inf))
            validators.append(_validator(hints[f.name], lo, hi))
            names.append(f.name)
        dc.kind = kind
        dc._validators = tuple(validators)
        dc._fields = tuple(names)
        if kind in KINDS:
            raise TypeError(f"message kind {kind!r} registered twice")
        KINDS[kind] = dc
        return dc

    return wrap


# ---------------------------------------------------------------------------------------------
# The message kinds. Geometry is in the robot frame (x forward, y left, angles CCW) unless a
# field says otherwise; distances in metres, angles in radians, times in bus-clock seconds.

PI = math.pi


@message("clock")
class Clock(Message):
    """Bus time published by a simulator; ``speed`` is sim seconds per wall second."""

    t: float = rng(0.0)
    speed: float = rng(1e-3, 1e4)


@message("sonar")
class Sonar(Message):
    """One frame of the sonar ring: ``ranges[i]`` is the nearest echo in sonar i's cone.

    Sonar i points at ``angle0 + i * 2π/n``; a reading equal to ``max_range`` means no echo.
    """

    ranges: tuple[float, ...] = rng(0.0, 100.0)
    max_range: float = rng(0.0, 100.0)
    angle0: float = rng(-PI, PI)


@message("odometry")
class Odometry(Message):
    """Dead-reckoned pose from the shaft encoders (odometry frame), path length and velocities."""

    x: float = rng(-1e6, 1e6)
    y: float = rng(-1e6, 1e6)
    theta: float = rng(-1e6, 1e6)
    s: float = rng(0.0, 1e9)
    v: float = rng(-100.0, 100.0)
    w: float = rng(-100.0, 100.0)


@message("encoders")
class Encoders(Message):
    """Cumulative shaft-encoder ticks of the left and right wheels."""

    left: int = rng(-(2**62), 2**62)
    right: int = rng(-(2**62), 2**62)


@message("bump")
class Bump(Message):
    """Contact sensor: ``active`` while the robot touches something."""

    active: bool


@message("force")
class Force(Message):
    """A force (or attractive) vector in the robot frame."""

    x: float = rng(-1e6, 1e6)
    y: float = rng(-1e6, 1e6)


@message("heading")
class Heading(Message):
    """A motion command: turn by ``angle`` (robot frame at sending time), then travel ``distance``."""

    angle: float = rng(-PI - 1e-9, PI + 1e-9)
    distance: float = rng(0.0, 1e3)


@message("distance")
class Distance(Message):
    """TURN's hand-over to FORWARD: travel this far straight ahead (0 stops)."""

    d: float = rng(0.0, 1e3)


@message("halt")
class Halt(Message):
    """COLLIDE's halt: while present, no forward motion."""

    active: bool


@message("velocity")
class Velocity(Message):
    """A motor command: forward speed ``v`` [m/s] and turn rate ``w`` [rad/s]."""

    v: float = rng(-100.0, 100.0)
    w: float = rng(-100.0, 100.0)


@message("busy")
class Busy(Message):
    """Whether a motor module (or the robot as a whole) is busy."""

    busy: bool


@message("motion")
class Motion(Message):
    """Motion actually made since the last report, in the robot frame at the start of it."""

    dx: float = rng(-1e4, 1e4)
    dy: float = rng(-1e4, 1e4)
    dtheta: float = rng(-1e4, 1e4)


@message("goal")
class Goal(Message):
    """A place relative to the robot: bearing ``angle`` and ``distance`` (a freeway, a door, a goal)."""

    angle: float = rng(-PI - 1e-9, PI + 1e-9)
    distance: float = rng(0.0, 1e4)


@message("signal")
class Signal(Message):
    """A bare event on a wire (look now, stop, inhibit, reset) with an optional value."""

    value: float = rng(-1e9, 1e9)


@message("estop")
class EStop(Message):
    """Emergency stop: while active the hardware adapter commands zero velocity."""

    active: bool


@message("rewire")
class Rewire(Message):
    """The system running on the bus changed (a layer was attached or taken down): re-route to it.

    ``system`` is a wiring file path (or name) that every process can load on its own host.
    """

    system: str


@message("status")
class Status(Message):
    """A process's heartbeat: who and where it is, its state and its counters."""

    module: str
    node: str
    host: str
    pid: int = rng(0, 2**31)
    started: float = rng(0.0)
    state: str
    counters: dict[str, float]


@message("wires")
class Wires(Message):
    """A mediator's view of the wires it mediates: one row per mediated input.

    Each row: sink, winner (source currently in control, "" if none), time left of the winner's
    hold [s], passed, suppressed, inhibited, dropped.
    """

    host: str
    rows: tuple[tuple[str | int | float, ...], ...]


# ---------------------------------------------------------------------------------------------


def encode(msg: Message, header: Header) -> bytes:
    """Serialise a message with its header."""
    data = [msg.kind, header.src, header.seq, header.stamp, header.boot, *msg.values()]
    out: bytes = msgpack.packb(data, use_bin_type=True)
    return out


_check_src = _check_str
_check_hseq = _check_int(0, 2**63 - 1)
_check_stamp = _check_float(-1e12, 1e12)
_check_boot = _check_int(0, 2**64 - 1)


def decode(payload: bytes | bytearray | memoryview) -> tuple[Header, Message]:
    """Parse and validate a payload; raise MessageError with the reason if it is not a valid message."""
    if len(payload) > MAX_PAYLOAD:
        raise MessageError(f"payload of {len(payload)} bytes (max {MAX_PAYLOAD})")
    try:
        data = msgpack.unpackb(payload, raw=False, strict_map_key=True, use_list=True)
    except Exception as err:  # msgpack raises several unrelated types on garbage
        raise MessageError(f"not msgpack: {err}") from err
    if not isinstance(data, list) or len(data) < 5:
        raise MessageError("not a subsume message (expected [kind, src, seq, stamp, boot, ...])")
    kind = data[0]
    cls = KINDS.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise MessageError(f"unknown message kind {kind!r}")
    fields = data[5:]
    if len(fields) != len(cls._validators):
        raise MessageError(f"{kind}: expected {len(cls._validators)} fields, got {len(fields)}")
    try:
        header = Header(_check_src(data[1]), _check_hseq(data[2]), _check_stamp(data[3]), _check_boot(data[4]))
        values = [check(v) for check, v in zip(cls._validators, fields)]  # noqa: B905 - lengths checked above
    except MessageError as err:
        raise MessageError(f"{kind}: {err}") from None
    return header, cls(*values)
