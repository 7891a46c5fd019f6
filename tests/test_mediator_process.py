"""The mediator as a real process on Zenoh: suppression, reversion when the suppressor goes silent,
malformed messages that never change the winner, and a restart of the mediator itself."""

from __future__ import annotations

import threading
import time

import msgpack
from conftest import Inbox, Procs
from test_runtime import wait_alive

from subsume.bus import keys
from subsume.bus.messages import Header, Heading, encode
from subsume.bus.session import Bus

RUNAWAY = keys.out("robot", "runaway", "heading")
AVOID = keys.out("robot", "avoid", "heading")
SINK = keys.mediated("robot", "turn", "heading")
T = 0.5  # the wander layer's time constant on turn.heading


class Talker(threading.Thread):
    """Publishes a source's headings at 50 Hz, stamped with wall time, until told to stop."""

    def __init__(self, bus: Bus, key: str, src: str, angle: float) -> None:
        super().__init__(daemon=True)
        self.bus, self.key, self.src, self.angle = bus, key, src, angle
        self.halt = threading.Event()
        self.seq = 0
        self.last = 0.0

    def run(self) -> None:
        while not self.halt.wait(0.02):
            self.last = time.time()
            self.bus.put(self.key, encode(Heading(self.angle, 1.0), Header(self.src, self.seq, self.last, 1)))
            self.seq += 1


def senders(box: Inbox) -> list[tuple[float, str, float]]:
    return [(h.stamp, h.src, t) for t, h, _ in box.items]  # type: ignore[attr-defined]


def test_suppression_then_reversion_through_real_processes(router: Procs, bus: Bus) -> None:
    router.start("mediator", "--system", "wander", "--clock", "wall")
    assert wait_alive(bus, "mediator@robot")
    box = Inbox()
    bus.subscribe(SINK, box)
    low = Talker(bus, RUNAWAY, "runaway", 0.1)
    low.start()
    try:
        assert box.wait(lambda items: len(items) >= 5), "original source never passed"
        high = Talker(bus, AVOID, "avoid", 0.2)
        high.start()
        assert box.wait(lambda items: sum(1 for _, h, _ in items if h.src == "avoid") >= 25)  # type: ignore[attr-defined]
        high.halt.set()
        high.join()
        stopped = high.last
        # control reverts by itself once avoid has been silent for T
        assert box.wait(lambda items: items[-1][1].src == "runaway" and items[-1][1].stamp > stopped + T, 5.0)  # type: ignore[attr-defined]
    finally:
        low.halt.set()
        low.join()
    rows = senders(box)
    first_avoid = min(s for s, src, _ in rows if src == "avoid")
    # while avoid held the wire (from its first message to T after its last), no runaway message passed
    leaked = [s for s, src, _ in rows if src == "runaway" and first_avoid + 0.05 < s < stopped + T - 0.05]
    assert leaked == []
    r = router.run("wires")
    assert "turn.heading" in r.stdout and "runaway.heading" in r.stdout


def test_malformed_messages_never_suppress_and_a_restarted_mediator_recovers(router: Procs, bus: Bus) -> None:
    med = router.start("mediator", "--system", "wander", "--clock", "wall")
    assert wait_alive(bus, "mediator@robot")
    box = Inbox()
    bus.subscribe(SINK, box)
    low = Talker(bus, RUNAWAY, "runaway", 0.1)
    low.start()
    try:
        assert box.wait(lambda items: len(items) >= 5)
        garbage = [b"", b"\x93\x01\x02", msgpack.packb(["heading", "avoid", 0, 0.0, 0, float("inf"), 1.0])]
        garbage.append(msgpack.packb(["force", "avoid", 0, 0.0, 0, 1.0, 1.0]))  # wrong kind for the wire
        for _ in range(20):
            for g in garbage:
                bus.put(AVOID, g)
        n = len(box.items)
        assert box.wait(lambda items: len(items) >= n + 20)
        assert all(h.src == "runaway" for _, h, _ in box.items)  # type: ignore[attr-defined]
        # the mediator dies: the wire goes quiet; a new one carries on
        router.stop(med)
        router.start("mediator", "--system", "wander", "--clock", "wall")
        assert wait_alive(bus, "mediator@robot")
        n = len(box.items)
        assert box.wait(lambda items: len(items) >= n + 10)
    finally:
        low.halt.set()
        low.join()
