"""Typed messages and their msgpack wire format.

Every message on a subsume key is one msgpack array::

    [kind, src, seq, stamp, boot, field1, field2, ...]

``kind`` names the message class, ``src`` the module that sent it, ``seq`` counts that module's
messages on that port from 0, ``stamp`` is the sender's bus-clock time, and ``boot`` is a random number
drawn once per process start, so a receiver can tell a restarted sender (seq back at 0) from a replay.

Decoding validates everything: array shape, known kind, field types, finite numbers and ranges. Any
failure is a :class:`~subsume.errors.MessageError`; receivers count it as a drop and carry on. Nothing
here knows Zenoh: the codec is plain bytes in, typed objects out.

Each kind gets a decoder generated from its annotations when it is registered (as ``dataclasses``
and ``namedtuple`` generate their methods): one flat function of type-identity checks and chained
comparisons, no calls per field. A module process decodes each message after sleeping while others
ran, with its caches cold, and there every call and every distinct C function costs: the generic
validators took 42 µs per message cold (4.8 warm), the generated decoder 22 µs with msgpack, then
less as messages became tuples. It accepts a strict subset of what the generic validators accept;
anything it does not accept at once goes to them, so an error is found and worded in one place, and
an int in a float field is still converted there.
"""

from __future__ import annotations

import collections
import dataclasses
import inspect
import math
import threading
import types
import typing
from collections.abc import Callable, Iterator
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
    # one chained comparison: NaN fails it; x - x is 0.0 only for a finite x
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
        for x in v:  # finds the culprit, and lets ints through (all-float messages take the generated decoder)
            if type(x) is not float or not (lo <= x <= hi and x - x == 0.0):
                if type(x) is int and lo <= x <= hi:
                    continue
                raise _bad_number(x, lo, hi)
        return tuple(map(float, v))

    return check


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


@dataclasses.dataclass(frozen=True)
class FieldSpec:
    """One field of a message kind: its name, type and the range a number in it must lie in."""

    name: str
    type: Any
    lo: float = -math.inf
    hi: float = math.inf


class Message:
    """Base of all message bodies, declared like frozen dataclasses under ``@message(kind)``.

    At run time each kind is an immutable tuple of its fields with named accessors (a named tuple
    that compares equal only to its own kind): one C call builds one, where a frozen dataclass runs
    an ``__init__`` that sets each field through ``object.__setattr__`` — measured with cold caches,
    building a decoded message took 3.9 µs that way and 1.5 this way.
    """

    __slots__ = ()
    kind: ClassVar[str] = ""
    _validators: ClassVar[tuple[Validator, ...]] = ()
    _fields: ClassVar[tuple[str, ...]] = ()
    _specs: ClassVar[tuple[FieldSpec, ...]] = ()

    if typing.TYPE_CHECKING:

        def __iter__(self) -> Iterator[Any]: ...


KINDS: dict[str, type[Message]] = {}
M = typing.TypeVar("M", bound=Message)


def _same_kind_eq(self: tuple[Any, ...], other: object) -> bool:
    return type(self) is type(other) and tuple.__eq__(self, other)


def _same_kind_ne(self: tuple[Any, ...], other: object) -> bool:
    return not _same_kind_eq(self, other)


def _kind_hash(self: Message) -> int:
    return hash((self.kind, tuple(self)))


@typing.dataclass_transform(frozen_default=True, field_specifiers=(dataclasses.field, rng))
def message(kind: str) -> Callable[[type[M]], type[M]]:
    """Register a message class under ``kind``: build its tuple type and derive its validators and
    its generated decoder from its annotations."""

    def wrap(cls: type[M]) -> type[M]:
        hints = typing.get_type_hints(cls)
        specs = []
        for name in inspect.get_annotations(cls):  # this class's own, in order
            default = cls.__dict__.get(name)
            if default is not None and not isinstance(default, dataclasses.Field):
                raise TypeError(f"{cls.__name__}.{name}: message fields take no defaults, only rng(lo, hi)")
            lo, hi = (
                default.metadata.get("range", (-math.inf, math.inf)) if default is not None else (-math.inf, math.inf)
            )
            specs.append(FieldSpec(name, hints[name], lo, hi))
        names = [s.name for s in specs]
        namespace = {k: v for k, v in cls.__dict__.items() if k not in names and k not in ("__dict__", "__weakref__")}
        namespace.update(
            __slots__=(),
            __eq__=_same_kind_eq,
            __ne__=_same_kind_ne,
            __hash__=_kind_hash,
            kind=kind,
            _specs=tuple(specs),
            _validators=tuple(_validator(s.type, s.lo, s.hi) for s in specs),
        )
        base = collections.namedtuple(f"{cls.__name__}Fields", names)  # type: ignore[misc]
        made: Any = type(cls.__name__, (base, *cls.__bases__), namespace)
        if kind in KINDS:
            raise TypeError(f"message kind {kind!r} registered twice")
        KINDS[kind] = made
        fast = _generate_decoder(made)
        if fast is not None:
            _FAST[kind] = fast
        return typing.cast(type[M], made)

    return wrap


