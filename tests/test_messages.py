"""The wire format: every kind round-trips; anything else is a MessageError, never another exception."""

from __future__ import annotations

import contextlib
import functools
import math
import typing

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from subsume.bus.messages import (
    KINDS,
    MAX_PAYLOAD,
    Force,
    Header,
    Message,
    Odometry,
    Sonar,
    Velocity,
    decode,
    decode_as,
    decode_checked,
    encode,
)
from subsume.errors import MessageError


def _strategy(tp: object, lo: float, hi: float) -> st.SearchStrategy[object]:
    if tp is float:
        lo2 = max(lo, -1e6)
        hi2 = min(hi, 1e6)
        return st.floats(lo2, hi2, allow_nan=False, allow_infinity=False)
    if tp is int:
        return st.integers(int(max(lo, -(2**40))), int(min(hi, 2**40)))
    if tp is bool:
        return st.booleans()
    if tp is str:
        return st.text(max_size=20)
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is tuple:
        return st.lists(_strategy(args[0], lo, hi), max_size=12).map(tuple)
    if origin is dict:
        return st.dictionaries(st.text(max_size=8), st.floats(-1e6, 1e6, allow_nan=False), max_size=5)
    return st.one_of(st.integers(-100, 100), st.text(max_size=5), st.floats(-1e3, 1e3, allow_nan=False))


def message_strategy(cls: type[Message]) -> st.SearchStrategy[Message]:
    return st.builds(cls, **{f.name: _strategy(f.type, f.lo, f.hi) for f in cls._specs})


headers = st.builds(
    Header,
    st.text(max_size=30),
    st.integers(0, 2**62),
    st.floats(0, 1e9, allow_nan=False),
    st.integers(0, 2**63),
)


@pytest.mark.parametrize("kind", sorted(KINDS))
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_every_kind_round_trips(kind: str, data: st.DataObject) -> None:
    msg = data.draw(message_strategy(KINDS[kind]))
    hdr = data.draw(headers)
    h2, m2 = decode(encode(msg, hdr))
    assert h2 == hdr
    assert m2 == msg
    assert type(m2) is KINDS[kind]


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=300))
def test_arbitrary_bytes_give_message_error_or_a_valid_message(payload: bytes) -> None:
    with contextlib.suppress(MessageError):
        decode(payload)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.one_of(st.none(), st.booleans(), st.integers(-(2**63), 2**64 - 1), st.floats(), st.text(max_size=5)),
        max_size=10,
    )
)
def test_wrong_shapes_give_message_error(items: list[object]) -> None:
    payload = msgpack.packb(["force", *items])
    with contextlib.suppress(MessageError):
        decode(payload)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_numbers_are_rejected(bad: float) -> None:
    payload = msgpack.packb(["force", "x", 0, 0.0, 0, bad, 1.0])
    with pytest.raises(MessageError, match="non-finite"):
        decode(payload)


def test_out_of_range_and_wrong_types_are_rejected() -> None:
    ok = encode(Odometry(0, 0, 0, 1.0, 0, 0), Header("a", 0, 0.0))
    assert decode(ok)[1].s == 1.0
    with pytest.raises(MessageError, match="outside"):
        decode(msgpack.packb(["odometry", "a", 0, 0.0, 0, 0, 0, 0, -1.0, 0, 0]))
    with pytest.raises(MessageError, match="expected a number"):
        decode(msgpack.packb(["force", "a", 0, 0.0, 0, "1", 1.0]))
    with pytest.raises(MessageError, match="expected a number"):
        decode(msgpack.packb(["force", "a", 0, 0.0, 0, True, 1.0]))
    with pytest.raises(MessageError, match="unknown message kind"):
        decode(msgpack.packb(["teleport", "a", 0, 0.0, 0]))
    with pytest.raises(MessageError, match="expected 2 fields"):
        decode(msgpack.packb(["force", "a", 0, 0.0, 0, 1.0]))


def test_oversize_payloads_are_dropped_before_decoding() -> None:
    big = encode(Sonar(tuple([1.0] * 4000), 6.0, 0.0), Header("a", 0, 0.0)) * 2
    assert len(big) > MAX_PAYLOAD
    with pytest.raises(MessageError, match="payload of"):
        decode(big)
    assert decode(encode(Force(1, 2), Header("a", 0, 0.0)))[1] == Force(1, 2)


_AWKWARD = [math.nan, math.inf, -math.inf, True, False, None, 2**63, -1, 0, 1e300, -1e300, "", "x" * 257, [], {}]
_awkward = st.one_of(
    st.sampled_from(_AWKWARD),
    st.integers(-(2**63), 2**64 - 1),  # all msgpack can carry
    st.floats(),
    st.floats(-200, 200),
    st.text(max_size=3),
    st.text(min_size=250, max_size=260),
)


