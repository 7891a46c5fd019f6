"""Suppression and inhibition semantics: tables of timelines, and Hypothesis against a reference model."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from subsume.bus.mediation import INHIBITED, PASSED, SUPPRESSED, MediatedInput, SeqFilter
from subsume.bus.messages import Header


def wire() -> MediatedInput:
    # runaway.heading into turn, suppressed by avoid (T=0.5), itself outranked by a level-2 suppressor (T=1)
    return MediatedInput.build("turn.heading", "runaway.heading", [("avoid.heading", 0.5), ("l2.heading", 1.0)])


def test_suppression_timeline() -> None:
    w = wire()
    table = [
        (0.0, "runaway.heading", PASSED),
        (0.1, "avoid.heading", PASSED),
        (0.2, "runaway.heading", SUPPRESSED),  # within T of avoid
        (0.59, "runaway.heading", SUPPRESSED),
        (0.61, "runaway.heading", PASSED),  # avoid silent for T: control reverts by itself
        (1.0, "l2.heading", PASSED),
        (1.1, "avoid.heading", SUPPRESSED),  # a higher layer holds the wire
        (1.5, "runaway.heading", SUPPRESSED),  # avoid's own (suppressed) message still holds runaway off
        (1.9, "avoid.heading", SUPPRESSED),
        (2.01, "avoid.heading", PASSED),
        (2.3, "runaway.heading", SUPPRESSED),
        (2.52, "runaway.heading", PASSED),
    ]
    for t, src, fate in table:
        assert w.offer(src, t) == fate, (t, src)
    assert (w.passed, w.suppressed) == (6, 6)


def test_inhibition_blocks_output_and_its_power_to_suppress() -> None:
    w = wire()
    w.inhibit("avoid.heading", 1.0, now=0.0)
    assert w.offer("avoid.heading", 0.5) == INHIBITED
    assert w.offer("runaway.heading", 0.6) == PASSED  # an inhibited output transmits nothing: no suppression
    assert w.offer("avoid.heading", 1.01) == PASSED
    who, left = w.controller(1.2)
    assert who == "avoid.heading" and abs(left - 0.31) < 1e-9


def test_controller_reports_holder_and_time_left() -> None:
    w = wire()
    assert w.controller(0.0) == ("runaway.heading", 0.0)
    w.offer("l2.heading", 2.0)
    who, left = w.controller(2.25)
    assert who == "l2.heading" and abs(left - 0.75) < 1e-9
    assert w.controller(3.5) == ("runaway.heading", 0.0)


def reference(events: list[tuple[float, int, str]], Ts: list[float | None]) -> list[str]:
    """Brute force: a message from source i passes unless inhibited, or a higher j sent within T_j."""
    out = []
    sent: list[list[float]] = [[] for _ in Ts]  # times of non-inhibited messages per source
    inhib: list[list[tuple[float, float]]] = [[] for _ in Ts]
    for t, i, what in events:
        if what.startswith("inhibit"):
            inhib[i].append((t, float(what.split(":")[1])))
            out.append("-")
            continue
        if any(t0 <= t < t0 + T for t0, T in inhib[i]):
            out.append(INHIBITED)
            continue
        sent[i].append(t)
        blocked = any(
            Ts[j] is not None and any(t0 <= t < t0 + Ts[j] for t0 in sent[j])  # type: ignore[operator]
            for j in range(i + 1, len(Ts))
        )
        out.append(SUPPRESSED if blocked else PASSED)
    return out


events = st.lists(
    st.tuples(
        st.floats(0.0, 0.8, allow_nan=False),
        st.integers(0, 2),
        st.sampled_from(["msg", "msg", "msg", "inhibit:0.3", "inhibit:1.0"]),
    ),
    max_size=40,
)


@settings(max_examples=400, deadline=None)
@given(events, st.floats(0.05, 2.0), st.floats(0.05, 2.0))
def test_random_timelines_match_the_reference_model(evs: list[tuple[float, int, str]], T1: float, T2: float) -> None:
    # turn gaps into a non-decreasing timeline
    timeline, t = [], 0.0
    for dt, i, what in evs:
        t += dt
        timeline.append((t, i, what))
    srcs = ["orig", "s1", "s2"]
    w = MediatedInput.build("x.in", "orig", [("s1", T1), ("s2", T2)])
    got = []
    for t, i, what in timeline:
        if what.startswith("inhibit"):
            w.inhibit(srcs[i], float(what.split(":")[1]), t)
            got.append("-")
        else:
            got.append(w.offer(srcs[i], t))
    assert got == reference(timeline, [None, T1, T2])


def test_seq_filter_drops_duplicates_and_reordering_but_accepts_a_restart() -> None:
    f = SeqFilter()
    h = lambda seq, boot=1: Header("m", seq, 0.0, boot)  # noqa: E731
    assert [f.accept(h(s)) for s in (0, 1, 1, 3, 2, 4)] == [True, True, False, True, False, True]
    assert f.accept(h(0, boot=2))  # the source restarted: a new boot starts from 0
    assert not f.accept(h(0, boot=2))
    assert f.dropped == 3
