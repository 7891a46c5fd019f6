"""WANDER: every 10 seconds or so, a new random heading for the robot, sent as an attractive vector
for AVOID to combine with the repulsive force (Brooks 1986, level 1). Seeded, so runs repeat."""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from ..bus.messages import Force
from .module import Module, Outputs, Ports


class Wander(Module):
    inputs = {}
    outputs = {"attract": Force}

    @dataclass
    class Params:
        period: float = 10.0  # [s] between new headings
        strength: float = 2.0  # magnitude of the vector; AVOID travels at most this far [m]
        spread: float = 3.14159  # headings are uniform in ±spread around straight ahead [rad]
        seed: int = 0

    def __init__(self, **params: object) -> None:
        super().__init__(**params)
        self.period = self.p.period
        self.rng = random.Random(self.p.seed)

    def step(self, ports: Ports, now: float) -> Outputs:
        a = self.rng.uniform(-self.p.spread, self.p.spread)
        self.state = "wandering"
        return {"attract": Force(self.p.strength * math.cos(a), self.p.strength * math.sin(a))}
