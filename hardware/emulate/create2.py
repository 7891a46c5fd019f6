"""An iRobot Create 2 emulator, written from the published Open Interface specification, on a pty.

It keeps the OI's modes (Off, Passive, Safe, Full) and their rules, takes Drive and Drive Direct,
integrates its wheel encoders (16-bit, rolling over), answers Sensors/Query List, and streams the
requested packets every 15 ms with header, byte count and checksum. Faults a test or a user can
inject: bumps, wheel drops (Safe mode then stops the motors and falls to Passive), garbage bytes,
corrupt checksums, silence, a reset (Off, with a boot banner) and an unplugged cable.
"""

from __future__ import annotations

import contextlib
import math
import random
import select
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import serial

from .. import create2 as oi
from . import Device
from .cable import PtyCable

# opcode -> data bytes that follow (-1: a count, then that many packet ids)
ARGS = {
    oi.START: 0,
    oi.BAUD: 1,
    130: 0,
    oi.SAFE: 0,
    oi.FULL: 0,
    oi.STOP: 0,
    oi.RESET: 0,
    oi.DRIVE: 4,
    oi.DRIVE_DIRECT: 4,
    oi.DRIVE_PWM: 4,
    oi.SENSORS: 1,
    oi.QUERY_LIST: -1,
    oi.STREAM: -1,
    oi.PAUSE_RESUME: 1,
}
BANNER = b"bl-start\r\nSTR730\r\nbootloader id: #x47135160 6BFA3FFF\r\nbattery-current-zero 252\r\n"


@dataclass
class EmulatorState:
    mode: int = 0  # OI mode: 0 off, 1 passive, 2 safe, 3 full
    right: int = 0  # requested wheel speeds, mm/s
    left: int = 0
    counts: list[float] = field(default_factory=lambda: [0.0, 0.0])  # left, right (unwrapped)
    bumps: int = 0  # packet 7 bits
    stream: tuple[int, ...] = ()
    streaming: bool = False
    commands: list[bytes] = field(default_factory=list)  # every complete command received, in order
    unknown: int = 0


