"""An ODrive emulator — two axes answering CAN Simple on a python-can bus — written from ODrive's
published protocol description and firmware behaviour (0.5.x and 0.6.x heartbeat layouts).

Each axis boots IDLE in position control, as the firmware's defaults are; it follows Set_Controller_Mode,
Set_Axis_State, Set_Input_Vel (only in closed loop and velocity control, limited to ``vel_limit``),
Clear_Errors, Estop and Reboot; it sends Heartbeat every 100 ms and Get_Encoder_Estimates every 10 ms,
and answers a remote (or empty) Get_Encoder_Estimates. Faults to inject: an axis error, silence,
a reboot, garbage frames.
"""

from __future__ import annotations

import contextlib
import math
import random
import struct
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import can

from .. import odrive as cs
from . import Device

ERROR_ESTOP_REQUESTED = 0x4000  # fw 0.5 AXIS_ERROR_ESTOP_REQUESTED
POSITION_CONTROL = 3


@dataclass
class EmulatedAxis:
    node: int
    state: int = cs.AXIS_IDLE
    error: int = 0
    control_mode: int = POSITION_CONTROL
    input_mode: int = 1
    input_vel: float = 0.0
    vel: float = 0.0
    pos: float = 0.0
    received: list[tuple[int, bytes]] = field(default_factory=list)  # (cmd, data) in order