@st.composite
def _near_valid(draw: st.DrawFn, kind: str) -> list[object]:
    """The wire array of a valid ``kind`` message with up to two items (or items of a list field) made
    awkward: a wrong type, NaN, out of range, an int where a float belongs, too long a string."""
    wire: list[object] = msgpack.unpackb(encode(draw(message_strategy(KINDS[kind])), draw(headers)), raw=False)
    for _ in range(draw(st.integers(0, 2))):
        i = draw(st.integers(1, len(wire) - 1))
        item = wire[i]
        if isinstance(item, list) and item and draw(st.booleans()):
            item[draw(st.integers(0, len(item) - 1))] = draw(_awkward)
        elif isinstance(item, float) and draw(st.booleans()):
            wire[i] = int(item) if abs(item) < 2**62 else item  # an int where a float belongs: converted
        else:
            wire[i] = draw(_awkward)
    if draw(st.integers(0, 9)) == 0:
        wire = wire[: draw(st.integers(0, len(wire)))] + draw(st.lists(_awkward, max_size=2))
    return wire


def _example(cls: type[Message]) -> Message:
    """A valid message of ``cls`` with every number inside its range."""

    def value(tp: object, lo: float, hi: float) -> object:
        mid = min(max(0.5, lo), hi)
        origin, args = typing.get_origin(tp), typing.get_args(tp)
        if origin is tuple:
            return (value(args[0], lo, hi), value(args[0], lo, hi))
        if origin is dict:
            return {"k": 1.0}
        return {float: mid, int: int(mid), bool: True, str: "s"}.get(tp, 1.5)  # type: ignore[call-overload]

    return cls(*(value(f.type, f.lo, f.hi) for f in cls._specs))


def _assert_agree(wire: list[object]) -> None:
    """decode, and decode_as for every kind, give what the generic validators give: the same message
    with the same field types, or a MessageError."""
    payload = msgpack.packb(wire, use_bin_type=True)
    decoders = [decode, *(functools.partial(decode_as, kind=k) for k in KINDS.values())]
    try:
        want = decode_checked(msgpack.unpackb(payload, raw=False))
    except MessageError:
        for dec in decoders:
            with pytest.raises(MessageError):
                dec(payload)
        return
    for dec in decoders:
        got = dec(payload)
        assert got == want
        assert [type(v) for v in got[1]] == [type(v) for v in want[1]]


@pytest.mark.parametrize("kind", sorted(KINDS))
@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_the_generated_decoder_agrees_with_the_generic_validators(kind: str, data: st.DataObject) -> None:
    _assert_agree(data.draw(_near_valid(kind)))


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_the_generated_decoder_agrees_on_every_item_made_awkward(kind: str) -> None:
    """Every header and field item, and the first item of a list field, replaced by each awkward value."""
    base = msgpack.unpackb(encode(_example(KINDS[kind]), Header("a", 1, 2.0, 3)), raw=False)
    for i in range(1, len(base)):
        for bad in _AWKWARD:
            wire = list(base)
            wire[i] = bad
            _assert_agree(wire)
            if isinstance(base[i], list):
                wire[i] = [bad, *base[i][1:]]
                _assert_agree(wire)


def test_messages_compare_equal_only_to_their_own_kind_and_are_immutable() -> None:
    assert Force(1.0, 2.0) == Force(1.0, 2.0)
    assert hash(Force(1.0, 2.0)) == hash(Force(1.0, 2.0))
    assert Force(1.0, 2.0) != Velocity(1.0, 2.0)  # the same numbers, another meaning
    assert Force(1.0, 2.0) != (1.0, 2.0)
    assert len({Force(1.0, 2.0), Velocity(1.0, 2.0)}) == 2
    with pytest.raises(AttributeError):
        Force(1.0, 2.0).x = 3.0  # type: ignore[misc]
    assert repr(Force(1.0, 2.0)) == "Force(x=1.0, y=2.0)"
    assert Force(y=2.0, x=1.0) == Force(1.0, 2.0)


def test_the_clock_key_takes_clock_ticks_only() -> None:
    """A tick that is malformed or of another kind cannot move time, and says why (a counted drop)."""
    from subsume.bus.clock import BusClock
    from subsume.bus.messages import Clock, Header, Heading, encode

    clock = BusClock("sim")
    assert clock.on_payload("k", encode(Heading(0.1, 1.0), Header("x", 0, 0.0))) == "heading message on the clock key"
    assert clock.on_payload("k", b"\xc1") is not None
    assert not clock.ready.is_set()
    assert clock.on_payload("k", encode(Clock(5.0, 1.0), Header("robot", 1, 0.0))) is None
    assert clock.ready.is_set() and clock.now() >= 5.0
