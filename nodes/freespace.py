"""FREESPACE: finds corridors of free space by picking the longest sonar return above a threshold
(Brooks 1986, level 2; the paper's future stereo vision replaced by sonar, as its text allows)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Goal, Sonar
from .module import NIL, Module, Outputs, Ports, wrap_angle


class Freespace(Module):
    inputs = {"sonar": Sonar}
    outputs = {"freeway": Goal}

    @dataclass
    class Params:
        threshold: float = 3.0  # shortest return that counts as a freeway [m]

    def step(self, ports: Ports, now: float) -> Outputs:
        ring = ports.get("sonar", Sonar)
        if ring is None or not ports.new("sonar"):
            return {}
        i = max(range(len(ring.ranges)), key=lambda k: ring.ranges[k])
        d = ring.ranges[i]
        if d < self.p.threshold:
            self.state = NIL
            return {}
        self.state = "found"
        a = wrap_angle(ring.angle0 + i * 2 * math.pi / len(ring.ranges))
        return {"freeway": Goal(a, d)}