class ODriveEmulator(Device):
    name = "odrive-emulator"

    def __init__(
        self,
        bus_kwargs: Mapping[str, Any],
        nodes: tuple[int, ...] = (0, 1),
        *,
        firmware: str = "0.6",
        heartbeat_period: float = 0.1,
        encoder_period: float = 0.01,
        vel_limit: float = 2.0,
        seed: int = 0,
    ) -> None:
        super().__init__()
        self.bus_kwargs = dict(bus_kwargs)
        self.axes = {n: EmulatedAxis(n) for n in nodes}
        self.firmware = firmware
        self.heartbeat_period, self.encoder_period = heartbeat_period, encoder_period
        self.vel_limit = vel_limit
        self.lock = threading.Lock()
        self.rnd = random.Random(seed)
        self._silent_until = 0.0
        self._garbage = 0
        self.bus: can.BusABC | None = None
        #: called (on the emulator's thread) with (node, cmd, data) of every frame for an axis
        self.on_frame: Callable[[int, int, bytes], None] | None = None

    def _open(self) -> None:
        self.bus = can.Bus(**self.bus_kwargs)

    def _release(self) -> None:
        if self.bus is not None:
            self.bus.shutdown()

    # -- faults ------------------------------------------------------------------------------------

    def fail(self, node: int, error: int) -> None:
        """An axis error: the axis drops to IDLE and says so in its heartbeat."""
        with self.lock:
            ax = self.axes[node]
            ax.error |= error
            ax.state, ax.vel = cs.AXIS_IDLE, 0.0

    def silence(self, seconds: float) -> None:
        with self.lock:
            self._silent_until = time.monotonic() + seconds

    def reboot(self, node: int | None = None) -> None:
        with self.lock:
            for n in [node] if node is not None else list(self.axes):
                self._reboot(n)

    def garbage(self, n: int) -> None:
        with self.lock:
            self._garbage += n

    def snapshot(self) -> dict[int, EmulatedAxis]:
        with self.lock:
            return {n: EmulatedAxis(**{**a.__dict__, "received": list(a.received)}) for n, a in self.axes.items()}

    # -- the device --------------------------------------------------------------------------------

    def _run(self) -> None:
        assert self.bus is not None
        now = time.monotonic()
        next_hb = next_enc = last = now
        while not self._stop.is_set():
            msg = self.bus.recv(max(0.0, min(next_hb, next_enc) - time.monotonic()))
            now = time.monotonic()
            with self.lock:
                if msg is not None:
                    self._on(msg)
                self._integrate(now - last)
                last = now
                quiet = now < self._silent_until
                if now >= next_enc:
                    next_enc += self.encoder_period
                    if not quiet:
                        for ax in self.axes.values():
                            self._send_encoders(ax)
                if now >= next_hb:
                    next_hb += self.heartbeat_period
                    if not quiet:
                        for ax in self.axes.values():
                            self._send(ax.node, cs.HEARTBEAT, self._heartbeat(ax))
                if self._garbage:
                    self._send_garbage()

    def _send(self, node: int, cmd: int, data: bytes) -> None:
        assert self.bus is not None
        with contextlib.suppress(can.CanError):  # the bus is gone: a real ODrive would not notice either
            self.bus.send(can.Message(arbitration_id=cs.arbitration_id(node, cmd), data=data, is_extended_id=False))

    def _send_encoders(self, ax: EmulatedAxis) -> None:
        self._send(ax.node, cs.GET_ENCODER_ESTIMATES, struct.pack("<ff", ax.pos, ax.vel))

    def _heartbeat(self, ax: EmulatedAxis) -> bytes:
        if self.firmware == "0.5":
            return struct.pack("<IBBBB", ax.error, ax.state, 0, 0, 0x80)  # trajectory done
        return struct.pack("<IBBBB", ax.error, ax.state, 0, 1, 0)  # procedure result 0, trajectory done

    def _send_garbage(self) -> None:
        for _ in range(self._garbage):
            node = self.rnd.choice([*self.axes, 40])
            cmd = self.rnd.choice([cs.HEARTBEAT, cs.GET_ENCODER_ESTIMATES, 0x1F])
            size = self.rnd.choice([1, 3, 8])
            data = bytes(self.rnd.randrange(256) for _ in range(size))
            if size == 8 and cmd != 0x1F:  # a well-formed heartbeat is not garbage: CAN has a CRC
                data = struct.pack("<ff", math.nan, math.inf)
                cmd = cs.GET_ENCODER_ESTIMATES
            self._send(node, cmd, data)
        self._garbage = 0

    def _on(self, msg: can.Message) -> None:
        if msg.is_extended_id:
            return
        ax = self.axes.get(msg.arbitration_id >> 5)
        if ax is None:
            return
        cmd, data = msg.arbitration_id & 0x1F, bytes(msg.data)
        ax.received.append((cmd, data))
        if self.on_frame is not None:
            self.on_frame(ax.node, cmd, data)
        if cmd == cs.SET_AXIS_STATE and len(data) >= 4:
            want = struct.unpack_from("<I", data)[0]
            if want == cs.AXIS_CLOSED_LOOP and ax.error == 0:
                ax.state = want
            elif want == cs.AXIS_IDLE:
                ax.state, ax.vel = want, 0.0
        elif cmd == cs.SET_CONTROLLER_MODE and len(data) >= 8:
            ax.control_mode, ax.input_mode = struct.unpack_from("<II", data)
        elif cmd == cs.SET_INPUT_VEL and len(data) >= 8:
            vel = struct.unpack_from("<ff", data)[0]
            if math.isfinite(vel):
                ax.input_vel = vel
        elif cmd == cs.CLEAR_ERRORS:
            ax.error = 0
        elif cmd == cs.ESTOP:
            ax.error |= ERROR_ESTOP_REQUESTED
            ax.state, ax.vel = cs.AXIS_IDLE, 0.0
        elif cmd == cs.REBOOT:
            self._reboot(ax.node)
        elif cmd == cs.GET_ENCODER_ESTIMATES and (msg.is_remote_frame or not data):
            self._send_encoders(ax)

    def _reboot(self, node: int) -> None:
        """Back to the state at power-on (IDLE, no error, position 0); the log of frames received stays."""
        self.axes[node] = EmulatedAxis(node, received=self.axes[node].received)

    def _integrate(self, dt: float) -> None:
        for ax in self.axes.values():
            driving = ax.state == cs.AXIS_CLOSED_LOOP and ax.control_mode == cs.VELOCITY_CONTROL
            ax.vel = max(-self.vel_limit, min(self.vel_limit, ax.input_vel)) if driving else 0.0
            ax.pos += ax.vel * dt
