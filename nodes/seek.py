"""SEEK: turns INTEGRATE's remembered door into attractive goal vectors for AVOID, which mixes them
with FEELFORCE's repulsion so the robot passes through even when the heading misses the door's centre
(Brooks 1986, wall-hugging level 2)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Force, Goal, Signal
from .module import NIL, Module, Outputs, Ports


class Seek(Module):
    inputs = {"integral": Goal}
    outputs = {"attract": Force, "done": Signal}

    @dataclass
    class Params:
        strength: float = 1.5
        arrive: float = 0.3  # [m]

    def step(self, ports: Ports, now: float) -> Outputs:
        g = ports.get("integral", Goal)
        if g is None or not ports.new("integral"):
            return {}
        if g.distance < self.p.arrive:
            self.state = NIL
            return {"done": Signal(1.0)}
        self.state = "seeking"
        return {"attract": Force(self.p.strength * math.cos(g.angle), self.p.strength * math.sin(g.angle))}
