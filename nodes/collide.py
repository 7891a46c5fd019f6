"""COLLIDE: monitors just the front two sonars; while something is in the robot's path it sends
"halt" to FORWARD, which then allows no forward motion, only turning (Brooks 1986, level 0). The
robot also backs away tail first (TURN), so COLLIDE watches the rear two the same way, on "back".

It says its judgement of both ends on every sonar frame, halt or clear, not only when it changes:
FORWARD takes COLLIDE's silence for a fault (a COLLIDE killed or frozen guards nothing) and drives
no further that way until it speaks again."""

from __future__ import annotations

from dataclasses import dataclass

from ..bus.messages import Halt, Sonar
from .module import NIL, Module, Outputs, Ports


class Collide(Module):
    inputs = {"sonar": Sonar}
    outputs = {"halt": Halt, "back": Halt}

    @dataclass
    class Params:
        distance: float = 0.35  # an echo this close in front (or behind) [m] is in the path

    def reset(self) -> None:
        super().reset()
        self.blocked = {"halt": False, "back": False}

    def step(self, ports: Ports, now: float) -> Outputs:
        ring = ports.get("sonar", Sonar)
        if ring is None or not ports.new("sonar"):
            return {}
        r = ring.ranges
        half = len(r) // 2
        ends = {"halt": min(r[0], r[-1]), "back": min(r[half - 1], r[half])}  # either side of nose and tail
        out: Outputs = {}
        for port, d in ends.items():
            self.blocked[port] = d < self.p.distance
            out[port] = Halt(self.blocked[port])
        self.state = "halting" if self.blocked["halt"] else ("backing" if self.blocked["back"] else NIL)
        return out
