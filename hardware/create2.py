"""The ``create2`` backend: an iRobot Create 2 driven over its Open Interface (OI) on a serial line.

The OI, as published by iRobot (*Create 2 Open Interface Specification*, 2016), at 115200 baud 8N1:
Start puts the robot in Passive mode, Safe or Full lets it drive; Drive Direct sets each wheel in mm/s
(right wheel first, signed 16-bit, high byte first, +-500); Stream asks for a sensor frame every 15 ms,
``[19][n][id][data]...[checksum]`` with the low byte of the frame's sum zero. In Safe mode a wheel
drop, a cliff or the charger stops the motors and drops the OI to Passive: this backend notices it,
reports it as a fault and stays there until ``subsume reset robot`` (a lifted robot must not start
driving by itself when it is put down).

The link is supervised: a frame with a bad checksum or garbage between frames is a counted drop; no
valid frame for ``silence`` seconds (an unplugged cable, a robot that reset or went Off) closes the
port and reopens it with backoff, re-sending Start, the mode and the stream request.
"""

from __future__ import annotations

import contextlib
import logging
import math
import struct
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import serial

from .base import Limits, MotorBase, Readings
from .link import Backoff
from .odometry import DiffDrive
from .options import Options

log = logging.getLogger("subsume.create2")

# -- the Open Interface ----------------------------------------------------------------------------

START, BAUD, SAFE, FULL, STOP, RESET = 128, 129, 131, 132, 173, 7
DRIVE, DRIVE_DIRECT, DRIVE_PWM = 137, 145, 146
SENSORS, QUERY_LIST, STREAM, PAUSE_RESUME = 142, 149, 148, 150
STREAM_HEADER = 19
MODES = {0: "off", 1: "passive", 2: "safe", 3: "full"}
MODE_OPCODE = {"safe": SAFE, "full": FULL}

WHEEL_BASE = 0.235  # m
MM_PER_COUNT = math.pi * 72.0 / 508.8  # 72 mm wheels, 508.8 counts per revolution
MAX_WHEEL = 500  # mm/s

# packet id -> size in bytes (the single packets, spec p.39); signed ones in SIGNED
SIZES: dict[int, int] = {
    **{i: 1 for i in (*range(7, 19), 21, 24, 32, 34, 35, 36, 37, 38, 45, 52, 53, 58)},
    **{i: 2 for i in (19, 20, 22, 23, *range(25, 32), 33, *range(39, 45), *range(46, 52), *range(54, 58))},
}
SIGNED = {19, 20, 23, 24, *range(39, 45), *range(54, 58)}

BUMPS, CHARGING, VOLTAGE, CHARGE, CAPACITY, OI_MODE = 7, 21, 22, 25, 26, 35
REQ_RIGHT, REQ_LEFT, LEFT_COUNTS, RIGHT_COUNTS = 41, 42, 43, 44
#: what this backend streams: bumps and wheel drops, battery, OI mode, requested wheel speeds, encoders
STREAMED = (BUMPS, CHARGING, VOLTAGE, CHARGE, CAPACITY, OI_MODE, REQ_RIGHT, REQ_LEFT, LEFT_COUNTS, RIGHT_COUNTS)


def _clamp_wheel(mm_s: float) -> int:
    return max(-MAX_WHEEL, min(MAX_WHEEL, round(mm_s)))


def drive_direct(right_mm_s: float, left_mm_s: float) -> bytes:
    """Drive Direct: ``[145][right hi][right lo][left hi][left lo]``, each wheel clamped to +-500 mm/s."""
    return struct.pack(">Bhh", DRIVE_DIRECT, _clamp_wheel(right_mm_s), _clamp_wheel(left_mm_s))


def drive(velocity_mm_s: float, radius_mm: int) -> bytes:
    """Drive: ``[137][vel hi][vel lo][radius hi][radius lo]`` (radius 0x8000 = straight)."""
    return struct.pack(">BhH", DRIVE, _clamp_wheel(velocity_mm_s), radius_mm & 0xFFFF)


def stream(ids: Iterable[int]) -> bytes:
    ids = list(ids)
    return bytes([STREAM, len(ids), *ids])


def frame(values: Mapping[int, int]) -> bytes:
    """A stream frame of packets in the given order (what the robot sends every 15 ms)."""
    body = bytearray()
    for pid, value in values.items():
        size = SIZES[pid]
        body.append(pid)
        body += value.to_bytes(size, "big", signed=pid in SIGNED)
    out = bytearray([STREAM_HEADER, len(body)]) + body
    out.append((-sum(out)) & 0xFF)
    return bytes(out)


@dataclass
class ParserCounters:
    frames: int = 0
    checksum_errors: int = 0
    bad_frames: int = 0  # right checksum, wrong content
    garbage_bytes: int = 0


