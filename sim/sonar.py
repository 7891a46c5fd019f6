"""A ring of sonars: each returns the nearest echo inside its cone.

The cone is sampled by a fan of rays cast against every segment of the world at once (numpy), which is
what lets the simulator run hundreds of times faster than real time. As on the MIT robot, a door is
only a long return when the cone fits through the gap: from far away the door's jambs fill the cone.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class SonarRing:
    count: int = 12
    beam: float = math.radians(30.0)
    angle0: float = math.radians(15.0)  # sonars 0 and count-1 look ±15° off the nose: "the front two"
    min_range: float = 0.15
    max_range: float = 6.0
    rays: int = 7
    noise: float = 0.0  # std dev of range noise [m]

    def directions(self) -> NDArray[np.float64]:
        """Ray angles (robot frame), shape (count, rays)."""
        return _directions(self.count, self.beam, self.angle0, self.rays)


@functools.lru_cache(maxsize=16)
def _directions(count: int, beam: float, angle0: float, rays: int) -> NDArray[np.float64]:
    centers = angle0 + np.arange(count) * (2 * math.pi / count)
    offs = np.linspace(-beam / 2, beam / 2, rays)
    out: NDArray[np.float64] = centers[:, None] + offs[None, :]
    out.setflags(write=False)
    return out


def cast(
    origin: tuple[float, float],
    angles: NDArray[np.float64],
    segs: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Distance along each ray (world-frame ``angles``) to the first segment hit; inf where none.

    ``segs`` has shape (n, 4): x1, y1, x2, y2.
    """
    shape = angles.shape
    a = angles.reshape(-1)
    dx, dy = np.cos(a)[:, None], np.sin(a)[:, None]
    if len(segs) == 0:
        return np.full(shape, np.inf)
    x1, y1, x2, y2 = (segs[:, i][None, :] for i in range(4))
    ox, oy = origin
    ex, ey = x2 - x1, y2 - y1
    den = dx * ey - dy * ex
    wx, wy = x1 - ox, y1 - oy
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wx * ey - wy * ex) / den
        u = (wx * dy - wy * dx) / den
    hit = (np.abs(den) > 1e-12) & (t >= 0) & (u >= 0) & (u <= 1)
    t = np.where(hit, t, np.inf)
    result: NDArray[np.float64] = t.min(axis=1).reshape(shape)
    return result


def read(
    ring: SonarRing,
    pose: tuple[float, float, float],
    radius: float,
    segs: NDArray[np.float64],
    rng: np.random.Generator | None = None,
) -> list[float]:
    """One frame of the ring at ``pose``: ranges from the robot's surface, clipped to [min, max]."""
    x, y, th = pose
    d = cast((x, y), ring.directions() + th, segs).min(axis=1) - radius
    if ring.noise > 0 and rng is not None:
        d = d + rng.normal(0.0, ring.noise, size=d.shape)
    return [float(v) for v in np.clip(d, ring.min_range, ring.max_range)]
