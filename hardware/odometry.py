"""Differential-drive kinematics shared by the real bases: body velocity <-> wheel speeds, and
dead reckoning from wheel travel (the odometry the modules get from every backend)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class DiffDrive:
    """Dead reckoning from the distance each wheel travelled, integrated with the midpoint rule."""

    wheel_base: float  # m, between the wheels' contact points
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    s: float = 0.0  # path length, m
    v: float = 0.0
    w: float = 0.0

    def wheels(self, v: float, w: float) -> tuple[float, float]:
        """Left and right wheel speeds [m/s] for a forward speed v [m/s] and turn rate w [rad/s]."""
        half = w * self.wheel_base / 2.0
        return v - half, v + half

    def advance(self, d_left: float, d_right: float, dt: float) -> None:
        """Integrate one interval in which the wheels travelled ``d_left`` and ``d_right`` metres."""
        ds = (d_left + d_right) / 2.0
        dth = (d_right - d_left) / self.wheel_base
        mid = self.theta + dth / 2.0
        self.x += ds * math.cos(mid)
        self.y += ds * math.sin(mid)
        self.theta = math.atan2(math.sin(self.theta + dth), math.cos(self.theta + dth))
        self.s += abs(ds)
        if dt > 0:
            self.v, self.w = ds / dt, dth / dt

    def odometry(self) -> tuple[float, float, float, float, float, float]:
        return self.x, self.y, self.theta, self.s, self.v, self.w