class StreamParser:
    """Finds stream frames in a byte stream, verifying header, byte count, checksum and packet ids.

    It resynchronises by dropping one byte after any bad frame, so garbage costs frames, never the link.
    """

    def __init__(self, ids: Iterable[int]) -> None:
        self.ids = tuple(ids)
        self.n_bytes = sum(1 + SIZES[i] for i in self.ids)
        self.buf = bytearray()
        self.counters = ParserCounters()

    def feed(self, data: bytes) -> list[dict[int, int]]:
        self.buf += data
        out: list[dict[int, int]] = []
        buf, c = self.buf, self.counters
        while True:
            start = buf.find(STREAM_HEADER)
            if start < 0:
                c.garbage_bytes += len(buf)
                buf.clear()
                break
            if start:
                c.garbage_bytes += start
                del buf[:start]
            if len(buf) < 2:
                break
            if buf[1] != self.n_bytes:
                c.bad_frames += 1
                del buf[:1]
                continue
            end = self.n_bytes + 3
            if len(buf) < end:
                break
            if sum(buf[:end]) & 0xFF:
                c.checksum_errors += 1
                del buf[:1]
                continue
            values = self._unpack(bytes(buf[2 : end - 1]))
            if values is None:
                c.bad_frames += 1
                del buf[:1]
                continue
            c.frames += 1
            out.append(values)
            del buf[:end]
        return out

    def _unpack(self, body: bytes) -> dict[int, int] | None:
        values: dict[int, int] = {}
        at = 0
        for pid in self.ids:
            if body[at] != pid:
                return None
            size = SIZES[pid]
            values[pid] = int.from_bytes(body[at + 1 : at + 1 + size], "big", signed=pid in SIGNED)
            at += 1 + size
        return values


def count_delta(new: int, old: int) -> int:
    """Encoder ticks between two 16-bit readings, across the roll-over."""
    return ((new - old + 0x8000) & 0xFFFF) - 0x8000


# -- the backend -------------------------------------------------------------------------------------