class Create2Emulator(Device):
    name = "create2-emulator"

    def __init__(self, link: str | None = None, *, period: float = 0.015, seed: int = 0) -> None:
        super().__init__()
        self.cable = PtyCable(link)
        self.period = period
        self.s = EmulatorState()
        self.lock = threading.Lock()
        self.rnd = random.Random(seed)
        self._inbuf = bytearray()
        self._garbage = 0
        self._corrupt = 0
        self._silent_until = 0.0
        self._ser: serial.Serial | None = None
        #: called (on the emulator's thread) with every complete command received, e.g. to time it
        self.on_command: Callable[[bytes], None] | None = None

    @property
    def path(self) -> str:
        """Where the host (the backend) opens its serial port."""
        return self.cable.host_path

    def _release(self) -> None:
        if self._ser is not None:
            self._ser.close()
        self.cable.close()

    def _open(self) -> None:
        self._ser = serial.Serial(self.cable.device_path, 115200, timeout=0)

    # -- faults ------------------------------------------------------------------------------------

    def bump(self, left: bool, right: bool) -> None:
        with self.lock:
            self.s.bumps = (self.s.bumps & 0b1100) | (right << 0) | (left << 1)

    def wheel_drop(self, left: bool, right: bool) -> None:
        with self.lock:
            self.s.bumps = (self.s.bumps & 0b0011) | (right << 2) | (left << 3)
            if (left or right) and self.s.mode == 2:
                self._to_passive()

    def garbage(self, n: int) -> None:
        with self.lock:
            self._garbage += n

    def corrupt(self, frames: int) -> None:
        with self.lock:
            self._corrupt += frames

    def silence(self, seconds: float) -> None:
        with self.lock:
            self._silent_until = time.monotonic() + seconds

    def reset(self) -> None:
        """What the robot does on the Reset opcode or a power blip: Off, stream gone, banner."""
        with self.lock:
            self._reset()

    def unplug(self) -> None:
        with self.lock:
            if self._ser is not None:
                self._ser.close()
                self._ser = None
            self.cable.unplug()

    def plug(self) -> None:
        with self.lock:
            self.cable.plug()
            self._inbuf.clear()
            self._open()

    def snapshot(self) -> EmulatorState:
        with self.lock:
            st = self.s
            return EmulatorState(
                st.mode, st.right, st.left, list(st.counts), st.bumps, st.stream, st.streaming, list(st.commands)
            )

    def set_counts(self, left: int, right: int) -> None:
        with self.lock:
            self.s.counts = [float(left), float(right)]

    # -- the device --------------------------------------------------------------------------------

    def _to_passive(self) -> None:
        self.s.mode = 1
        self.s.left = self.s.right = 0

    def _reset(self) -> None:
        self.s.mode = 0
        self.s.left = self.s.right = 0
        self.s.streaming = False
        self.s.stream = ()
        if self._ser is not None:
            self._write(BANNER)

    def _write(self, data: bytes) -> None:
        with contextlib.suppress(serial.SerialException, OSError):  # a cut cable: the robot cannot tell
            if self._ser is not None:
                self._ser.write(data)

    def _run(self) -> None:
        """Integrate and stream every ``period``; take commands the moment they arrive."""
        next_t = last = time.monotonic()
        while not self._stop.is_set():
            with self.lock:
                now = time.monotonic()
                self._integrate(now - last)  # at the speeds before this wake-up's commands
                last = now
                self._read()
                if now >= next_t:
                    next_t = max(next_t + self.period, now)
                    if self.s.streaming and now >= self._silent_until:
                        self._send_frame()
                    if self._garbage:
                        self._write(bytes(self.rnd.randrange(256) for _ in range(self._garbage)))
                        self._garbage = 0
                ser = self._ser
            self._wait_input(ser, next_t - time.monotonic())

    def _wait_input(self, ser: serial.Serial | None, timeout: float) -> None:
        if timeout <= 0:
            return
        try:
            if ser is not None:
                select.select([ser.fileno()], [], [], timeout)
                return
        except (OSError, ValueError, serial.SerialException):
            pass  # unplugged meanwhile
        self._stop.wait(timeout)

    def _read(self) -> None:
        if self._ser is None:
            return
        try:
            self._inbuf += self._ser.read(4096)
        except (serial.SerialException, OSError):
            return
        buf = self._inbuf
        while buf:
            op = buf[0]
            if op not in ARGS:
                self.s.unknown += 1
                del buf[:1]
                continue
            n = ARGS[op]
            if n < 0:
                if len(buf) < 2:
                    return
                n = 1 + buf[1]
            if len(buf) < 1 + n:
                return
            cmd = bytes(buf[: 1 + n])
            del buf[: 1 + n]
            self.s.commands.append(cmd)
            self._execute(cmd)
            if self.on_command is not None:
                self.on_command(cmd)

    def _execute(self, cmd: bytes) -> None:
        s, op = self.s, cmd[0]
        if s.mode == 0 and op not in (oi.START, oi.BAUD):
            return  # Off: only Start wakes the OI
        if op == oi.START:
            s.mode = 1
            s.left = s.right = 0
        elif op in (oi.SAFE, 130):
            s.mode = 2
            if s.bumps & 0b1100:
                self._to_passive()
        elif op == oi.FULL:
            s.mode = 3
        elif op == oi.STOP:
            s.mode = 0
            s.left = s.right = 0
            s.streaming = False
        elif op == oi.RESET:
            self._reset()
        elif op == oi.DRIVE_DIRECT and s.mode >= 2:
            right, left = int.from_bytes(cmd[1:3], "big", signed=True), int.from_bytes(cmd[3:5], "big", signed=True)
            s.right, s.left = (max(-500, min(500, x)) for x in (right, left))
        elif op == oi.DRIVE and s.mode >= 2:
            vel = int.from_bytes(cmd[1:3], "big", signed=True)
            radius = int.from_bytes(cmd[3:5], "big", signed=True)
            s.left, s.right = _drive_wheels(max(-500, min(500, vel)), radius)
        elif op == oi.STREAM:
            s.stream = tuple(i for i in cmd[2:] if i in oi.SIZES)
            s.streaming = True
        elif op == oi.PAUSE_RESUME:
            s.streaming = bool(cmd[1]) and bool(s.stream)
        elif op in (oi.SENSORS, oi.QUERY_LIST):
            ids = cmd[1:] if op == oi.SENSORS else cmd[2:]
            values = self._values()
            self._write(b"".join(_packet_bytes(i, values) for i in ids if i in oi.SIZES))

    def _integrate(self, dt: float) -> None:
        s = self.s
        for i, mm_s in enumerate((s.left, s.right)):
            s.counts[i] += mm_s * dt / oi.MM_PER_COUNT

    def _values(self) -> dict[int, int]:
        s = self.s
        return {
            oi.BUMPS: s.bumps,
            oi.CHARGING: 0,
            oi.VOLTAGE: 16200,
            oi.CHARGE: 2400,
            oi.CAPACITY: 2700,
            oi.OI_MODE: s.mode,
            oi.REQ_RIGHT: s.right,
            oi.REQ_LEFT: s.left,
            oi.LEFT_COUNTS: _wrap16(s.counts[0]),
            oi.RIGHT_COUNTS: _wrap16(s.counts[1]),
        }

    def _send_frame(self) -> None:
        values = self._values()
        data = bytearray(oi.frame({i: values.get(i, 0) for i in self.s.stream}))
        if self._corrupt:
            self._corrupt -= 1
            data[-1] ^= 0x5A
        self._write(bytes(data))


def _wrap16(count: float) -> int:
    return ((math.floor(count) + 0x8000) & 0xFFFF) - 0x8000


def _packet_bytes(pid: int, values: dict[int, int]) -> bytes:
    return values.get(pid, 0).to_bytes(oi.SIZES[pid], "big", signed=pid in oi.SIGNED)


def _drive_wheels(vel: int, radius: int) -> tuple[int, int]:
    """Left and right wheel speeds for Drive's velocity and radius (spec p.13)."""
    if radius in (-32768, 32767):  # straight
        return vel, vel
    if radius == -1:  # turn in place clockwise
        return vel, -vel
    if radius == 1:
        return -vel, vel
    half = oi.WHEEL_BASE * 1000.0 / 2.0
    return round(vel * (radius - half) / radius), round(vel * (radius + half) / radius)
