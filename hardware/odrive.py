"""The ``odrive`` backend: two ODrive axes (left and right wheel) over CAN, with the CAN Simple protocol.

CAN Simple, as ODrive publishes it (docs ``can-protocol``, firmware 0.5.6 and 0.6.10 DBC files): an
11-bit id ``node_id << 5 | cmd_id``, little-endian payloads, IEEE float32. This backend puts each
axis in velocity control (Set_Controller_Mode 2, passthrough or ramped input) and closed loop
(Set_Axis_State 8), then drives with Set_Input_Vel in turns/s at the motor. It reads Heartbeat
(axis error and state, every 100 ms by default) and Get_Encoder_Estimates (position in turns).

Safety: a heartbeat missing for ``heartbeat_timeout`` or an axis reporting an error is a fault: both
wheels are commanded to zero (a differential base with one wheel driving would spin) until the fault
clears. An axis that left closed loop without an error (a reboot, a brown-out) is re-armed with
backoff; an axis error is not cleared by itself: ``subsume reset robot`` sends Clear_Errors. A CAN
interface that fails is reopened with backoff.
"""

from __future__ import annotations

import contextlib
import logging
import math
import struct
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import can

from .base import Limits, MotorBase, Readings
from .link import Backoff
from .odometry import DiffDrive
from .options import Options

log = logging.getLogger("subsume.odrive")

# -- CAN Simple --------------------------------------------------------------------------------------

HEARTBEAT, ESTOP, SET_AXIS_STATE, GET_ENCODER_ESTIMATES = 0x01, 0x02, 0x07, 0x09
SET_CONTROLLER_MODE, SET_INPUT_VEL, SET_LIMITS, REBOOT, CLEAR_ERRORS = 0x0B, 0x0D, 0x0F, 0x16, 0x18
AXIS_IDLE, AXIS_CLOSED_LOOP = 1, 8
CLOSE_WAIT = 0.5  # [s] how long close() waits for the axes' heartbeats to say idle (they beat every 0.1 s)
VELOCITY_CONTROL = 2
INPUT_MODES = {"passthrough": 1, "vel_ramp": 2}
AXIS_STATES = {0: "undefined", 1: "idle", 2: "startup", 3: "full calibration", 4: "motor calibration",
               6: "index search", 7: "encoder offset calibration", 8: "closed loop", 9: "lockin spin",
               10: "direction find", 11: "homing"}  # fmt: skip


def arbitration_id(node: int, cmd: int) -> int:
    return (node << 5) | cmd


def set_axis_state(node: int, state: int) -> tuple[int, bytes]:
    return arbitration_id(node, SET_AXIS_STATE), struct.pack("<I4x", state)  # 8 bytes, as the DBC files have it


def set_controller_mode(node: int, control_mode: int, input_mode: int) -> tuple[int, bytes]:
    return arbitration_id(node, SET_CONTROLLER_MODE), struct.pack("<II", control_mode, input_mode)


def set_input_vel(node: int, turns_s: float, torque_ff: float = 0.0) -> tuple[int, bytes]:
    return arbitration_id(node, SET_INPUT_VEL), struct.pack("<ff", turns_s, torque_ff)


def clear_errors(node: int, firmware: str) -> tuple[int, bytes]:
    """Clear_Errors: no data in firmware 0.5, one byte (0: clear, do not identify) in 0.6."""
    return arbitration_id(node, CLEAR_ERRORS), b"" if firmware == "0.5" else b"\x00"


@dataclass
class Heartbeat:
    axis_error: int
    axis_state: int
    flags: int  # fw 0.5: bytes 5-7 error flags; fw 0.6: procedure result and trajectory-done


def decode_heartbeat(data: bytes) -> Heartbeat:
    error, state, b5, b6, b7 = struct.unpack("<IBBBB", data)
    return Heartbeat(error, state, b5 | b6 << 8 | b7 << 16)


def decode_encoder_estimates(data: bytes) -> tuple[float, float]:
    pos, vel = struct.unpack("<ff", data)
    return pos, vel


# -- the backend -------------------------------------------------------------------------------------


