"""The hardware adapter with the sim backend, as a real process: clamping, rejection of bad commands,
e-stop, and zero velocity on shutdown (the watchdog is in the contract suite, for every backend)."""

from __future__ import annotations

import math
import threading

import msgpack
from conftest import Inbox, Procs
from test_runtime import wait_alive, wait_for_status

from subsume.bus import keys
from subsume.bus.messages import EStop, Header, Signal, Velocity, encode
from subsume.bus.session import Bus

FWD = keys.out("robot", "forward", "forward")
MOTORS = keys.out("robot", "robot", "motors")


class Driver(threading.Thread):
    def __init__(self, bus: Bus, v: float, w: float = 0.0, period: float = 0.05) -> None:
        super().__init__(daemon=True)
        self.bus, self.v, self.w, self.period = bus, v, w, period
        self.halt = threading.Event()
        self.seq = 0

    def run(self) -> None:
        while not self.halt.wait(self.period):
            self.bus.put(FWD, encode(Velocity(self.v, self.w), Header("forward", self.seq, 0.0, 3)))
            self.seq += 1


def adapter(procs: Procs, *extra: str):  # type: ignore[no-untyped-def]
    return procs.start("adapter", "--system", "level0", "--world", "jump", "--no-noise", *extra)


def test_commands_are_clamped_and_bad_ones_rejected(router: Procs, bus: Bus) -> None:
    adapter(router)
    assert wait_alive(bus, "robot")
    motors = Inbox()
    bus.subscribe(MOTORS, motors)
    d = Driver(bus, 5.0, -50.0)
    d.start()
    try:
        assert motors.wait(lambda items: any(m.v > 0 for _, _, m in items))  # type: ignore[attr-defined]
        for bad in (
            msgpack.packb(["velocity", "forward", 10**6, 0.0, 3, float("nan"), 0.0]),
            msgpack.packb(["velocity", "forward", 10**6 + 1, 0.0, 3, float("inf"), 0.0]),
            b"\xc1",
        ):
            bus.put(FWD, bad, block=True)  # each must arrive to be counted
        assert wait_for_status(bus, "robot", lambda s: s.counters["drops"] >= 3 and s.counters["clamped"] >= 1)
    finally:
        d.halt.set()
        d.join()
    for _, _, m in motors.items:
        assert isinstance(m, Velocity) and math.isfinite(m.v) and abs(m.v) <= 0.4 and abs(m.w) <= 2.0


def test_estop_and_zero_on_shutdown(router: Procs, bus: Bus) -> None:
    ad = adapter(router)
    assert wait_alive(bus, "robot")
    motors = Inbox()
    bus.subscribe(MOTORS, motors)
    d = Driver(bus, 0.3)
    d.start()
    try:
        assert motors.wait(lambda items: any(m.v == 0.3 for _, _, m in items))  # type: ignore[attr-defined]
        bus.put(keys.estop("robot"), encode(EStop(True), Header("test", 0, 0.0)), block=True)
        n = len(motors.items)
        assert motors.wait(lambda items: len(items) > n + 5 and all(m.v == 0 for _, _, m in items[-5:]))  # type: ignore[attr-defined]
        bus.put(keys.estop("robot"), encode(EStop(False), Header("test", 1, 0.0)), block=True)
        n = len(motors.items)
        assert motors.wait(lambda items: any(m.v == 0.3 for _, _, m in items[n:]))  # type: ignore[attr-defined]
        # a readable message of another kind is not an e-stop: a counted drop, the robot drives on;
        # an unreadable one is taken as an e-stop (the safe reading of a garbled stop button)
        bus.put(keys.estop("robot"), encode(Signal(1.0), Header("test", 2, 0.0)), block=True)
        assert wait_for_status(bus, "robot", lambda s: s.counters["drops"] >= 1 and s.counters["estops"] == 1)
        n = len(motors.items)
        assert motors.wait(lambda items: sum(1 for _, _, m in items[n:] if m.v == 0.3) >= 3)  # type: ignore[attr-defined]
        bus.put(keys.estop("robot"), b"\xc1 garbled", block=True)
        n = len(motors.items)
        assert motors.wait(lambda items: len(items) > n + 5 and all(m.v == 0 for _, _, m in items[-5:]))  # type: ignore[attr-defined]
        router.stop(ad)  # while the commands still come
    finally:
        d.halt.set()
        d.join()
    # the last word of an adapter that is shut down is zero velocity
    assert motors.wait(lambda items: items[-1][2].v == 0.0, 3.0)  # type: ignore[attr-defined]
    assert ad.returncode == 0


def test_sim_view_serves_the_world_and_the_live_pose(router: Procs, bus: Bus) -> None:
    import json
    import threading
    import urllib.request

    from conftest import free_port

    from subsume.sim import world
    from subsume.view import Viewer

    adapter(router)
    assert wait_alive(bus, "robot")
    viewer = Viewer(bus, "robot", world.load("jump"))
    port = free_port()
    server = viewer.serve(port)
    th = threading.Thread(target=server.serve_forever, daemon=True)
    th.start()
    try:
        page = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5).read().decode()
        assert "<svg" in page and page.count("<line") == 5  # the hall's four walls, and the heading marker
        state: dict = {}
        for _ in range(50):
            state = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/state", timeout=5).read())
            if state["pose"] and len(state["trail"]) > 3:
                break
            threading.Event().wait(0.1)  # polling the page as a browser does
        assert state["pose"] is not None and abs(state["pose"][0] - 1.0) < 0.01  # the jump world's start
        assert state["collisions"] == 0
    finally:
        server.shutdown()
        server.server_close()
