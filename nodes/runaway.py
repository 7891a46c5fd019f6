"""RUNAWAY: watches the magnitude of the composite force; if something has got too close, commands
a run away along the force: a heading and a distance (Brooks 1986, level 0)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Force, Heading
from .module import NIL, Module, Outputs, Ports


class Runaway(Module):
    inputs = {"force": Force}
    outputs = {"heading": Heading}

    @dataclass
    class Params:
        threshold: float = 1.2  # |force| above which the robot flees
        distance: float = 0.5  # how far to run [m]

    def step(self, ports: Ports, now: float) -> Outputs:
        f = ports.get("force", Force)
        if f is None or not ports.new("force"):
            return {}
        if math.hypot(f.x, f.y) <= self.p.threshold:
            self.state = NIL
            return {}
        self.state = "fleeing"
        return {"heading": Heading(math.atan2(f.y, f.x), self.p.distance)}
