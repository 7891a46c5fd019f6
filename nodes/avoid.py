"""AVOID: adds an attractive vector (WANDER's heading, WALL's vector, PATHPLAN's or SEEK's goal) to
FEELFORCE's repulsive force and sends the resulting heading on to TURN, suppressing RUNAWAY: the
heading "usually points in roughly the right direction, but is perturbed to avoid any obvious
obstacles" (Brooks 1986, level 1). The same module serves the wandering and the wall-hugging robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Force, Heading
from .module import Module, Outputs, Ports


class Avoid(Module):
    inputs = {"force": Force, "attract": Force}
    outputs = {"heading": Heading}

    @dataclass
    class Params:
        repulsion: float = 1.0  # weight of the repulsive force in the sum
        distance: float = 2.0  # the longest leg it commands [m]; shorter for weaker vectors
        stale: float = 1.0  # a force older than this [s] is ignored

    def step(self, ports: Ports, now: float) -> Outputs:
        att = ports.get("attract", Force)
        if att is None or not ports.new("attract"):
            return {}
        force = ports.fresh("force", Force, now, self.p.stale)
        x, y = att.x, att.y
        if force is not None:
            x += self.p.repulsion * force.x
            y += self.p.repulsion * force.y
        if x == 0.0 and y == 0.0:
            return {}
        self.state = "steering"
        dist = min(self.p.distance, math.hypot(att.x, att.y))
        return {"heading": Heading(math.atan2(y, x), dist)}