@dataclass
class Axis:
    name: str
    node: int
    direction: int  # +1 or -1: which way the motor turns for the wheel to roll forward
    heartbeat_at: float = 0.0
    state: int = 0
    error: int = 0
    pos: float | None = None  # turns at the motor
    fresh: bool = False
    alive: bool = False


class ODriveBase(MotorBase):
    """A differential base with one ODrive axis per wheel on a CAN bus."""

    def __init__(
        self,
        bus_kwargs: Mapping[str, Any],
        *,
        left_node: int = 0,
        right_node: int = 1,
        left_direction: int = -1,
        right_direction: int = 1,
        wheel_radius: float = 0.08,
        wheel_base: float = 0.40,
        gear_ratio: float = 1.0,
        cpr: int = 8192,
        firmware: str = "0.6",
        input_mode: str = "passthrough",
        heartbeat_timeout: float = 0.5,
        limits: Limits | None = None,
    ) -> None:
        super().__init__(limits or Limits(0.5, 2.0))
        self.bus_kwargs = dict(bus_kwargs)
        self.axes = (Axis("left", left_node, left_direction), Axis("right", right_node, right_direction))
        self.by_node = {a.node: a for a in self.axes}
        self.radius, self.gear, self.cpr = wheel_radius, gear_ratio, cpr
        self.firmware, self.input_mode = firmware, INPUT_MODES[input_mode]
        self.heartbeat_timeout = heartbeat_timeout
        self.odo = DiffDrive(wheel_base)
        self.bus: can.BusABC | None = None
        self.backoff = Backoff()
        self.arm_backoff = Backoff(0.2, 2.0)
        self.fault: str | None = "not connected yet"
        self._wheel_turns = [0.0, 0.0]
        self.counters.extra.update(
            {"frames": 0, "garbage_frames": 0, "foreign_frames": 0, "can_error_frames": 0, "heartbeat_lost": 0,
             "axis_errors": 0, "rearms": 0, "reconnects": 0, "link_faults": 0}
        )  # fmt: skip
        self._connect(time.monotonic())

    # -- the link ------------------------------------------------------------------------------------

    def _connect(self, now: float) -> None:
        try:
            self.bus = can.Bus(**self.bus_kwargs)
        except (can.CanError, OSError, ValueError) as err:
            self._lost(f"cannot open CAN {self._where()}: {err}", now)
            return
        for a in self.axes:
            a.heartbeat_at, a.alive, a.pos = now, False, None
        self.fault = None
        self._arm(now)
        log.info("odrive: on CAN %s, axes %s", self._where(), ", ".join(f"{a.name}=node {a.node}" for a in self.axes))

    def _where(self) -> str:
        kw = self.bus_kwargs
        return f"{kw.get('interface', '?')}:{kw.get('channel', '?')}"

    def _lost(self, reason: str, now: float) -> None:
        if self.fault is None or not self.fault.startswith(("cannot open", "CAN ")):
            self.counters.extra["link_faults"] += 1
            log.error("odrive: %s (retrying with backoff)", reason)
        self.fault = reason
        self.counters.errors += 1
        if self.bus is not None:
            with contextlib.suppress(can.CanError, OSError):
                self.bus.shutdown()
            self.bus = None
        self.backoff.failed(now)

    def _send(self, frame: tuple[int, bytes]) -> bool:
        if self.bus is None:
            return False
        arb, data = frame
        try:
            self.bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
        except (can.CanError, OSError) as err:
            self._lost(f"CAN send on {self._where()} failed: {err}", time.monotonic())
            return False
        return True

    def _arm(self, now: float) -> None:
        """Velocity control, then closed loop, on every axis not in error."""
        for a in self.axes:
            if a.error == 0:
                self._send(set_controller_mode(a.node, VELOCITY_CONTROL, self.input_mode))
                self._send(set_input_vel(a.node, 0.0))
                self._send(set_axis_state(a.node, AXIS_CLOSED_LOOP))
        self.arm_backoff.failed(now)

    # -- MotorBase hooks -----------------------------------------------------------------------------

    def _drive(self, v: float, w: float) -> None:
        if self.bus is None:
            return
        left, right = self.odo.wheels(v, w) if self.fault is None else (0.0, 0.0)
        for a, speed in zip(self.axes, (left, right), strict=True):
            if not self._send(set_input_vel(a.node, self._motor_turns(a, speed))):
                return

    def _motor_turns(self, a: Axis, wheel_m: float) -> float:
        return wheel_m / (2.0 * math.pi * self.radius) * self.gear * a.direction

    def poll(self, dt: float) -> Readings | None:
        now = time.monotonic()
        if self.bus is None:
            if self.backoff.due(now):
                self.counters.extra["reconnects"] += 1
                self._connect(now)
            return None
        for _ in range(1000):
            try:
                msg = self.bus.recv(0.0)
            except (can.CanError, OSError) as err:
                self._lost(f"CAN receive on {self._where()} failed: {err}", now)
                return None
            if msg is None:
                break
            self._frame(msg, now)
        self._supervise(now)
        if not all(a.fresh and a.pos is not None for a in self.axes):
            return None
        return self._reading(now)

    def _frame(self, msg: can.Message, now: float) -> None:
        extra = self.counters.extra
        if msg.is_error_frame:
            extra["can_error_frames"] += 1
            return
        axis = None if msg.is_extended_id else self.by_node.get(msg.arbitration_id >> 5)
        if axis is None:
            extra["foreign_frames"] += 1  # another device on the bus: not ours to judge
            return
        cmd, data = msg.arbitration_id & 0x1F, bytes(msg.data)
        if cmd == HEARTBEAT and len(data) == 8:
            hb = decode_heartbeat(data)
            axis.heartbeat_at, axis.state, axis.alive = now, hb.axis_state, True
            if hb.axis_error and not axis.error:
                extra["axis_errors"] += 1
                log.error("odrive: %s axis (node %d) reports error 0x%08X", axis.name, axis.node, hb.axis_error)
            axis.error = hb.axis_error
        elif cmd == GET_ENCODER_ESTIMATES and len(data) == 8:
            pos, vel = decode_encoder_estimates(data)
            if not (math.isfinite(pos) and math.isfinite(vel)):
                extra["garbage_frames"] += 1
                return
            axis.pos, axis.fresh = pos, True
        elif cmd in (HEARTBEAT, GET_ENCODER_ESTIMATES) and not (msg.is_remote_frame or len(data) == 0):
            extra["garbage_frames"] += 1  # a known message with the wrong length
            return
        extra["frames"] += 1

    def _supervise(self, now: float) -> None:
        faults = []
        for a in self.axes:
            silent = now - a.heartbeat_at
            if silent > self.heartbeat_timeout:
                if a.alive:
                    self.counters.extra["heartbeat_lost"] += 1
                a.alive = False
                faults.append(f"{a.name} axis (node {a.node}): no heartbeat for over {self.heartbeat_timeout:g} s")
            elif a.error:
                faults.append(f"{a.name} axis (node {a.node}): error 0x{a.error:08X}; `subsume reset robot` clears it")
        if not faults and any(a.state != AXIS_CLOSED_LOOP for a in self.axes):
            states = ", ".join(f"{a.name} {AXIS_STATES.get(a.state, a.state)}" for a in self.axes)
            faults.append(f"arming: {states}")
            if self.arm_backoff.due(now):
                self.counters.extra["rearms"] += 1
                self._arm(now)
        elif not faults:
            self.arm_backoff.succeeded()
        fault = "; ".join(faults) or None
        if fault != self.fault and fault and not fault.startswith("arming"):
            log.error("odrive: %s", fault)
        self.fault = fault

    def _reading(self, now: float) -> Readings:
        turns = []
        for a in self.axes:
            assert a.pos is not None
            a.fresh = False
            turns.append(a.pos / self.gear * a.direction)
        circumference = 2.0 * math.pi * self.radius
        dl, dr = ((t - old) * circumference for t, old in zip(turns, self._wheel_turns, strict=True))
        if self._have_turns:
            self.odo.advance(dl, dr, now - self._reading_at)
        self._wheel_turns, self._have_turns, self._reading_at = turns, True, now
        ticks = (round(turns[0] * self.cpr), round(turns[1] * self.cpr))
        return Readings(now, None, self.odo.odometry(), ticks, False)

    _have_turns = False
    _reading_at = 0.0

    def reset(self) -> None:
        """Clear the axes' errors and arm them again."""
        for a in self.axes:
            self._send(clear_errors(a.node, self.firmware))
            a.error = 0
        self.arm_backoff.succeeded()
        self._arm(time.monotonic())

    def _close(self) -> None:
        if self.bus is None:
            return
        sent = time.monotonic()
        for a in self.axes:
            self._send(set_input_vel(a.node, 0.0))
            self._send(set_axis_state(a.node, AXIS_IDLE))
        self._await_idle(sent, CLOSE_WAIT)
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None

    def _await_idle(self, sent: float, timeout: float) -> None:
        """Read the bus until every axis's heartbeat since ``sent`` says idle, for at most ``timeout``
        seconds: then the last commands are known to have arrived. Shut down at once and a link such as
        socketcand's TCP one can lose them: a socket closed with frames still unread resets the
        connection, and what it had not yet delivered goes with it."""
        deadline = sent + timeout
        while self.bus is not None:
            now = time.monotonic()
            if all(a.heartbeat_at > sent and a.state == AXIS_IDLE for a in self.axes):
                return
            if now >= deadline:
                log.warning("odrive: closing without every axis confirming idle within %g s", timeout)
                return
            try:
                msg = self.bus.recv(min(0.05, deadline - now))
            except (can.CanError, OSError):
                return
            if msg is not None:
                self._frame(msg, time.monotonic())

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], source: str) -> ODriveBase:
        """Build from the ``[odrive]`` table of a hardware file (or the matching CLI options)."""
        o = Options(cfg, source, "odrive")
        bus = {"interface": o.take("can_interface", str, "socketcan"), "channel": o.take("channel", str, "can0")}
        for name, typ in (("host", str), ("port", int), ("bitrate", int)):
            value = o.take(name, typ, None)
            if value is not None:
                bus[name] = value
        if bus["interface"] == "socketcand":
            bus.setdefault("host", "127.0.0.1")
            bus.setdefault("tcp_tune", True)
        nodes = {side: o.take(f"{side}_node", int, i, lo=0, hi=63) for i, side in enumerate(("left", "right"))}
        if nodes["left"] == nodes["right"]:
            raise o.error("right_node", f"both wheels on node {nodes['left']}: each axis needs its own node id")
        dirs = {side: o.take(f"{side}_direction", int, d) for side, d in (("left", -1), ("right", 1))}
        for side, d in dirs.items():
            if d not in (-1, 1):
                raise o.error(f"{side}_direction", f"{d}: +1 or -1")
        firmware = o.take("firmware", str, "0.6")
        if firmware not in ("0.5", "0.6"):
            raise o.error("firmware", f"{firmware!r}: 0.5 or 0.6 (the CAN Simple layouts this backend knows)")
        input_mode = o.take("input_mode", str, "passthrough")
        if input_mode not in INPUT_MODES:
            raise o.error("input_mode", f"{input_mode!r}: one of {', '.join(INPUT_MODES)}")
        kw = dict(
            left_node=nodes["left"],
            right_node=nodes["right"],
            left_direction=dirs["left"],
            right_direction=dirs["right"],
            wheel_radius=o.take("wheel_radius", float, 0.08, lo=0.005, hi=1.0),
            wheel_base=o.take("wheel_base", float, 0.40, lo=0.05, hi=5.0),
            gear_ratio=o.take("gear_ratio", float, 1.0, lo=0.01, hi=1000.0),
            cpr=o.take("cpr", int, 8192, lo=1, hi=1 << 24),
            firmware=firmware,
            input_mode=input_mode,
            heartbeat_timeout=o.take("heartbeat_timeout", float, 0.5, lo=0.15, hi=10.0),
            limits=Limits(o.take("v_max", float, 0.5, lo=0.01, hi=5.0), o.take("w_max", float, 2.0, lo=0.01, hi=20.0)),
        )
        o.done()  # every entry checked before the bus is opened
        return cls(bus, **kw)
