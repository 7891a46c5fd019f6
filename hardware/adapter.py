"""The hardware-adapter process: the only process that touches hardware.

It takes the motor commands of TURN and FORWARD (each on its own input, added together), and publishes
sonar, odometry, encoders, bump and the motor command actually applied. With a simulated base it also
publishes the bus clock and paces the simulation at ``speed`` times real time.

Safety, whatever the backend:

- a watchdog: each motor input counts only for ``watchdog`` bus seconds after its last valid message;
  with no valid command, the motors are at zero;
- every command is clamped to the base's limits and non-finite values are rejected (the codec already
  drops NaN and inf: they never reach the motors);
- an e-stop key (``subsume/<robot>/hw/estop``) zeroes the motors while active;
- zero velocity is commanded first on shutdown, and first on start.
"""

from __future__ import annotations

import json
import logging
import math
import os
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from ..bus import keys
from ..bus.config import BusSettings
from ..bus.mediation import SeqFilter
from ..bus.messages import Bump, Clock, Encoders, EStop, Message, Odometry, Sonar, Velocity, decode, encode
from ..bus.process import BusProcess
from ..errors import MessageError
from .base import MotorBase

log = logging.getLogger("subsume.adapter")

FRAME = 0.05  # bus seconds between sensor frames (20 Hz, the paper's sonar rate)