#: Generated decoders by kind: the wire array -> (header, message), or None to leave it to the
#: generic validators (which then accept it, converting, or raise the reason).
_FAST: dict[str, Callable[[list[Any]], tuple[Header, Message] | None]] = {}


def _range_test(v: str, lo: float, hi: float) -> str:
    """A chained comparison that only a finite number in [lo, hi] passes (NaN fails every comparison;
    ``v - v`` is 0.0 only for a finite v, needed where a bound is infinite)."""
    chain = [v]
    if math.isfinite(lo):
        chain.insert(0, repr(lo))
    if math.isfinite(hi):
        chain.append(repr(hi))
    tests = [" <= ".join(chain)] if len(chain) > 1 else []
    if not (math.isfinite(lo) and math.isfinite(hi)):
        tests.append(f"{v} - {v} == 0.0")
    return " and ".join(tests)


def _generate_decoder(cls: type[Message]) -> Callable[[list[Any]], tuple[Header, Message] | None] | None:
    """A flat decoder for kinds whose fields are numbers, bools, strings and float lists; None for
    the others (maps, mixed rows: the heartbeat and the mediator's table, off the hot path)."""
    n = len(cls._specs)
    names = [f"f{i}" for i in range(n)]
    lines = [
        "def fast(d):",
        f"    if len(d) != {5 + n} or d[0] != {cls.kind!r}:",
        "        return None",
        f"    _, s, q, t, b{''.join(', ' + x for x in names)} = d",
        f"    if type(s) is not str or len(s) > {_MAX_STR} or type(q) is not int or not 0 <= q <= {2**63 - 1}:",
        "        return None",
        f"    if type(t) is not float or not -1e12 <= t <= 1e12 or type(b) is not int or not 0 <= b <= {2**64 - 1}:",
        "        return None",
    ]
    for x, spec in zip(names, cls._specs, strict=True):
        tp, lo, hi = spec.type, spec.lo, spec.hi
        if tp is float:
            lines += [f"    if type({x}) is not float or not ({_range_test(x, lo, hi)}):", "        return None"]
        elif tp is int:
            lo_i, hi_i = (int(lo) if math.isfinite(lo) else -(2**64)), (int(hi) if math.isfinite(hi) else 2**64)
            lines += [f"    if type({x}) is not int or not {lo_i} <= {x} <= {hi_i}:", "        return None"]
        elif tp is bool:
            lines += [f"    if type({x}) is not bool:", "        return None"]
        elif tp is str:
            lines += [f"    if type({x}) is not str or len({x}) > {_MAX_STR}:", "        return None"]
        elif tp == tuple[float, ...]:
            lines += [
                f"    if type({x}) is not list or len({x}) > {_MAX_SEQ}:",
                "        return None",
                f"    for v in {x}:",
                f"        if type(v) is not float or not ({_range_test('v', lo, hi)}):",
                "            return None",
                f"    {x} = tuple({x})",
            ]
        else:
            return None
    lines.append(f"    return new(Header, (s, q, t, b)), new(cls, ({''.join(x + ', ' for x in names)}))")
    ns: dict[str, Any] = {"cls": cls, "Header": Header, "new": tuple.__new__}
    exec("\n".join(lines) + "\n", ns)  # source built here from the annotations
    return ns["fast"]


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

    def bearing(self, i: int) -> float:
        """Where sonar ``i`` points, in the robot frame [rad] (not wrapped)."""
        return self.angle0 + i * 2 * math.pi / len(self.ranges)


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
    """TURN's hand-over to FORWARD: travel this far straight ahead, or in reverse if negative (0 stops)."""

    d: float = rng(-1e3, 1e3)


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
    """A process's heartbeat: who and where it is (the deployment's host and the machine), its state
    and its counters."""

    module: str
    node: str
    host: str  # the host of the deployment it runs as ("robot" without one)
    machine: str  # the machine's hostname
    pid: int = rng(0, 2**31)
    started: float = rng(0.0)
    state: str
    counters: dict[str, float]
    sched: str  # "rt 10" for a real-time process (subsume.realtime), "" otherwise
    deployment: str  # "SYSTEM_FILE MANIFEST" of a deployment (so a tool can tell who is missing), or ""


@message("wires")
class Wires(Message):
    """A mediator's view of the wires it mediates: one row per mediated input.

    Each row: sink, winner (source currently in control, "" if none), time left of the winner's
    hold [s], passed, suppressed, inhibited, dropped.
    """

    host: str
    rows: tuple[tuple[str | int | float, ...], ...]


