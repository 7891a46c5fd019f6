"""DOOR: a door is a long sonar return flanked by two short ones. The model only holds over a range
of distances: too far and the door's sides fill the beam (no long return), too close and several
long returns show through it; so a candidate is valid only when the flanks are within that range
(Brooks 1986, wall-hugging level 2)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Goal, Sonar
from .module import NIL, Module, Outputs, Ports, wrap_angle


class Door(Module):
    inputs = {"sonar": Sonar}
    outputs = {"door": Goal}

    @dataclass
    class Params:
        long: float = 2.5  # the middle return must be at least this long [m]
        near: float = 0.3  # flanks closer than this: too close to judge [m]
        far: float = 1.6  # flanks farther than this: too far, the pattern is not a door [m]
        ratio: float = 2.0  # the middle return is this many times longer than its flanks
        similar: float = 0.5  # the two flanks (the door's jambs) differ by at most this [m]
        lateral: float = 20.0  # only sonars within this of abeam [degrees]: doors are in the walls beside

    def step(self, ports: Ports, now: float) -> Outputs:
        ring = ports.get("sonar", Sonar)
        if ring is None or not ports.new("sonar"):
            return {}
        r = ring.ranges
        n = len(r)
        best = None
        for i in range(n):
            a = wrap_angle(ring.angle0 + i * 2 * math.pi / n)
            if abs(abs(a) - math.pi / 2) > math.radians(self.p.lateral):
                continue  # along a corridor the pattern shows fore and aft: not a door
            left, right = r[(i - 1) % n], r[(i + 1) % n]
            flank = max(left, right)
            if (
                r[i] >= self.p.long
                and self.p.near <= min(left, right)
                and flank <= self.p.far
                and r[i] >= self.p.ratio * flank
                and abs(left - right) <= self.p.similar
                and (best is None or flank < best[1])
            ):
                best = (a, flank, (left + right) / 2)
        if best is None:
            self.state = NIL
            return {}
        a, _, d = best
        self.state = "seen"
        return {"door": Goal(a, d)}