class Create2Base(MotorBase):
    """An iRobot Create 2 on a serial port."""

    def __init__(
        self,
        port: str,
        *,
        baud: int = 115200,
        mode: str = "safe",
        limits: Limits | None = None,
        silence: float = 0.5,
    ) -> None:
        super().__init__(limits or Limits(0.5, 4.0))
        self.port, self.baud, self.mode, self.silence = port, baud, mode, silence
        self._ser: Any = None
        self.parser = StreamParser(STREAMED)
        self.odo = DiffDrive(WHEEL_BASE)
        self.backoff = Backoff()
        self.fault: str | None = "not connected yet"
        self.oi_mode = -1
        self._counts: tuple[int, int] | None = None  # last raw 16-bit counts
        self._total = [0, 0]  # unwrapped counts since start
        self._last_frame = 0.0
        self.last: Readings | None = None  # the latest reading
        self._last_sent: tuple[bytes, float] = (b"", 0.0)
        self.counters.extra.update({"reconnects": 0, "link_faults": 0, "oi_passive": 0, "wheel_drops": 0})
        self._connect(time.monotonic())

    # -- the link ------------------------------------------------------------------------------------

    def _connect(self, now: float) -> None:
        try:
            # a device path, or a pyserial URL such as socket://robot:4001 (a serial server on the robot)
            self._ser = serial.serial_for_url(self.port, self.baud, timeout=0, write_timeout=0.1)
            self._write(bytes([START, MODE_OPCODE[self.mode]]) + drive_direct(0, 0) + stream(STREAMED))
        except (serial.SerialException, OSError) as err:
            self._lost(f"cannot open {self.port}: {err}", now)
            return
        self.parser.buf.clear()
        self._counts = None
        self._last_frame = now
        self._in_mode, self._expect_by = False, now + 0.5
        self.fault = None
        log.info("create2: connected on %s, %s mode, streaming %d packets", self.port, self.mode, len(STREAMED))

    def _lost(self, reason: str, now: float) -> None:
        if self.fault is None:
            self.counters.extra["link_faults"] += 1
            log.error("create2: %s (retrying with backoff)", reason)
        self.fault = reason
        self.counters.errors += 1
        if self._ser is not None:
            with contextlib.suppress(serial.SerialException, OSError):
                self._ser.close()
            self._ser = None
        self.backoff.failed(now)

    def _write(self, data: bytes) -> None:
        self._ser.write(data)

    # -- MotorBase hooks -----------------------------------------------------------------------------

    def _drive(self, v: float, w: float) -> None:
        if self._ser is None:
            return
        left, right = self.odo.wheels(v, w)
        cmd = drive_direct(right * 1000.0, left * 1000.0)
        now = time.monotonic()
        if cmd == self._last_sent[0] and now - self._last_sent[1] < 0.2:
            return
        try:
            self._write(cmd)
            self._last_sent = (cmd, now)
        except (serial.SerialException, OSError) as err:
            self._lost(f"write to {self.port} failed: {err}", now)

    def poll(self, dt: float) -> Readings | None:
        now = time.monotonic()
        if self._ser is None:
            if self.backoff.due(now):
                self.counters.extra["reconnects"] += 1
                self._connect(now)
            return None
        try:
            data = self._ser.read(self._ser.in_waiting or 1)
        except (serial.SerialException, OSError) as err:
            self._lost(f"read from {self.port} failed: {err}", now)
            return None
        frames = self.parser.feed(data) if data else []
        if not frames:
            if now - self._last_frame > self.silence:
                self._lost(f"no valid sensor frame from {self.port} for {self.silence:.1f} s", now)
            return None
        self._last_frame = now
        self.backoff.succeeded()
        for values in frames:
            self._frame(values, now)
        self.last = Readings(now, None, self.odo.odometry(), (self._total[0], self._total[1]), self._bump)
        return self.last

    def _frame(self, p: dict[int, int], now: float) -> None:
        counts = (p[LEFT_COUNTS], p[RIGHT_COUNTS])
        if self._counts is not None:
            dl, dr = (count_delta(n, o) for n, o in zip(counts, self._counts, strict=True))
            self._total[0] += dl
            self._total[1] += dr
            self.odo.advance(dl * MM_PER_COUNT / 1000.0, dr * MM_PER_COUNT / 1000.0, 0.015)
        self._counts = counts
        bits = p[BUMPS]
        self._bump = bool(bits & 0b11)
        drops = bits & 0b1100
        self.oi_mode = p[OI_MODE]
        extra = self.counters.extra
        extra.update(battery_mv=p[VOLTAGE], battery_mah=p[CHARGE], capacity_mah=p[CAPACITY], oi_mode=self.oi_mode)
        if drops and not self._dropped:
            extra["wheel_drops"] += 1
        self._dropped = bool(drops)
        self._track_mode(drops, now)

    def _track_mode(self, drops: int, now: float) -> None:
        """Notice the OI leaving the mode asked for: a fall to Passive, or a mode never entered."""
        want = {"safe": 2, "full": 3}[self.mode]
        if self.oi_mode == want:
            self._in_mode, self._expect_by = True, None
            return
        why = "a wheel drop" if drops else "a cliff, a wheel drop or the charger"
        if self.oi_mode == 1 and self._in_mode:
            self._in_mode = False
            self.counters.extra["oi_passive"] += 1
            self.fault = f"OI fell to passive ({why} in {self.mode} mode): motors off until `subsume reset robot`"
            log.error("create2: %s", self.fault)
        elif self._expect_by is not None and now > self._expect_by:
            self._expect_by = None
            self.fault = f"OI did not enter {self.mode} mode (it reads {MODES.get(self.oi_mode, self.oi_mode)}; {why}?)"
            log.error("create2: %s", self.fault)

    _bump = False
    _dropped = False
    _in_mode = False
    _expect_by: float | None = None

    def reset(self) -> None:
        """Re-enter the configured mode (after a fall to Passive) and clear the fault."""
        if self._ser is None:
            return
        try:
            self._write(bytes([START, MODE_OPCODE[self.mode], PAUSE_RESUME, 1]))  # the mode, and the stream on
        except (serial.SerialException, OSError) as err:
            self._lost(f"write to {self.port} failed: {err}", time.monotonic())
            return
        self._in_mode, self._expect_by = False, time.monotonic() + 0.5
        self.fault = None

    def _close(self) -> None:
        if self._ser is None:
            return
        try:
            self._write(drive_direct(0, 0) + bytes([PAUSE_RESUME, 0, STOP]))
            self._ser.flush()
        except (serial.SerialException, OSError):
            pass
        finally:
            self._ser.close()
            self._ser = None

    def health(self) -> dict[str, float]:
        h = super().health()
        pc = self.parser.counters
        h.update(frames=pc.frames, checksum_errors=pc.checksum_errors, bad_frames=pc.bad_frames)
        h["garbage_bytes"] = pc.garbage_bytes
        return h

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], source: str) -> Create2Base:
        """Build from the ``[create2]`` table of a hardware file (or the matching CLI options)."""
        opts = Options(cfg, source, "create2")
        port = opts.take("port", str, None)
        if port is None:
            raise opts.error("port", "no serial port: give --port /dev/ttyUSB0, or port = ... in [create2]")
        baud = opts.take("baud", int, 115200)
        if baud not in (19200, 115200):
            raise opts.error("baud", f"{baud}: the Create 2 talks at 115200 (or 19200)")
        mode = opts.take("mode", str, "safe")
        if mode not in MODE_OPCODE:
            raise opts.error("mode", f"{mode!r}: one of safe, full")
        v_max = opts.take("v_max", float, 0.5, lo=0.01, hi=0.5)
        w_max = opts.take("w_max", float, 4.0, lo=0.01, hi=4.25)
        silence = opts.take("silence", float, 0.5, lo=0.05, hi=10.0)
        opts.done()  # every entry checked before the port is opened
        return cls(port, baud=baud, mode=mode, limits=Limits(v_max, w_max), silence=silence)
