"""COLLIDE: monitors just the front two sonars; while something is in the robot's path it sends
"halt" to FORWARD, which then allows no forward motion, only turning (Brooks 1986, level 0)."""

from __future__ import annotations

from dataclasses import dataclass

from ..bus.messages import Halt, Sonar
from .module import NIL, Module, Outputs, Ports


class Collide(Module):
    inputs = {"sonar": Sonar}
    outputs = {"halt": Halt}

    @dataclass
    class Params:
        distance: float = 0.35  # an echo this close in front [m] is in the path

    def step(self, ports: Ports, now: float) -> Outputs:
        ring = ports.get("sonar", Sonar)
        if ring is None or not ports.new("sonar"):
            return {}
        front = min(ring.ranges[0], ring.ranges[-1])  # the two sonars either side of the nose
        if front < self.p.distance:
            self.state = "halting"
            return {"halt": Halt(True)}
        if self.state == "halting":
            self.state = NIL
            return {"halt": Halt(False)}
        return {}
