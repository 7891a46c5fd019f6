"""WALL: an attractive vector that runs along the nearest echo on the wall side, bent towards it when
the robot is farther than ``distance`` and away when nearer; AVOID adds FEELFORCE's repulsion to it,
so the robot tracks along walls, like a hand kept on the wall. No model of a wall anywhere (Brooks
1986, wall-hugging level 1, Figure 7).

The paper set the vector at a fixed angle to FEELFORCE's whole force. Off its floor plan that force
mixes every wall in sight: in a small room the far walls cancel the near one and the robot circles the
middle; past a door the far jamb and the room beyond smooth the gap away. Following the nearest echo on
the wall side instead turns round a door's jamb (a convex corner) and through the door, and away from
a wall ahead (a concave corner).

A hand on the wall circles an island (a crate, a pillar) for ever: a full turn towards the wall side
while following is a lap round something free-standing (inside a room, the turns go the other way),
and the robot then leaves it, straight away from it, until it feels another wall. With no wall in
reach it goes straight on rather than circling, until it meets one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..bus.messages import Force, Odometry, Sonar
from ..errors import ConfigError
from .module import Module, Outputs, Ports, wrap_angle


class Wall(Module):
    inputs = {"sonar": Sonar, "odometry": Odometry}
    outputs = {"attract": Force}

    @dataclass
    class Params:
        strength: float = 1.0
        side: str = "right"  # which hand is on the wall: "right" or "left"
        distance: float = 0.3  # bend towards the wall beyond this, away from it nearer [m]
        gain: float = 3.0  # bend per metre off that distance [rad/m]
        bend: float = 60.0  # the most it bends [degrees]
        reach: float = 1.0  # an echo farther than this is no wall to follow [m]
        lap: float = 330.0  # this much turning towards the wall side while following is a lap of an island [degrees]
        leave: float = 5.0  # how long it heads away from an island before it looks for a wall again [s]

    def reset(self) -> None:
        super().reset()
        self.theta: float | None = None  # odometry heading at the last step
        self.turned = 0.0  # turning towards the wall side since following began [rad]
        self.least = 0.0  # the least of ``turned`` so far: laps are counted from there
        self.away = 0.0  # world heading it keeps while leaving an island or searching
        self.until = -math.inf

    @classmethod
    def make_params(cls, params: Mapping[str, Any], *, where: str | None = None) -> Any:
        p = super().make_params(params, where=where)
        if p.side not in ("right", "left"):
            raise ConfigError(f"wall: side {p.side!r} is neither 'right' nor 'left'", entry=where or "side")
        return p

    @property
    def sign(self) -> float:
        return 1.0 if self.p.side == "left" else -1.0

    def nearest(self, ring: Sonar) -> tuple[float, float] | None:
        """Bearing and range of the nearest echo on the wall side (the side's beams and the front)."""
        n = len(ring.ranges)
        best = None
        for i, d in enumerate(ring.ranges):
            a = wrap_angle(ring.bearing(i))
            if self.sign * math.sin(a) < 0 and abs(a) > math.radians(20.0):
                continue  # the other side's wall is not the one this hand is on
            if d < ring.max_range and (best is None or d < best[1]):
                best = (i, d)
        if best is None:
            return None
        i, d = best
        # the echo is anywhere in the cone: where a parabola through it and its neighbours has its least
        lo, hi = ring.ranges[(i - 1) % n], ring.ranges[(i + 1) % n]
        curve = lo - 2 * d + hi
        off = max(-0.5, min(0.5, (lo - hi) / (2 * curve))) if curve > 1e-9 else 0.0
        a = ring.angle0 + (i + off) * 2 * math.pi / n
        return wrap_angle(a), d

    def step(self, ports: Ports, now: float) -> Outputs:
        ring = ports.get("sonar", Sonar)
        odo = ports.get("odometry", Odometry)
        if ring is None or odo is None or not ports.new("sonar"):
            return {}
        if self.theta is not None:
            self.turned += self.sign * wrap_angle(odo.theta - self.theta)
        self.theta = odo.theta
        near = self.nearest(ring)
        if now < self.until:
            heading = wrap_angle(self.away - odo.theta)
        elif near is None or near[1] > self.p.reach:
            # no wall in reach: straight on (in the world) until one is felt
            if self.state != "searching":
                self.away = odo.theta
            self.state = "searching"
            self.turned = self.least = 0.0
            heading = wrap_angle(self.away - odo.theta)
        else:
            a, d = near
            self.least = min(self.least, self.turned)
            if self.state == "following" and self.turned - self.least > math.radians(self.p.lap):
                # a lap round something free-standing: leave it, straight away from it
                self.state = "leaving"
                self.away = odo.theta + a + math.pi
                self.until = now + self.p.leave
                self.turned = self.least = 0.0
                heading = wrap_angle(a + math.pi)
            else:
                self.state = "following"
                bend = max(-1.0, min(1.0, self.p.gain * (d - self.p.distance) / math.radians(self.p.bend)))
                heading = a - self.sign * math.pi / 2 + self.sign * bend * math.radians(self.p.bend)
        return {"attract": Force(self.p.strength * math.cos(heading), self.p.strength * math.sin(heading))}