@message("journal")
class Journal(Message):
    """One step of a module, as its runner took it (only while a run is recorded): the bus time it
    stepped at, whether a reset came first, whether its outputs were inhibited, and the messages new
    on its ports, one row each: port, sender, sequence number. With these, ``replay --into`` gives
    the module exactly what it had, when it had it."""

    now: float
    reset: bool
    inhibited: bool
    inputs: tuple[tuple[str | int, ...], ...]


# ---------------------------------------------------------------------------------------------


_unpackb = msgpack.unpackb
_packer = msgpack.Packer(use_bin_type=True)  # one, reused: packb makes (and frees) a packer per call
_packer_lock = threading.Lock()  # a Packer is not thread-safe; Zenoh threads and the loop all encode


def encode(msg: Message, header: Header) -> bytes:
    """Serialise a message with its header (from any thread)."""
    data = (msg.kind, *header, *msg)
    with _packer_lock:
        out: bytes = _packer.pack(data)
    return out


class Encoder:
    """Serialises messages with a packer of its own, for one thread or for callers that already hold
    one lock (a module's step): that saves :func:`encode`'s lock, 3 µs per message with cold caches."""

    def __init__(self) -> None:
        self._pack = msgpack.Packer(use_bin_type=True).pack

    def __call__(self, msg: Message, src: str, seq: int, stamp: float, boot: int) -> bytes:
        out: bytes = self._pack((msg.kind, src, seq, stamp, boot, *msg))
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
        data = _unpackb(payload)  # msgpack >= 1.0 defaults: raw=False, strict_map_key=True, use_list=True
    except Exception as err:  # msgpack raises several unrelated types on garbage
        raise MessageError(f"not msgpack: {err}") from err
    if type(data) is list and data and type(data[0]) is str:
        fast = _FAST.get(data[0])
        if fast is not None:
            got = fast(data)
            if got is not None:
                return got
    return decode_checked(data)


def decode_as(payload: bytes | bytearray | memoryview, kind: type[M]) -> tuple[Header, Message]:
    """:func:`decode` for a receiver that takes ``kind``: the same answer, in fewer steps when the
    payload is a valid ``kind`` (a module's input path; 2 µs less per message with cold caches)."""
    fast = _FAST.get(kind.kind)
    if fast is not None and len(payload) <= MAX_PAYLOAD:
        try:
            data = _unpackb(payload)
        except Exception:  # garbage: decode() says why
            data = None
        if type(data) is list:
            got = fast(data)
            if got is not None:
                return got
    return decode(payload)


def decode_checked(data: Any) -> tuple[Header, Message]:
    """The generic validators on an unpacked payload: the reference the generated decoders must agree with."""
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


def _json_type(t: Any, lo: float, hi: float) -> dict[str, Any]:
    origin, args = typing.get_origin(t), typing.get_args(t)
    if t is bool:
        return {"type": "boolean"}
    if t in (int, float):
        out: dict[str, Any] = {"type": "integer" if t is int else "number"}
        if math.isfinite(lo):
            out["minimum"] = lo
        if math.isfinite(hi):
            out["maximum"] = hi
        return out
    if t is str:
        return {"type": "string"}
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return {"type": "array", "items": _json_type(args[0], lo, hi)}
        return {"type": "array", "prefixItems": [_json_type(a, lo, hi) for a in args]}
    if origin is dict:
        return {"type": "object", "additionalProperties": _json_type(args[1], lo, hi)}
    if origin in (typing.Union, types.UnionType):
        return {"anyOf": [_json_type(a, lo, hi) for a in args]}
    return {}


def json_schema(kind: str) -> dict[str, Any]:
    """The JSON schema of one kind's wire form: the msgpack array ``[kind, src, seq, stamp, boot,
    field, ...]`` (for recordings: every field with its name, type and range)."""
    cls = KINDS[kind]
    head = [
        {"const": kind, "title": "kind"},
        {"type": "string", "title": "src"},
        {"type": "integer", "title": "seq"},
        {"type": "number", "title": "stamp (bus clock, s)"},
        {"type": "integer", "title": "boot"},
    ]
    fields = [{"title": s.name, **_json_type(s.type, s.lo, s.hi)} for s in cls._specs]
    return {"title": cls.__name__, "type": "array", "prefixItems": head + fields, "items": False}


def peek_kind(payload: bytes) -> tuple[str | None, float | None]:
    """A payload's kind and bus-clock stamp without validating the rest; (None, None) if it is not
    the wire form at all (a recorder keeps it anyway, and counts it)."""
    try:
        data = _unpackb(payload)
    except Exception:  # msgpack raises several kinds on garbage: all mean "not ours"
        return None, None
    if not isinstance(data, list) or len(data) < 5 or not isinstance(data[0], str):
        return None, None
    stamp = data[3]
    return data[0], float(stamp) if isinstance(stamp, (int, float)) and not isinstance(stamp, bool) else None
