"""The create2 backend at the protocol level: byte-exact commands against the Open Interface
specification's values, the stream parser against garbage, and the backend against the emulator on
a real pseudo-terminal cable (pyserial on both ends): modes, encoders with roll-over, bumps, the fall
to Passive, checksum errors, an unplugged cable, a device reset, and Stop on close."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import closing
from pathlib import Path

import pytest
from conftest import Procs, pump, until
from hypothesis import given
from hypothesis import strategies as st
from test_runtime import wait_for_status

from subsume.errors import ConfigError
from subsume.hardware import create2 as oi
from subsume.hardware.create2 import Create2Base, StreamParser
from subsume.hardware.emulate.create2 import Create2Emulator

# -- the encodings, against the spec -----------------------------------------------------------------


def test_drive_direct_is_right_wheel_first_big_endian_and_clamped() -> None:
    assert oi.drive_direct(500, -500) == bytes([145, 0x01, 0xF4, 0xFE, 0x0C])
    assert oi.drive_direct(-1, 1) == bytes([145, 0xFF, 0xFF, 0x00, 0x01])
    assert oi.drive_direct(900, -7000) == oi.drive_direct(500, -500)


def test_drive_matches_the_specs_example() -> None:
    # spec p.13: velocity -200 mm/s, radius 500 mm
    assert oi.drive(-200, 500) == bytes([137, 255, 56, 1, 244])
    assert oi.drive(100, 0x8000)[3:] == bytes([0x80, 0x00])  # straight


def test_the_specs_stream_example_parses() -> None:
    # spec p.22 with its typo mended: cliff signal 549 = 0x0225, virtual wall 0
    data = bytes([19, 5, 29, 2, 37, 13, 0, 151])
    assert oi.frame({29: 549, 13: 0}) == data
    assert StreamParser((29, 13)).feed(data) == [{29: 549, 13: 0}]


def test_stream_request_and_encoder_roll_over() -> None:
    assert oi.stream((7, 43, 44)) == bytes([148, 3, 7, 43, 44])
    assert oi.count_delta(5, 65530) == 11
    assert oi.count_delta(-32760, 32760) == 16
    assert oi.count_delta(100, 150) == -50


def test_parser_survives_garbage_checksum_errors_and_split_reads() -> None:
    p = StreamParser(oi.STREAMED)
    good = oi.frame({i: 0 for i in oi.STREAMED})
    bad = bytearray(good)
    bad[-1] ^= 1
    stream = b"\x13\x13garbage" + bytes(bad) + good + b"\x00\x13" + good
    got = [f for b in stream for f in p.feed(bytes([b]))]  # one byte at a time
    assert len(got) == 2
    assert p.counters.checksum_errors >= 1 and p.counters.garbage_bytes > 0


@given(st.binary(max_size=400))
def test_parser_never_raises_and_finds_a_frame_after_any_garbage(noise: bytes) -> None:
    p = StreamParser(oi.STREAMED)
    values = {i: 1 for i in oi.STREAMED}
    got = p.feed(noise + oi.frame(values) * 2)
    assert values in got


def test_config_errors_name_the_entry(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"create2\.port"):
        Create2Base.from_config({}, "hw.toml")
    with pytest.raises(ConfigError, match=r"hw.toml: create2\.mode"):
        Create2Base.from_config({"port": "/dev/null", "mode": "turbo"}, "hw.toml")
    with pytest.raises(ConfigError, match=r"unknown entry speeed"):
        Create2Base.from_config({"port": "/dev/null", "speeed": 1}, "hw.toml")
    with pytest.raises(ConfigError, match=r"create2\.v_max"):
        Create2Base.from_config({"port": "/dev/null", "v_max": 3.0}, "hw.toml")


# -- the backend against the emulator on a pty cable ---------------------------------------------------


@pytest.fixture
def emu(tmp_path: Path) -> Iterator[Create2Emulator]:
    e = Create2Emulator(str(tmp_path / "create2")).start()
    try:
        yield e
    finally:
        e.close()


@pytest.fixture
def base(emu: Create2Emulator) -> Iterator[Create2Base]:
    b = Create2Base(emu.path)
    try:
        yield b
    finally:
        b.close()


def test_start_safe_stream_then_drive_direct_moves_the_wheels(emu: Create2Emulator, base: Create2Base) -> None:
    assert pump(base, lambda: len(emu.snapshot().commands) >= 4)
    assert emu.snapshot().commands[:4] == [bytes([128]), bytes([131]), oi.drive_direct(0, 0), oi.stream(oi.STREAMED)]
    # 0.2 m/s and 0.5 rad/s: left 0.2 - 0.5*0.1175, right 0.2 + 0.5*0.1175 (mm/s, rounded)
    assert pump(base, lambda: emu.snapshot().right == 259, v=0.2, w=0.5)
    assert emu.snapshot().left == 141 and emu.snapshot().mode == 2
    assert pump(base, lambda: base.odo.s > 0.05, v=0.2, w=0.5)
    assert base.odo.theta > 0  # turning left, counter-clockwise
    assert base.health()["frames"] > 3 and base.fault is None


def test_encoders_roll_over_without_a_jump(emu: Create2Emulator) -> None:
    # the counts are set before the base connects: set while it streams, a frame from before them could
    # be the first one read, and the step to 32700 counted as travel (seen once in CI: 32903 ticks)
    emu.set_counts(32700, 32700)
    with closing(Create2Base(emu.path)) as base:
        assert pump(base, lambda: base.last is not None)
        assert base.last is not None
        start = base.last.encoders[0]
        assert pump(base, lambda: emu.snapshot().counts[0] > 32900, v=0.3)  # the device's 16-bit count wrapped
        assert pump(base, lambda: base.last is not None and base.last.t > time.monotonic() - 0.02)
        travelled = base.last.encoders[0] - start
        assert 60 < travelled < 2000  # ticks gone by, counted across the wrap, not -65536
        assert abs(base.odo.theta) < 0.05


def test_a_bump_is_reported_and_does_not_change_the_mode(emu: Create2Emulator, base: Create2Base) -> None:
    emu.bump(True, False)
    assert pump(base, lambda: base.last is not None and base.last.bump)
    assert base.oi_mode == 2 and base.fault is None


def test_a_wheel_drop_in_safe_mode_falls_to_passive_and_reset_re_enters(
    emu: Create2Emulator, base: Create2Base
) -> None:
    assert pump(base, lambda: base.oi_mode == 2, v=0.1)
    emu.wheel_drop(True, False)
    assert pump(base, lambda: base.fault is not None and "passive" in base.fault, v=0.1)
    assert emu.snapshot().left == 0 and emu.snapshot().right == 0  # the robot stopped itself
    assert base.health()["oi_passive"] == 1 and base.health()["wheel_drops"] == 1
    emu.wheel_drop(False, False)
    base.reset()
    assert pump(base, lambda: base.oi_mode == 2 and emu.snapshot().left == 100, v=0.1)
    assert base.fault is None


def test_garbage_and_bad_checksums_are_counted_and_the_link_stays(emu: Create2Emulator, base: Create2Base) -> None:
    assert pump(base, lambda: base.health()["frames"] > 2)
    emu.garbage(500)
    emu.corrupt(5)
    assert pump(base, lambda: base.health()["checksum_errors"] >= 5 and base.health()["garbage_bytes"] > 0)
    n = base.health()["frames"]
    assert pump(base, lambda: base.health()["frames"] > n + 3)
    assert base.fault is None and base.health()["link_faults"] == 0


def test_an_unplugged_cable_is_a_fault_then_a_reconnect(emu: Create2Emulator, base: Create2Base) -> None:
    assert pump(base, lambda: base.health()["frames"] > 2, v=0.1)
    emu.unplug()
    assert pump(base, lambda: base.fault is not None, v=0.1)
    assert base.health()["link_faults"] == 1
    emu.plug()
    assert pump(base, lambda: base.fault is None and emu.snapshot().left == 100, v=0.1)
    assert base.health()["reconnects"] >= 1
    assert emu.snapshot().commands[:2] == [bytes([128]), bytes([131])]  # re-initialised on the new cable


def test_a_device_reset_goes_silent_and_is_re_initialised(emu: Create2Emulator, base: Create2Base) -> None:
    assert pump(base, lambda: emu.snapshot().left == 100, v=0.1)
    emu.reset()  # Off: no stream, drive ignored, a boot banner on the line
    assert pump(base, lambda: base.fault is not None and "no valid sensor frame" in base.fault, v=0.1)
    assert pump(base, lambda: base.fault is None and emu.snapshot().mode == 2 and emu.snapshot().left == 100, v=0.1)


def test_close_stops_the_wheels_then_stops_the_oi(emu: Create2Emulator, base: Create2Base) -> None:
    assert pump(base, lambda: emu.snapshot().left == 200, v=0.2)
    base.close()
    base.close()  # twice is fine
    assert until(lambda: emu.snapshot().mode == 0)  # the emulator's 15 ms loop reads the bytes
    s = emu.snapshot()
    assert s.mode == 0 and s.left == 0 and s.right == 0
    assert s.commands[-3:] == [oi.drive_direct(0, 0), bytes([150, 0]), bytes([173])]


def test_the_adapter_shows_the_fall_to_passive_and_subsume_reset_re_arms(emu: Create2Emulator, router: Procs) -> None:
    from subsume.bus.config import BusSettings
    from subsume.bus.session import Bus

    router.start("adapter", "--system", "level0", "--backend", "create2", "--port", emu.path)
    bus = Bus.open(BusSettings(mode="client", connect=[router.endpoint]))
    try:
        assert wait_for_status(bus, "robot", lambda s: s.counters.get("oi_mode") == 2, 15)  # in Safe mode
        emu.wheel_drop(True, False)
        assert wait_for_status(bus, "robot", lambda s: s.state.startswith("fault: OI fell to passive"))
        emu.wheel_drop(False, False)
        r = router.run("reset", "robot")
        assert r.returncode == 0, r.stderr
        assert wait_for_status(bus, "robot", lambda s: s.state == "stopped" and s.counters["oi_mode"] == 2)
    finally:
        bus.close()


def test_a_recording_of_a_real_base_plots_its_path_from_odometry(
    emu: Create2Emulator, router: Procs, tmp_path: Path
) -> None:
    """No simulator, so no ground truth: subsume plot draws the path the base's encoders report."""
    import signal

    from subsume.bus import keys
    from subsume.bus.config import BusSettings
    from subsume.bus.messages import Header, Odometry, Velocity, decode, encode
    from subsume.bus.session import Bus

    run = tmp_path / "create2.mcap"
    rec = router.start("record", "-o", str(run), capture=True)
    assert rec.stderr is not None
    while b"recording" not in rec.stderr.readline():
        assert rec.poll() is None
    router.start("adapter", "--system", "level0", "--backend", "create2", "--port", emu.path)
    bus = Bus.open(BusSettings(mode="client", connect=[router.endpoint]))
    moved = []
    try:
        bus.subscribe(keys.out("robot", "robot", "odometry"), lambda _k, p: moved.append(decode(p)[1]))
        assert wait_for_status(bus, "robot", lambda s: s.counters.get("oi_mode") == 2, 15)  # in Safe mode
        drive = keys.out("robot", "forward", "forward")
        for i in range(1000):  # FORWARD's command at 20 Hz until the base has gone 0.1 m
            bus.put(drive, encode(Velocity(0.2, 0.0), Header("forward", i, time.time(), 1)))
            last = moved[-1] if moved else None
            if isinstance(last, Odometry) and last.x > 0.1:
                break
            time.sleep(0.05)  # the command's period, not a synchronisation
        assert isinstance(moved[-1], Odometry) and moved[-1].x > 0.1
    finally:
        bus.close()
    assert router.stop(rec, signal.SIGINT, timeout=30) == 0
    r = router.run("plot", str(run), "-o", str(tmp_path / "create2.png"))
    assert r.returncode == 0 and "(odometry)" in r.stdout, r.stdout + r.stderr
    assert int(r.stdout.split(": ")[1].split()[0]) > 10, r.stdout  # poses along the way


def test_the_emulator_command_takes_faults_on_stdin(tmp_path: Path) -> None:
    import json
    import os
    import signal
    import subprocess
    import sys

    link = tmp_path / "c2"
    p = subprocess.Popen(
        [sys.executable, "-m", "subsume", "emulate", "create2", "--link", str(link)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        assert p.stdout is not None and p.stdin is not None
        assert str(link) in p.stdout.readline()  # the banner names where to connect
        b = Create2Base(str(link))
        try:
            assert pump(b, lambda: b.oi_mode == 2)
            p.stdin.write("drop 1 0\nstate\n")
            p.stdin.flush()
            assert p.stdout.readline().strip() == "ok drop"
            state = json.loads(p.stdout.readline())
            assert state["mode"] == 1 and state["bumps"] == 0b1000  # Safe fell to Passive on the left wheel drop
            p.stdin.write("nonsense\n")
            p.stdin.flush()
            assert p.stdout.readline().startswith("commands: bump, drop")
        finally:
            b.close()
    finally:
        os.killpg(p.pid, signal.SIGTERM)
        p.wait(10)
        for f in (p.stdin, p.stdout):
            if f is not None:
                f.close()
