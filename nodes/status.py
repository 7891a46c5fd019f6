"""STATUS: watches TURN and FORWARD and says whether the robot is busy; at the completion of every
turn-and-drive it reports the motion the shaft encoders measured (Brooks 1986, level 2).

Motion is also reported every ``report`` seconds while busy, so that INTEGRATE stays current during
a long drive (on the MIT robot the drives were short).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Busy, Motion, Odometry
from .module import NIL, Module, Outputs, Ports, wrap_angle


class Status(Module):
    inputs = {"turn_busy": Busy, "forward_busy": Busy, "odometry": Odometry}
    outputs = {"busy": Busy, "motion": Motion}
    period = 0.5

    @dataclass
    class Params:
        report: float = 0.5  # [s] between motion reports while busy

    def reset(self) -> None:
        super().reset()
        self.ref: tuple[float, float, float] | None = None
        self.last_report = -math.inf
        self.last_busy = -math.inf

    def motion(self, odo: Odometry) -> Motion | None:
        if self.ref is None:
            self.ref = (odo.x, odo.y, odo.theta)
            return None
        x0, y0, t0 = self.ref
        dx, dy = odo.x - x0, odo.y - y0
        c, s = math.cos(t0), math.sin(t0)
        self.ref = (odo.x, odo.y, odo.theta)
        return Motion(c * dx + s * dy, -s * dx + c * dy, wrap_angle(odo.theta - t0))

    def step(self, ports: Ports, now: float) -> Outputs:
        odo = ports.get("odometry", Odometry)
        if odo is None:
            return {}
        if self.ref is None:
            self.motion(odo)
        tb, fb = ports.get("turn_busy", Busy), ports.get("forward_busy", Busy)
        busy = bool((tb and tb.busy) or (fb and fb.busy))
        was = self.state
        self.state = "busy" if busy else NIL
        out: Outputs = {}
        if was != self.state or now - self.last_busy >= self.period:
            out["busy"] = Busy(busy)  # on every change, and every period as a refresh
            self.last_busy = now
        completed = was == "busy" and not busy
        if completed or (busy and now - self.last_report >= self.p.report):
            m = self.motion(odo)
            self.last_report = now
            if m is not None:
                out["motion"] = m
        return out
