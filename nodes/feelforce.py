"""FEELFORCE: every sonar return is a repulsive force falling off as the square of its distance;
the module sums them into one composite force vector (Brooks 1986, level 0)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Force, Sonar
from .module import Module, Outputs, Ports


class Feelforce(Module):
    inputs = {"sonar": Sonar}
    outputs = {"force": Force}

    @dataclass
    class Params:
        gain: float = 0.1  # force of an obstacle 1 m away
        floor: float = 0.1  # ranges below this count as this (no infinite forces)

    def step(self, ports: Ports, now: float) -> Outputs:
        ring = ports.get("sonar", Sonar)
        if ring is None or not ports.new("sonar"):
            return {}
        n = len(ring.ranges)
        fx = fy = 0.0
        for i, d in enumerate(ring.ranges):
            if d >= ring.max_range:
                continue  # no echo: nothing there
            a = ring.angle0 + i * 2 * math.pi / n
            f = self.p.gain / max(d, self.p.floor) ** 2
            fx -= f * math.cos(a)
            fy -= f * math.sin(a)
        self.state = "feeling"
        return {"force": Force(fx, fy)}