class Adapter(BusProcess):
    node = "robot"

    def __init__(
        self,
        settings: BusSettings,
        robot: str,
        base: MotorBase,
        routes: Mapping[str, str],
        *,
        watchdog: float = 0.3,
        speed: float = 1.0,
        duration: float | None = None,
        track: str | None = None,
        meta: dict[str, object] | None = None,
        routes_for: Callable[[str], Mapping[str, str]] | None = None,
    ) -> None:
        super().__init__(settings, robot, "robot", clock_mode="wall" if base.simulated else "auto")
        self.base = base
        self.base.stop()
        self.watchdog = watchdog
        self.speed = speed
        self.duration = duration
        self.track_path = track
        self.meta = meta or {}
        self._lock = threading.Lock()
        self._cmd: dict[str, tuple[float, float, float]] = {}  # input -> (v, w, bus time received)
        self._estop = False
        self._reset_base = False  # asked on Zenoh's thread, done on the adapter's loop, which owns the device
        self.sim_t = 0.0
        # watchdog_stops: an input went silent while it still commanded motion (the fault the watchdog
        # is for); quiet_ends: it went silent after commanding zero (TURN or FORWARD done: normal)
        # late_frames: sim frames put over a frame after their wall deadline (the world waits: see _run_sim)
        self.counters.update({"watchdog_stops": 0, "quiet_ends": 0, "estops": 0, "late_frames": 0})
        self._expired: set[str] = set()
        self.routes_for = routes_for
        self._subs: dict[tuple[str, str], Any] = {}
        self._route(routes)
        self.bus.subscribe(keys.estop(robot), self._on_estop)
        self._out = {p: keys.out(robot, "robot", p) for p in ("sonar", "odometry", "encoders", "bump", "motors")}
        self._truth_key = keys.sim(robot, "pose")
        self._clock_key = keys.clock(robot)
        self.wall_started = time.monotonic()

    def _route(self, routes: Mapping[str, str]) -> None:
        want = {(p, k) for p, k in routes.items() if p in ("turn", "forward")}
        for gone in set(self._subs) - want:
            self.bus.unsubscribe(self._subs.pop(gone))
        for port, key in sorted(want - set(self._subs)):
            self._subs[(port, key)] = self.bus.subscribe(key, self._motor_handler(port))

    def rewire(self, system: str) -> None:
        if self.routes_for is not None:
            self._route(self.routes_for(system))

    def now(self) -> float:
        return self.sim_t if self.base.simulated else self.clock.now()

    def _motor_handler(self, port: str):  # type: ignore[no-untyped-def]
        seq = SeqFilter()

        def handler(_key: str, payload: bytes) -> None:
            got = self.receive(port, payload, Velocity, seq)
            if got is None:
                return
            msg = got[1]
            self.counters["in"] += 1
            with self._lock:
                self._cmd[port] = (msg.v, msg.w, self.now())
            if not self.base.simulated:
                self.wake.set()  # a device gets the command now, not at the loop's next tick

        return handler

    def _on_estop(self, _key: str, payload: bytes) -> None:
        try:
            _, msg = decode(payload)
        except MessageError as err:
            self.drop("estop", err)
            # a garbled e-stop is treated as an e-stop: the safe reading of an unreadable message
            msg = EStop(True)
        if not isinstance(msg, EStop):  # readable, and not an e-stop: a counted drop, like any wire's
            self.drop("estop", f"{msg.kind} message on the e-stop key")
            return
        if msg.active and not self._estop:
            self.counters["estops"] += 1
        self._estop = msg.active

    def command(self) -> tuple[float, float]:
        """The motor command now: the sum of the inputs the watchdog still trusts."""
        now = self.now()
        v = w = 0.0
        live = False
        with self._lock:
            for port, (cv, cw, at) in self._cmd.items():
                if now - at <= self.watchdog:
                    v += cv
                    w += cw
                    live = True
                    self._expired.discard(port)
                elif port not in self._expired:
                    self._expired.add(port)
                    self.counters["watchdog_stops" if (cv or cw) else "quiet_ends"] += 1
        if not live:
            return 0.0, 0.0
        if self._estop:
            return 0.0, 0.0
        return v, w

    def control(self, cmd: str, msg: Message) -> None:
        if cmd == "reset":
            self._reset_base = True

    def state(self) -> str:
        if self._estop:
            return "estop"
        if self.base.fault:
            return f"fault: {self.base.fault}"
        state = "driving" if self.base.last_command != (0.0, 0.0) else "stopped"
        stops = self.counters["watchdog_stops"]
        return f"{state} (watchdog stopped motion {stops}x)" if stops else state

    def beat(self, force: bool = False) -> None:
        self.counters.update(self.base.health())
        super().beat(force)

    # -- the loop -------------------------------------------------------------------------------

    def run(self) -> int:
        self.install_signals()
        self.announce()
        try:
            if self.base.simulated:
                self._run_sim()
            else:
                self._run_device()
        finally:
            try:
                self.base.close()
                self.publish(self._out["motors"], "motors", Velocity(0.0, 0.0), self.now())
            finally:
                self.write_track()
                self.close()
        return 0

    def _publish(self, r) -> None:  # type: ignore[no-untyped-def]
        now = r.t if self.base.simulated else self.now()
        if self.base.simulated:
            self.bus.put(self._clock_key, self._encode_clock(now))
        # the pose first: a module that steps on the sonar frame (FEELFORCE, FREESPACE) then has the pose
        # the frame was taken at, as in the lock-step executor, not the one a frame before
        x, y, th, s, v, w = r.odometry
        self.publish(self._out["odometry"], "odometry", Odometry(x, y, th, s, v, w), now)
        if r.sonar is not None:
            self.publish(self._out["sonar"], "sonar", Sonar(tuple(r.sonar), 6.0, math.radians(15.0)), now)
        self.publish(self._out["encoders"], "encoders", Encoders(*r.encoders), now)
        self.publish(self._out["bump"], "bump", Bump(r.bump), now)
        cv, cw = self.base.last_command
        self.publish(self._out["motors"], "motors", Velocity(cv, cw), now)
        if self.base.simulated:  # ground truth, for viewers and scoring only: no module subscribes to it
            sim = self.base.sim  # type: ignore[attr-defined]
            x, y, th = sim.pose
            self.publish(self._truth_key, "truth", Odometry(x, y, th, sim.collisions, cv, cw), now)

    def _encode_clock(self, t: float) -> bytes:
        return encode(Clock(t, self.speed), self._header("clock", t))

    def _run_sim(self) -> None:
        sim = self.base.sim  # type: ignore[attr-defined]
        steps_per_frame = max(1, round(FRAME / sim.dt))
        wall_per_frame = FRAME / self.speed
        self._await_listeners()
        deadline = time.monotonic()
        self._publish(sim.read())
        next_track = 10.0
        while not self.stop.is_set():
            for _ in range(steps_per_frame):
                self.base.drive(*self.command())
                sim.step()
                self.sim_t = sim.t
            self._publish(sim.read())
            if self.duration is not None and self.sim_t >= self.duration - 1e-9:
                break
            if self.sim_t >= next_track:
                next_track += 10.0
                self.write_track()
            self.service()
            deadline += wall_per_frame
            delay = deadline - time.monotonic()
            if delay > 0:
                self.stop.wait(delay)
            elif delay < -wall_per_frame:
                # More than a frame late (this process was descheduled): the world waits for the robot.
                # Catching up would put frames back to back, sim time racing on with no wall time for
                # the modules to answer them, and the watchdog would stop motors commanded on time.
                # (Less than a frame late, the next frame comes early: the jitter of a sleep, absorbed.)
                self.counters["late_frames"] += 1
                deadline = time.monotonic()

    def _await_listeners(self, timeout: float = 2.0) -> None:
        """Hold sim time at 0 until a module's subscription to the sonar has reached this process (level
        0 reads it): frames put before then reach nobody, and at speed 8 the first 50 ms of wall time lost
        would be 0.4 s of the robot's life the modules never saw (the lock-step executor loses none)."""
        if not self.bus.wait_subscribed(self._out["sonar"], timeout):
            log.info("nobody listens on %s after %g s: the simulation starts anyway", self._out["sonar"], timeout)

    def _run_device(self) -> None:
        """Every ``period``, and at once when a motor command arrives: command, then collect readings."""
        period = 0.02
        while not self.stop.is_set():
            self.wake.clear()  # before the work: a command arriving during it makes the wait below return
            if self._reset_base:
                self._reset_base = False
                self.base.reset()
            self.base.drive(*self.command())
            r = self.base.poll(period)
            if r is not None:
                self._publish(r)
            self.service()
            self.wake.wait(period)

    def write_track(self) -> None:
        """Write the ground truth recorded so far (atomically: a crash never loses what was written)."""
        if not self.track_path or not self.base.simulated:
            return
        sim = self.base.sim  # type: ignore[attr-defined]
        tr = sim.track
        data = {
            **self.meta,
            "world": sim.world.name,
            "sim_time": sim.t,
            "wall_time": time.monotonic() - self.wall_started,
            "speed": self.speed,
            "collisions": sim.collisions,
            "collision_events": tr.collisions,
            "commands_clamped": self.base.counters.clamped,
            "commands_rejected": self.base.counters.rejected,
            "watchdog_stops": self.counters["watchdog_stops"],
            "quiet_ends": self.counters["quiet_ends"],
            "late_frames": self.counters["late_frames"],
            "drops": self.counters["drops"],
            "t": tr.t,
            "x": tr.x,
            "y": tr.y,
            "theta": tr.theta,
            "clearance": tr.clearance,
        }
        path = Path(self.track_path)
        tmp = path.with_suffix(path.suffix + f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(data))
        tmp.replace(path)
