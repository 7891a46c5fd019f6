"""DOOR: a door is a long sonar return flanked by two short ones. The model only holds over a range
of distances: too far and the door's sides fill the beam (no long return), too close and several
long returns show through it; so a candidate is valid only when the flanks are within that range
(Brooks 1986, wall-hugging level 2).

A door the robot has just gone through is not reported again for a while (``forget``): told on
``passed`` that the robot reached the door it sought (SEEK's "done"), DOOR keeps where that door was,
in the odometry frame, and sightings there are not doors to seek. Otherwise a door across a hall
pulls the robot in on every pass, and a wall-hugger whose wall leads back out shuttles between the
two for ever instead of following the wall on to the rest of the floor."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Goal, Odometry, Signal, Sonar
from .module import NIL, Module, Outputs, Ports, wrap_angle


class Door(Module):
    inputs = {"sonar": Sonar, "odometry": Odometry, "passed": Signal}
    outputs = {"door": Goal}

    @dataclass
    class Params:
        long: float = 2.5  # the middle return must be at least this long [m]
        near: float = 0.3  # flanks closer than this: too close to judge [m]
        far: float = 1.6  # flanks farther than this: too far, the pattern is not a door [m]
        ratio: float = 2.0  # the middle return is this many times longer than its flanks
        similar: float = 0.5  # the two flanks (the door's jambs) differ by at most this [m]
        lateral: float = 20.0  # only sonars within this of abeam [degrees]: doors are in the walls beside
        forget: float = 180.0  # a door gone through is not reported for this long [s]
        same: float = 1.0  # a sighting this close [m] to a door gone through is that door
        reached: float = 2.0  # "passed" marks the last door reported if it is this close to the robot [m]

    def reset(self) -> None:
        super().reset()
        self.last: tuple[float, float] | None = None  # the last door reported, in the odometry frame
        self.passed: list[tuple[float, float, float]] = []  # doors gone through: x, y, when

    def place(self, odo: Odometry, angle: float, distance: float) -> tuple[float, float]:
        """Where a sighting at ``angle`` and ``distance`` from the robot is, in the odometry frame."""
        return odo.x + distance * math.cos(odo.theta + angle), odo.y + distance * math.sin(odo.theta + angle)

    def step(self, ports: Ports, now: float) -> Outputs:
        odo = ports.get("odometry", Odometry)
        self.passed = [e for e in self.passed if now - e[2] < self.p.forget]
        last = self.last
        if (
            ports.new("passed")
            and odo is not None
            and last is not None
            and math.dist(last, (odo.x, odo.y)) <= self.p.reached
        ):
            self.passed.append((*last, now))
        ring = ports.get("sonar", Sonar)
        if ring is None or not ports.new("sonar"):
            return {}
        r = ring.ranges
        n = len(r)
        best = None
        for i in range(n):
            a = wrap_angle(ring.bearing(i))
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
        if odo is not None:
            x, y = self.place(odo, a, d)
            if any(math.dist((x, y), (px, py)) < self.p.same for px, py, _ in self.passed):
                self.state = "gone-through"
                return {}
            self.last = (x, y)
        self.state = "seen"
        return {"door": Goal(a, d)}
