"""FREESPACE: finds corridors of free space by picking the longest sonar return above a threshold
(Brooks 1986, level 2; the paper's future stereo vision replaced by sonar, as its text allows).

Of the long returns it prefers the one that leads somewhere new: it remembers, from odometry, how
long the robot has spent in each cell of a coarse grid, and weighs each return by how little time
was spent where it ends. The longest return of a room is usually across it, back where the robot
came from; the one through a door leads out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Goal, Odometry, Sonar
from .module import NIL, Module, Outputs, Ports, wrap_angle


class Freespace(Module):
    inputs = {"sonar": Sonar, "odometry": Odometry}
    outputs = {"freeway": Goal}

    @dataclass
    class Params:
        threshold: float = 3.0  # shortest return that counts as a freeway [m]
        cell: float = 1.0  # [m] of the grid of where the robot has been
        familiar: float = 20.0  # [s] spent in a cell that halve the appeal of a freeway ending there
        short: float = 1.0  # judge a freeway by the cell this far short of its echo [m]

    def reset(self) -> None:
        super().reset()
        self.spent: dict[tuple[int, int], float] = {}
        self.last: Odometry | None = None
        self.last_t = 0.0

    def key(self, x: float, y: float) -> tuple[int, int]:
        return (math.floor(x / self.p.cell), math.floor(y / self.p.cell))

    def step(self, ports: Ports, now: float) -> Outputs:
        odo = ports.get("odometry", Odometry)
        if ports.new("odometry") and odo is not None:
            if self.last is not None:
                k = self.key(odo.x, odo.y)
                self.spent[k] = self.spent.get(k, 0.0) + max(0.0, min(1.0, now - self.last_t))
            self.last, self.last_t = odo, now
        ring = ports.get("sonar", Sonar)
        if ring is None or not ports.new("sonar"):
            return {}
        best, best_score = None, 0.0
        for i, d in enumerate(ring.ranges):
            if d < self.p.threshold:
                continue
            a = wrap_angle(ring.bearing(i))
            score = d
            if odo is not None:
                reach = d - self.p.short
                end = self.key(odo.x + reach * math.cos(odo.theta + a), odo.y + reach * math.sin(odo.theta + a))
                score = d * self.p.familiar / (self.p.familiar + self.spent.get(end, 0.0))
            if score > best_score:
                best, best_score = (a, d), score
        if best is None:
            self.state = NIL
            return {}
        self.state = "found"
        return {"freeway": Goal(*best)}
