"""One contract for every motor base (as python-can runs one back-to-back suite per interface): the
same tests against the sim, a Create 2 emulator on a pty and ODrive emulators on a CAN hub — first the
backend itself, then the real adapter process in front of it.

- zero on close, and close twice;
- clamping to the base's limits, and non-finite commands rejected;
- the adapter's watchdog stops the device when motor commands stop;
- garbage, from the device and on the bus, is a counted drop and the robot keeps working.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import msgpack
import pytest
from conftest import Inbox, Procs, pump, until
from test_adapter import FWD, MOTORS, Driver
from test_runtime import wait_alive, wait_for_status

from subsume.bus.session import Bus
from subsume.hardware.base import MotorBase


@dataclass
class Rig:
    """A backend and the device behind it, as the contract sees them."""

    name: str
    make: Callable[[], MotorBase]
    speed: Callable[[], float | None]  # the forward speed the device executes now (None: ask the bus)
    adapter_args: list[str]
    device_garbage: Callable[[], None] | None = None
    garbage_counter: str = ""
    closers: list[Callable[[], None]] = field(default_factory=list)
    bases: list[MotorBase] = field(default_factory=list)

    def base(self) -> MotorBase:
        b = self.make()
        self.bases.append(b)
        return b


def _sim_rig(_tmp: Path) -> Rig:
    from subsume.hardware.simbase import SimBase
    from subsume.sim import world

    holder: list[SimBase] = []

    def make() -> MotorBase:
        holder.append(SimBase(world.load("jump")))
        return holder[-1]

    return Rig("sim", make, lambda: holder[-1].sim._cmd[0] if holder else None, ["--world", "jump", "--no-noise"])


def _create2_rig(tmp: Path) -> Rig:
    from subsume.hardware.create2 import Create2Base
    from subsume.hardware.emulate.create2 import Create2Emulator

    emu = Create2Emulator(str(tmp / "create2")).start()

    def garbage() -> None:
        emu.garbage(300)
        emu.corrupt(3)

    rig = Rig(
        "create2",
        lambda: Create2Base(emu.path),
        lambda: (emu.snapshot().left + emu.snapshot().right) / 2000.0,
        ["--backend", "create2", "--port", emu.path],
        garbage,
        "checksum_errors",
    )
    rig.closers.append(emu.close)
    return rig


def _odrive_rig(_tmp: Path) -> Rig:
    from subsume.hardware.emulate.canhub import CanHub
    from subsume.hardware.emulate.odrive import ODriveEmulator
    from subsume.hardware.odrive import ODriveBase

    hub = CanHub().start()
    kw = {"interface": "socketcand", "host": "127.0.0.1", "port": hub.port, "channel": "can0", "tcp_tune": True}
    emu = ODriveEmulator(kw, (0, 1), encoder_period=0.02).start()

    def speed() -> float:
        ax = emu.snapshot()
        # defaults: left mirrored (-1), radius 0.08 m, gear 1
        return (-ax[0].input_vel + ax[1].input_vel) / 2.0 * 2 * math.pi * 0.08

    rig = Rig(
        "odrive",
        lambda: ODriveBase(kw),
        speed,
        ["--backend", "odrive", "--can-interface", "socketcand", "--port", str(hub.port), "--channel", "can0"],
        lambda: emu.garbage(60),
        "garbage_frames",
    )
    rig.closers += [emu.close, hub.close]
    return rig


RIGS = {"sim": _sim_rig, "create2": _create2_rig, "odrive": _odrive_rig}


@pytest.fixture(params=sorted(RIGS))
def rig(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Rig]:
    r = RIGS[request.param](tmp_path)
    try:
        yield r
    finally:
        for b in r.bases:
            b.close()
        for close in r.closers:
            close()


def moving(rig: Rig, at_least: float) -> Callable[[], bool]:
    return lambda: (rig.speed() or 0.0) >= at_least - 1e-3


# -- the backend -------------------------------------------------------------------------------------


def test_close_zeroes_the_motors_and_is_safe_twice(rig: Rig) -> None:
    b = rig.base()
    assert pump(b, moving(rig, 0.15), v=0.15)
    b.close()
    b.close()
    assert until(lambda: abs(rig.speed() or 0.0) < 1e-6)
    assert b.drive(0.3, 0.0) == (0.0, 0.0)  # a closed base drives nothing


def test_commands_are_clamped_to_the_limits_and_non_finite_ones_rejected(rig: Rig) -> None:
    b = rig.base()
    lim = b.limits
    assert b.drive(100.0, -100.0) == (lim.v_max, -lim.w_max)
    assert b.counters.clamped == 1
    assert b.drive(math.nan, 0.1) == (0.0, 0.0) and b.counters.rejected == 1
    assert pump(b, moving(rig, lim.v_max), v=100.0)
    assert (rig.speed() or 0.0) <= lim.v_max + 1e-3  # the device never sees more than the limit


# -- the adapter process in front of it -----------------------------------------------------------------


def test_adapter_watchdog_stops_the_device(rig: Rig, router: Procs, bus: Bus) -> None:
    """Commands stop: within the watchdog interval (plus one frame) the adapter commands zero, and the
    device really stops; the adapter lives on."""
    ad = router.start("adapter", "--system", "level0", "--watchdog", "0.3", *rig.adapter_args)
    assert wait_alive(bus, "robot")
    motors = Inbox()
    bus.subscribe(MOTORS, motors)
    d = Driver(bus, 0.2)
    d.start()
    try:
        assert motors.wait(lambda items: any(abs(m.v - 0.2) < 1e-9 for _, _, m in items))  # type: ignore[attr-defined]
        if rig.speed() is not None:
            assert until(moving(rig, 0.2))
    finally:
        d.halt.set()
        d.join()
    n = len(motors.items)
    assert motors.wait(lambda items: len(items) > n and items[-1][2].v == 0.0)  # type: ignore[attr-defined]
    last_moving = max(h.stamp for _, h, m in motors.items if m.v != 0)  # type: ignore[attr-defined]
    first_zero = min(h.stamp for _, h, m in motors.items[n:] if m.v == 0.0)  # type: ignore[attr-defined]
    assert first_zero - last_moving <= 0.3 + 0.05 + 1e-6
    if rig.speed() is not None:
        assert until(lambda: abs(rig.speed() or 0.0) < 1e-6)  # and the device really stopped
    stopped = wait_for_status(bus, "robot", lambda s: s.counters["watchdog_stops"] == 1)
    assert stopped is not None
    # a command that ends in zero and then falls silent (TURN or FORWARD done) is no fault
    quiet = Driver(bus, 0.0)
    quiet.seq = d.seq + 1
    quiet.start()
    try:
        # the adapter has heard the zeros (its motors output is no proof: it publishes one every poll)
        assert wait_for_status(bus, "robot", lambda s: s.counters["in"] >= stopped.counters["in"] + 2)
    finally:
        quiet.halt.set()
        quiet.join()
    assert wait_for_status(bus, "robot", lambda s: s.counters["quiet_ends"] >= 1 and s.counters["watchdog_stops"] == 1)
    assert ad.poll() is None


def drive_until_applied(bus: Bus, motors: Inbox, v: float) -> None:
    """Send motor commands until the adapter applies one: the route to it is proven up."""
    d = Driver(bus, v)
    d.start()
    try:
        n = len(motors.items)
        assert motors.wait(lambda items: any(abs(m.v - v) < 1e-9 for _, _, m in items[n:]))  # type: ignore[attr-defined]
    finally:
        d.halt.set()
        d.join()


def test_adapter_counts_garbage_from_the_device_and_the_bus(rig: Rig, router: Procs, bus: Bus) -> None:
    ad = router.start("adapter", "--system", "level0", *rig.adapter_args)
    assert wait_alive(bus, "robot")
    motors = Inbox()
    bus.subscribe(MOTORS, motors)
    drive_until_applied(bus, motors, 0.05)
    for bad in (b"\xc1", msgpack.packb(["velocity", "x", 1, 0.0, 0, math.inf, 0.0]), b"\x00" * 70000):
        bus.put(FWD, bad, block=True)  # each must arrive to be counted: DROP congestion may lose one
    assert wait_for_status(bus, "robot", lambda s: s.counters["drops"] >= 3)
    if rig.device_garbage is not None:
        rig.device_garbage()
        assert wait_for_status(bus, "robot", lambda s: s.counters.get(rig.garbage_counter, 0) > 0)
    drive_until_applied(bus, motors, 0.1)
    assert ad.poll() is None


# -- the same control systems, unchanged, on a real base -----------------------------------------------


@pytest.mark.parametrize("rig", ["create2", "odrive"], indirect=True)
def test_the_wander_robot_runs_unchanged_and_stops_the_base_on_ctrl_c(rig: Rig, procs: Procs) -> None:
    import signal

    from test_behaviour import start_launcher

    up, bus = start_launcher(procs, "up", "wander", *rig.adapter_args)
    try:
        assert wait_alive(bus, "robot", 60)  # type: ignore[arg-type]
        odo = Inbox()
        bus.subscribe("subsume/robot/out/robot/odometry", odo)  # type: ignore[attr-defined]
        assert until(moving(rig, 0.2), 30.0)  # WANDER and AVOID drive FORWARD; the base's wheels turn
        assert odo.wait(lambda items: any(m.s > 0.05 for _, _, m in items), 10.0)  # type: ignore[attr-defined]
        r = procs.run("ps", "--counters", "robot", env={"SUBSUME_ZENOH_CONNECT": procs.endpoint})
        assert rig.garbage_counter in r.stdout and "link_faults" in r.stdout, r.stdout  # the link, counted
    finally:
        bus.close()  # type: ignore[attr-defined]
    assert procs.stop(up, signal.SIGINT, timeout=30) == 0
    assert until(lambda: abs(rig.speed() or 0.0) < 1e-6)  # zero velocity was the last word
