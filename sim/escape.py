"""Could any motion of the base have got the robot away? A hit on a robot that was not getting away
is a failure of its behaviour only if a way out existed: this searches for one, knowing everything.

From the robot's state some time before a hit (ground truth: pose, speed, turn rate), every plan of
two legs — a forward speed and a turn rate held for a while, then another pair — is driven within the
base's limits (top speed, top turn rate, acceleration) against the world as it will be: the walls and
crates where they are, each mover where its path will take it. A plan that keeps the robot's surface
off everything until a while after the hit is a way out. The count of ways out says how narrow it
was: of the 2 500 plans, the four hits of an 800-run sweep (lock-step, worlds 1-100 x 4 samples x 2
robots) had 12, 59, 132 and 516 from a second before; a robot walled in 5 cm off has none.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from .simulator import RobotSpec, outline
from .world import World, edges

SPEEDS = (-1.0, -0.5, 0.0, 0.5, 1.0)  # of the base's top speed
TURNS = (-1.0, -0.5, 0.0, 0.5, 1.0)  # of its top turn rate
FIRST_LEGS = (0.3, 0.6, 1.0, 1.5)  # [s]
DT = 0.02  # [s]


@dataclass(frozen=True)
class Escape:
    """How many of ``plans`` kept clear, and the best plan: (v1, w1, first leg's length, v2, w2) with
    its smallest clearance [m] (negative: even the best one touched); ``clear``, which plans are ways
    out, and ``paths`` (if asked for: where each plan takes the robot, shape (2, steps, plans)), to draw."""

    ways_out: int
    plans: int
    best: tuple[float, float, float, float, float]
    clearance: float
    clear: np.ndarray = field(repr=False)
    paths: np.ndarray | None = field(default=None, repr=False)


def _plans(v_max: float, w_max: float) -> np.ndarray:
    legs = [(v * v_max, w * w_max) for v, w in itertools.product(SPEEDS, TURNS)]
    return np.array([(*a, d, *b) for a, d, b in itertools.product(legs, FIRST_LEGS, legs)])


def _mover_segments(world: World, t: float) -> np.ndarray:
    out = []
    for m in world.movers:
        c = m.corners(t)
        out += [[*p, *q] for p, q in edges(c)]
    return np.array(out, dtype=float).reshape(-1, 4)


def _nearest(px: np.ndarray, py: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Each point's distance to the nearest of ``segs``."""
    if len(segs) == 0:
        return np.full(len(px), np.inf)
    a, ab = segs[:, :2], segs[:, 2:] - segs[:, :2]
    dx, dy = px[:, None] - a[None, :, 0], py[:, None] - a[None, :, 1]
    u = np.clip((dx * ab[:, 0] + dy * ab[:, 1]) / np.maximum((ab * ab).sum(1), 1e-12), 0.0, 1.0)
    out: np.ndarray = np.hypot(dx - ab[:, 0] * u, dy - ab[:, 1] * u).min(1)
    return out


def search(
    world: World,
    state: tuple[float, float, float, float, float, float],
    until: float,
    spec: RobotSpec | None = None,
    *,
    paths: bool = False,
) -> Escape:
    """Every two-leg plan of the base ``spec`` from ``state`` = (t, x, y, theta, v, w) until sim time
    ``until``, against the world's walls and crates (as the simulator outlines them) and its movers."""
    spec = spec or RobotSpec()
    radius, v_max, w_max, accel, alpha = spec.radius, spec.v_max, spec.w_max, spec.accel, spec.alpha
    static = outline(world)
    t0, x0, y0, th0, v0, w0 = state
    plans = _plans(v_max, w_max)
    n = len(plans)
    x, y, th, v, w = (np.full(n, q, dtype=float) for q in (x0, y0, th0, v0, w0))
    reach = v_max * max(0.0, until - t0) + radius + 0.5
    length = np.hypot(static[:, 2] - static[:, 0], static[:, 3] - static[:, 1])
    near = static[np.hypot(static[:, 0] - x0, static[:, 1] - y0) <= reach + length]  # what it could reach
    least = np.full(n, np.inf)
    trail: list[tuple[np.ndarray, np.ndarray]] = []
    t = t0
    while t < until - 1e-9:
        t += DT
        first = (t - t0) < plans[:, 2]
        v += np.clip(np.where(first, plans[:, 0], plans[:, 3]) - v, -accel * DT, accel * DT)
        w += np.clip(np.where(first, plans[:, 1], plans[:, 4]) - w, -alpha * DT, alpha * DT)
        th += w * DT
        x += v * np.cos(th) * DT
        y += v * np.sin(th) * DT
        gap = np.minimum(_nearest(x, y, near), _nearest(x, y, _mover_segments(world, t))) - radius
        least = np.minimum(least, gap)
        if paths:
            trail.append((x.copy(), y.copy()))
    best = int(np.argmax(least))
    p = plans[best]
    return Escape(
        int((least > 0).sum()),
        n,
        (float(p[0]), float(p[1]), float(p[2]), float(p[3]), float(p[4])),
        float(least[best]),
        least > 0,
        np.array(trail).transpose(1, 0, 2) if paths and trail else None,
    )


def state_at(track: dict[str, list[float]], t: float) -> tuple[float, float, float, float, float, float] | None:
    """The robot's ground-truth state at the first frame from ``t`` on, from a full track (t, x, y, theta
    each frame): speed along its heading and turn rate from the next frame. None if the track lacks them."""
    ts, xs, ys, ths = (track.get(k) for k in ("t", "x", "y", "theta"))
    if not ts or not xs or not ys or not ths or not len(ts) == len(xs) == len(ys) == len(ths) or len(ts) < 2:
        return None
    k = min(int(np.searchsorted(ts, t)), len(ts) - 2)
    dt = ts[k + 1] - ts[k]
    if dt <= 0:
        return None
    v = ((xs[k + 1] - xs[k]) * math.cos(ths[k]) + (ys[k + 1] - ys[k]) * math.sin(ths[k])) / dt
    w = math.remainder(ths[k + 1] - ths[k], 2 * math.pi) / dt
    return (ts[k], xs[k], ys[k], ths[k], v, w)
