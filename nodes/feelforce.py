"""FEELFORCE: every sonar return is a repulsive force falling off as the square of its distance;
the module sums them into one composite force vector (Brooks 1986, level 0).

An echo that comes closer than the robot's own motion brings it is something moving towards it: it
is felt where it will be ``lookahead`` seconds from now, so that RUNAWAY (and AVOID, which adds this
force to its goal) get the robot out of its way before it is close, not after. While the robot stands
(nearly) still, every echo is judged. While it moves:

- the sonars it drives towards: along the path a still surface closes at the robot's own speed,
  whatever its shape; that is taken out, and anything closing faster is coming;
- the sonars it drives away from: a still surface never closes on them (a wall alongside keeps its
  range, a post falls behind); anything that closes at all is catching up, at that closing speed;
- the sonars square to the path, on echoes within a metre: driving by, a wall alongside keeps its
  range and a post's changes by a quarter of the robot's speed at most; a mover from the side closes
  at its own speed. Farther, a wall met at a grazing angle closes fast on these beams; and one the
  robot steers towards closes at its speed times the sine of the angle, so only what closes faster
  than ``across_approach`` counts (a robot bending in to hold a wall swayed on its own echo);
- not the oblique ones (45° off the path): there the change of a still surface's range depends on
  the angle of the surface, and the robot's motion cannot be taken out of it.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from ..bus.messages import Force, Odometry, Sonar
from .module import Module, Outputs, Ports, wrap_angle


class Feelforce(Module):
    inputs = {"sonar": Sonar, "odometry": Odometry}
    outputs = {"force": Force}

    @dataclass
    class Params:
        gain: float = 0.1  # force of an obstacle 1 m away
        floor: float = 0.1  # ranges below this count as this (no infinite forces)
        lookahead: float = 1.5  # feel an approaching echo where it will be this much later [s]; 0: off
        window: float = 0.5  # judge approach over this much time [s]
        approach: float = 0.1  # an echo closing faster than this [m/s] is approaching
        still: float = 0.03  # the robot moved less than this over the window [m]: it stood still
        jump: float = 1.2  # faster than this is the beam finding another surface, not motion [m/s]
        near: float = 2.5  # only echoes nearer than this [m] are judged
        axis: float = 0.9  # while moving, sonars this aligned with the path (|cosine of the angle|) are judged
        across: float = 0.3  # and those this square to it (a mover from the side); the oblique ones are not
        across_near: float = 1.0  # square to the path, only echoes nearer than this [m]
        across_approach: float = 0.2  # closing faster than this [m/s]: steering towards a wall closes slower

    def reset(self) -> None:
        super().reset()
        self.past: deque[tuple[float, tuple[float, ...], Odometry | None]] = deque()

    def closing(self, ring: Sonar, odo: Odometry | None, now: float) -> list[float]:
        """Each echo's own speed towards the robot, the robot's motion taken out [m/s] (0 where not judged)."""
        n = len(ring.ranges)
        out = [0.0] * n
        self.past.append((now, ring.ranges, odo))
        while len(self.past) > 1 and now - self.past[1][0] >= self.p.window:
            self.past.popleft()
        t0, old, odo0 = self.past[0]
        dt = now - t0
        if odo is None or odo0 is None or dt < self.p.window / 2 or len(old) != n:
            return out
        if abs(wrap_angle(odo.theta - odo0.theta)) > 0.15:
            return out  # the beams swept round: their ranges are of other things
        moved = (odo.x - odo0.x) * math.cos(odo0.theta) + (odo.y - odo0.y) * math.sin(odo0.theta)
        moving = math.hypot(odo.x - odo0.x, odo.y - odo0.y) > self.p.still
        for i, (d, d0) in enumerate(zip(ring.ranges, old, strict=True)):
            if d >= min(self.p.near, ring.max_range) or d0 >= ring.max_range:
                continue
            cos_a = math.cos(ring.angle0 + i * 2 * math.pi / n)
            if moving and self.p.across < abs(cos_a) < self.p.axis:
                continue  # oblique to the path: its own motion changes the range by an unknown amount
            square = moving and abs(cos_a) <= self.p.across
            if square and d >= self.p.across_near:
                continue  # square to the path, far: a wall met at a grazing angle closes fast there
            towards = moved * cos_a  # how much nearer its own motion brought a point on this beam
            c = (d0 - d - (towards if moving and towards > 0 else 0.0)) / dt
            if (self.p.across_approach if square else self.p.approach) < c < self.p.jump:
                out[i] = c
        return out

    def step(self, ports: Ports, now: float) -> Outputs:
        ring = ports.get("sonar", Sonar)
        if ring is None or not ports.new("sonar"):
            return {}
        n = len(ring.ranges)
        closing = self.closing(ring, ports.get("odometry", Odometry), now) if self.p.lookahead > 0 else [0.0] * n
        fx = fy = 0.0
        for i, d in enumerate(ring.ranges):
            if d >= ring.max_range:
                continue  # no echo: nothing there
            d -= closing[i] * self.p.lookahead
            a = ring.angle0 + i * 2 * math.pi / n
            f = self.p.gain / max(d, self.p.floor) ** 2
            fx -= f * math.cos(a)
            fy -= f * math.sin(a)
        self.state = "approached" if any(closing) else "feeling"
        return {"force": Force(fx, fy)}
