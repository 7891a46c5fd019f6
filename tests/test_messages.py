"""The wire format: every kind round-trips; anything else is a MessageError, never another exception."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import typing

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from subsume.bus.messages import KINDS, MAX_PAYLOAD, Force, Header, Message, Odometry, Sonar, decode, encode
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
    hints = typing.get_type_hints(cls)
    fields = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        lo, hi = f.metadata.get("range", (-math.inf, math.inf))
        fields[f.name] = _strategy(hints[f.name], lo, hi)
    return st.builds(cls, **fields)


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
