"""Hardware benchmark: a motor command from the bus to the device — bench → adapter process → serial
or CAN → device emulator — for the create2 (pty cable) and odrive (CAN hub) backends. Beside it, in
the same run, the baseline: the same command written by the bench straight onto the same kind of link
(pyserial on a pty cable; python-can through the hub).

    python benchmarks/hardware.py [--n 200]

Commands go at 20 Hz, each with a different speed, so each is seen arriving once.
"""

from __future__ import annotations

import argparse
import math
import struct
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import RESULTS, Recorder, bus_with_router, histogram, line, wait_tokens
from subsume.bus import keys
from subsume.bus.messages import Header, Velocity, encode

FWD = keys.out("robot", "forward", "forward")  # FORWARD's output, which level 0 wires to the robot


def speeds(n: int) -> list[float]:
    return [0.05 + 0.002 * (i % 100) for i in range(n)]


def time_commands(
    send: Callable[[int, float], None], arrivals: Recorder, expect: Callable[[float], float], n: int, tol: float
) -> list[float]:
    out = []
    for i, v in enumerate(speeds(n)):
        t0 = time.perf_counter()
        send(i, v)
        want = expect(v)
        got = arrivals.first(lambda x, t0=t0, want=want: x[0] >= t0 and abs(x[1] - want) <= tol, timeout=1.0)
        if got is not None:
            out.append(got[0] - t0)
        time.sleep(max(0.0, 0.05 - (time.perf_counter() - t0)))  # 20 Hz pacing
    return out


def via_bus(bus: object) -> Callable[[int, float], None]:
    def send(i: int, v: float) -> None:
        bus.put(FWD, encode(Velocity(v, 0.0), Header("forward", i + 1, 0.0, 9)))  # type: ignore[attr-defined]

    return send


def create2(n: int, tmp: Path) -> tuple[list[float], list[float]]:
    import serial

    from subsume.hardware import create2 as oi
    from subsume.hardware.emulate.create2 import Create2Emulator

    def hook(arrivals: Recorder) -> Callable[[bytes], None]:
        def on(cmd: bytes) -> None:
            if cmd[0] == oi.DRIVE_DIRECT:
                arrivals.add(struct.unpack(">h", cmd[1:3])[0] / 1000.0)  # the right wheel, m/s

        return on

    via_adapter, direct = Recorder(), Recorder()
    robot = Create2Emulator(str(tmp / "create2")).start()
    other = Create2Emulator(str(tmp / "create2-direct")).start()
    robot.on_command, other.on_command = hook(via_adapter), hook(direct)
    try:
        with bus_with_router("peer") as (kids, bus, _):
            kids.procs_("adapter", "--system", "level0", "--backend", "create2", "--port", robot.path)
            wait_tokens(bus, keys.alive("robot", "robot"), 1)
            time.sleep(1.0)  # the adapter's route and the OI's Start/Safe settle before timing
            line_ = serial.Serial(other.path, 115200, timeout=0)
            line_.write(bytes([oi.START, oi.SAFE]))

            def write(_i: int, v: float) -> None:
                line_.write(oi.drive_direct(v * 1000, v * 1000))

            sub = time_commands(via_bus(bus), via_adapter, lambda v: v, n, 1e-3)
            raw = time_commands(write, direct, lambda v: v, n, 1e-3)
            line_.close()
    finally:
        robot.close()
        other.close()
    return sub, raw


def odrive(n: int) -> tuple[list[float], list[float]]:
    import can

    from subsume.hardware import odrive as cs
    from subsume.hardware.emulate.canhub import CanHub
    from subsume.hardware.emulate.odrive import ODriveEmulator

    hub = CanHub().start()
    kw = {"interface": "socketcand", "host": "127.0.0.1", "port": hub.port, "channel": "can0", "tcp_tune": True}
    arrivals = Recorder()
    emu = ODriveEmulator(kw, (0, 1)).start()

    def on(node: int, cmd: int, data: bytes) -> None:
        if node == 1 and cmd == cs.SET_INPUT_VEL:
            arrivals.add(struct.unpack("<f", data[:4])[0])

    emu.on_frame = on
    turns = 1.0 / (2 * math.pi * 0.08)  # the backend's default wheel: 0.08 m radius, gear 1, right +1
    try:
        with bus_with_router("peer") as (kids, bus, _):
            kids.procs_(
                "adapter", "--system", "level0", "--backend", "odrive",
                "--can-interface", "socketcand", "--port", str(hub.port), "--channel", "can0",
            )  # fmt: skip
            wait_tokens(bus, keys.alive("robot", "robot"), 1)
            time.sleep(1.0)  # arming (closed loop) and the adapter's route settle before timing
            sub = time_commands(via_bus(bus), arrivals, lambda v: v * turns, n, 1e-5)
            kids.close()  # the adapter stops sending: the baseline has the hub to itself
            mine = can.Bus(**kw)

            def send(_i: int, v: float) -> None:
                arb, data = cs.set_input_vel(1, v * turns)
                mine.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))

            raw = time_commands(send, arrivals, lambda v: v * turns, n, 1e-5)
            mine.shutdown()
    finally:
        emu.close()
        hub.close()
    return sub, raw


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=200)
    args = ap.parse_args()
    series = {}
    with tempfile.TemporaryDirectory() as d:
        s, r = create2(args.n, Path(d))
    print(line("create2: bench writes to the pty cable", r))
    print(line("create2: bus -> adapter -> pty cable", s, r))
    series.update({"create2 via the adapter": s, "create2 direct": r})
    s, r = odrive(args.n)
    print(line("odrive: bench sends through the CAN hub", r))
    print(line("odrive: bus -> adapter -> CAN hub", s, r))
    series.update({"odrive via the adapter": s, "odrive direct": r})
    histogram(RESULTS / "hardware.png", series, "a motor command reaching the device", counted="commands")
    print(f"plot: {RESULTS / 'hardware.png'}")


if __name__ == "__main__":
    main()
