"""What a robot senses in one frame: the same record from a simulator or from a real base."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Readings:
    t: float
    sonar: list[float] | None  # a real base may have no sonar ring
    odometry: tuple[float, float, float, float, float, float]  # x, y, theta, path length s, v, w
    encoders: tuple[int, int]
    bump: bool
