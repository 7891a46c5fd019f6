"""INTEGRATE: initialised with a goal (a freeway from LOOK, a door from DOOR), it accumulates the
robot's motion — STATUS's motion reports or odometry — into the goal's current bearing and distance,
and sends its latest result on its "integral" line (Brooks 1986, levels 2 of both robots)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Goal, Motion, Odometry
from .module import NIL, Module, Outputs, Ports, wrap_angle


class Integrate(Module):
    inputs = {"init": Goal, "motion": Motion, "odometry": Odometry}
    outputs = {"integral": Goal}

    @dataclass
    class Params:
        beyond: float = 0.0  # aim this far past the goal along its bearing [m]
        latch: float = math.inf  # while integrating, an init farther than this from the goal is ignored [m]

    def reset(self) -> None:
        super().reset()
        self.gx = self.gy = 0.0
        self.last: Odometry | None = None

    def move(self, dx: float, dy: float, dth: float) -> None:
        """The robot moved (dx, dy, dth) in its own frame: re-express the goal in the new frame."""
        x, y = self.gx - dx, self.gy - dy
        c, s = math.cos(dth), math.sin(dth)
        self.gx, self.gy = c * x + s * y, -s * x + c * y

    def step(self, ports: Ports, now: float) -> Outputs:
        odo = ports.get("odometry", Odometry)
        if ports.new("odometry") and odo is not None:
            if self.last is not None and self.state != NIL:
                l0 = self.last
                c, s = math.cos(l0.theta), math.sin(l0.theta)
                dx, dy = odo.x - l0.x, odo.y - l0.y
                self.move(c * dx + s * dy, -s * dx + c * dy, wrap_angle(odo.theta - l0.theta))
            self.last = odo
        init = ports.get("init", Goal)
        if ports.new("init") and init is not None:
            d = init.distance + self.p.beyond
            gx, gy = d * math.cos(init.angle), d * math.sin(init.angle)
            # a sighting of the same goal refines it; another one, while this one is pursued, waits:
            # two doors seen in turn must not make the robot spin between them
            if self.state == NIL or math.hypot(gx - self.gx, gy - self.gy) <= self.p.latch:
                self.gx, self.gy = gx, gy
                self.state = "integrating"
        m = ports.get("motion", Motion)
        if ports.new("motion") and m is not None and self.state != NIL:
            self.move(m.dx, m.dy, m.dtheta)
        if self.state == NIL or not (ports.new("init") or ports.new("motion") or ports.new("odometry")):
            return {}
        return {"integral": Goal(math.atan2(self.gy, self.gx), math.hypot(self.gx, self.gy))}
