"""PATHPLAN: takes INTEGRATE's goal (an angle and a distance) and tries to reach it, suppressing
the input to AVOID so that its headings replace WANDER's; when the dead-reckoned position is close
to the goal it terminates (Brooks 1986, level 2)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Force, Goal, Signal
from .module import NIL, Module, Outputs, Ports


class Pathplan(Module):
    inputs = {"integral": Goal}
    outputs = {"attract": Force, "done": Signal}

    @dataclass
    class Params:
        arrive: float = 0.4  # close enough [m]
        strength: float = 2.0  # the longest leg asked of AVOID [m]

    def step(self, ports: Ports, now: float) -> Outputs:
        g = ports.get("integral", Goal)
        if g is None or not ports.new("integral"):
            return {}
        if g.distance < self.p.arrive:
            self.state = NIL
            return {"done": Signal(1.0)}
        self.state = "pursuing"
        m = min(self.p.strength, g.distance)
        return {"attract": Force(m * math.cos(g.angle), m * math.sin(g.angle))}
