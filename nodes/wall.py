"""WALL: a fixed-strength attractive vector at a fixed angle (usually 120°) to FEELFORCE's repulsive
force. AVOID adds the two: at the right distance their components normal to the wall cancel and the
tangential one drives the robot along it; too close, repulsion wins; too far, attraction angles it
back in. No model of a wall anywhere (Brooks 1986, wall-hugging level 1, Figure 7).

A negative angle keeps the wall on the robot's right, a positive one on its left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Force
from .module import Module, Outputs, Ports


class Wall(Module):
    inputs = {"force": Force}
    outputs = {"attract": Force}

    @dataclass
    class Params:
        strength: float = 1.0
        angle: float = -120.0  # [degrees] from the repulsive force
        feel: float = 0.05  # weaker forces mean no wall in sight: veer towards the wall side

    def step(self, ports: Ports, now: float) -> Outputs:
        f = ports.get("force", Force)
        if f is None or not ports.new("force"):
            return {}
        if math.hypot(f.x, f.y) < self.p.feel:
            # no wall in sight: head 30° towards the wall side (where the vector points when a wall
            # on that side is at the right distance), until one is felt
            self.state = "searching"
            a = math.radians(self.p.angle - math.copysign(90.0, self.p.angle))
            return {"attract": Force(self.p.strength * math.cos(a), self.p.strength * math.sin(a))}
        self.state = "following"
        a = math.atan2(f.y, f.x) + math.radians(self.p.angle)
        return {"attract": Force(self.p.strength * math.cos(a), self.p.strength * math.sin(a))}
