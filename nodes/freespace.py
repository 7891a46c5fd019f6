"""FREESPACE: finds corridors of free space by picking the longest sonar return above a threshold
(Brooks 1986, level 2; the paper's future stereo vision replaced by sonar, as its text allows).

Of the long returns it prefers the one that leads somewhere new: it remembers, from odometry, how
long the robot has spent in each cell of a coarse grid, and weighs each return by how little time
was spent where it ends. The longest return of a room is usually across it, back where the robot
came from; the one through a door leads out.

With ``heard`` (off unless a wiring file sets it), also by how long it has heard echoes from where
a return ends: the robot's legs end short of the walls, so the cells along its own room's walls are
seldom stood in and stay as new as the room through the door, and it crosses its own room again and
again. Those walls are heard all the time, the far room's wall through a door hardly ever. At 0.25
the wanderer reached a second room in 83 % of the sweep's multi-room worlds against 79 %, and was
hit no less (docs/robustness.md): the hits are the target not yet met, so it stays off.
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
        heard: float = 0.0  # a second of echoes heard from a cell counts as this long spent in it [s]; 0: off

    def reset(self) -> None:
        super().reset()
        self.spent: dict[tuple[int, int], float] = {}
        self.last: Odometry | None = None
        self.last_t = 0.0
        self.echoes: dict[tuple[int, int], float] = {}  # cell -> seconds its echoes were heard
        self.sonar_t: float | None = None

    def key(self, x: float, y: float) -> tuple[int, int]:
        return (math.floor(x / self.p.cell), math.floor(y / self.p.cell))

    def hear(self, ring: Sonar, odo: Odometry, dt: float) -> list[tuple[int, int]]:
        """The cell where each of ``ring``'s readings ends; ``dt`` counted for those that are echoes
        (a reading of ``max_range`` is none)."""
        cells = []
        for i, d in enumerate(ring.ranges):
            a = odo.theta + ring.bearing(i)
            k = self.key(odo.x + d * math.cos(a), odo.y + d * math.sin(a))
            if d < ring.max_range:
                self.echoes[k] = self.echoes.get(k, 0.0) + dt
            cells.append(k)
        return cells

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
        ends = None  # each reading's cell, only when echoes count
        if odo is not None and self.p.heard > 0:
            ends = self.hear(ring, odo, 0.0 if self.sonar_t is None else max(0.0, min(1.0, now - self.sonar_t)))
        self.sonar_t = now
        best, best_score = None, 0.0
        for i, d in enumerate(ring.ranges):
            if d < self.p.threshold:
                continue
            a = wrap_angle(ring.bearing(i))
            score = d
            if odo is not None:
                c, s = math.cos(odo.theta + a), math.sin(odo.theta + a)
                end = self.key(odo.x + (d - self.p.short) * c, odo.y + (d - self.p.short) * s)
                known = self.spent.get(end, 0.0)
                if ends is not None:
                    known += self.p.heard * self.echoes.get(ends[i], 0.0)
                score = d * self.p.familiar / (self.p.familiar + known)
            if score > best_score:
                best, best_score = (a, d), score
        if best is None:
            self.state = NIL
            return {}
        self.state = "found"
        return {"freeway": Goal(*best)}
