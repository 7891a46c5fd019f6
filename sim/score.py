"""Scoring a run from its recorded ground truth: the fields of ``subsume sim run``'s report.

Report fields:

- ``collisions``: contacts of the robot with a wall or obstacle that began during the run;
- ``collisions_by_kind``: the same split by who hit what (``sim.simulator.COLLISION_KINDS``):
  ``static`` (a wall or furniture), ``robot_into_mover``, ``mover_fled`` (a mover caught the robot
  while it was getting away) and ``mover_hit`` (a mover hit a robot that was not getting away);
- ``hits_standing``: of the ``mover_hit`` collisions, those on a robot standing (under 0.1 m/s over the
  half second before: the issue's measure of a robot not trying to get away at all);
- ``hit_ways_out``: for each ``mover_hit``, how many of ``sim.escape``'s 2 500 plans of the base, begun
  ``ESCAPE_LEAD`` s before the hit, would have kept the robot off everything until ``ESCAPE_AFTER`` s
  after it (0: no way out was left; None: the track has no headings to start from);
- ``longest_stall_s``: the longest time the robot's centre stayed within 0.1 m of one spot;
- ``longest_confined_s``: the same within 1 m: a robot that jitters or circles on one spot for minutes
  makes progress by the stall's measure and none by this one;
- ``min_clearance_m``: the smallest distance between the robot's surface and anything, over the run;
- ``path_length_m``: ground-truth distance travelled;
- ``rooms_visited``: rooms (named polygons of the world) the robot's centre entered, in order of visit;
- ``door_passages``: how many times the robot's centre crossed a named door segment, and which;
- ``coverage``: fraction of the rooms' floor (0.25 m cells) that came within 0.5 m of the robot's centre
  (in a world that names no rooms: of the floor the robot's centre can reach from the start);
- ``sim_time_s``, ``wall_time_s``, ``speed``: how long the run took, in both clocks, and the speed asked;
- ``commands_clamped``, ``commands_rejected``, ``watchdog_stops``: the adapter's safety counters (a
  watchdog stop is a motor input that fell silent while it still commanded motion: a module died or
  hung mid-motion); ``quiet_ends``: inputs that fell silent after commanding zero, as TURN and
  FORWARD do when they finish (normal); ``late_frames``: simulation frames put more than a frame after their
  wall-clock deadline (the adapter was descheduled; the simulation then slips, running slower than ``speed``,
  rather than putting frames back to back).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import escape, gen
from .simulator import COLLISION_KINDS, MOVER_INTO_STILL, STANDING, STATIC, RobotSpec, outline
from .world import World

ESCAPE_LEAD, ESCAPE_AFTER = 1.0, 1.0  # [s] a way out is searched from this long before a hit, to this long after


def _crosses(p: tuple[float, float], q: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> bool:
    def orient(u: tuple[float, float], v: tuple[float, float], w: tuple[float, float]) -> float:
        return (v[0] - u[0]) * (w[1] - u[1]) - (v[1] - u[1]) * (w[0] - u[0])

    return (orient(a, b, p) > 0) != (orient(a, b, q) > 0) and (orient(p, q, a) > 0) != (orient(p, q, b) > 0)


def floor(world: World, cell: float = 0.25) -> np.ndarray:
    """The floor a run's coverage is of, as ``cell`` grid points (n, 2): the rooms' floor; in a world
    that names no rooms, the floor the robot's centre can reach from the start (a world of one's own
    often names none, and a coverage of 0 there says nothing)."""
    x0, y0, x1, y1 = world.bounds()
    gx, gy = np.meshgrid(np.arange(x0 + cell / 2, x1, cell), np.arange(y0 + cell / 2, y1, cell))
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    if world.rooms:
        inside = np.logical_or.reduce([gen.inside(r.polygon, pts[:, 0], pts[:, 1]) for r in world.rooms])
    else:
        grid = gen.Floor(outline(world), world)  # the generator's grid of clearances, and its flood fill
        reached = grid.reachable(world.start[:2], RobotSpec().radius)
        inside = reached[grid.cells(pts[:, 0], pts[:, 1])]
    return pts[inside] if len(pts) else pts


def coverage(world: World, xs: np.ndarray, ys: np.ndarray, cell: float = 0.25, reach: float = 0.5) -> float:
    """The fraction of the floor's ``cell`` grid points within ``reach`` of the robot's centre at some
    time. Each point of the path marks the grid points in a window round it, so the cost grows with
    the path, not with the path times the floor (a 100 m hall took minutes)."""
    if len(xs) == 0:
        return 0.0
    pts = floor(world, cell)
    if len(pts) == 0:
        return 0.0
    ox, oy = pts.min(0)  # the floor's points lie on a lattice of ``cell`` from here
    idx = np.rint((pts - (ox, oy)) / cell).astype(int)
    seen = np.zeros(idx.max(0) + 1, dtype=bool)
    path = np.column_stack([xs, ys])[:: max(1, len(xs) // 4000)]
    k = math.ceil(reach / cell) + 1
    di, dj = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1))
    window = np.column_stack([di.ravel(), dj.ravel()])
    near = np.rint((path - (ox, oy)) / cell).astype(int)
    for chunk in np.array_split(np.arange(len(path)), max(1, len(path) // 500)):
        cand = (near[chunk, None, :] + window[None, :, :]).reshape(-1, 2)
        at = np.repeat(path[chunk], len(window), axis=0)
        hit = (((cand * cell + (ox, oy)) - at) ** 2).sum(1) <= reach * reach
        hit &= (cand >= 0).all(1) & (cand < seen.shape).all(1)
        seen[cand[hit, 0], cand[hit, 1]] = True
    return float(seen[idx[:, 0], idx[:, 1]].mean())


STALL_RADIUS = 0.1  # [m]
CONFINED_RADIUS = 1.0  # [m]


def longest_stall(ts: np.ndarray, xs: np.ndarray, ys: np.ndarray, radius: float = STALL_RADIUS) -> float:
    """The longest time without ``radius`` of progress: a stall ends when the robot gets that far
    from where it began."""
    best = 0.0
    if len(ts) == 0:
        return best
    i = 0
    r2 = radius * radius
    for j in range(1, len(ts)):
        if (xs[j] - xs[i]) ** 2 + (ys[j] - ys[i]) ** 2 > r2:
            best = max(best, float(ts[j - 1] - ts[i]))
            i = j
    return max(best, float(ts[-1] - ts[i]))


def hits_not_fleeing(track: dict[str, Any]) -> list[float]:
    """When a mover hit the robot while it was not getting away (``mover_hit``), in sim time."""
    return [e[0] for e in track.get("collision_events", []) if len(e) > 3 and e[3] == MOVER_INTO_STILL]


def ways_out(
    world: World, track: dict[str, Any], hit: float, spec: RobotSpec | None = None, *, paths: bool = False
) -> escape.Escape | None:
    """The plans of the base that would have got the robot away from the hit at sim time ``hit``,
    begun ``ESCAPE_LEAD`` before it and kept clear until ``ESCAPE_AFTER`` after (``sim.escape``);
    None without a full track to start from."""
    state = escape.state_at(track, hit - ESCAPE_LEAD)
    return None if state is None else escape.search(world, state, hit + ESCAPE_AFTER, spec, paths=paths)


def score(world: World, track: dict[str, Any]) -> dict[str, Any]:
    xs = np.asarray(track.get("x", []), dtype=float)
    ys = np.asarray(track.get("y", []), dtype=float)
    rooms: list[str] = []
    for x, y in zip(xs, ys, strict=True):
        r = world.room_at((float(x), float(y)))
        if r is not None and r not in rooms:
            rooms.append(r)
    passages: dict[str, int] = {}
    for i in range(len(xs) - 1):
        p, q = (xs[i], ys[i]), (xs[i + 1], ys[i + 1])
        for d in world.doors:
            if _crosses(p, q, d.a, d.b):
                passages[d.name] = passages.get(d.name, 0) + 1
    path = float(np.hypot(np.diff(xs), np.diff(ys)).sum()) if len(xs) > 1 else 0.0
    clear = track.get("clearance", [])
    kinds = dict.fromkeys(COLLISION_KINDS, 0)
    standing = 0
    for event in track.get("collision_events", []):
        kind = event[3] if len(event) > 3 else STATIC
        kinds[kind] = kinds.get(kind, 0) + 1
        standing += kind == MOVER_INTO_STILL and len(event) > 4 and event[4] < STANDING  # speed at the hit
    ts = np.asarray(track.get("t", []), dtype=float)
    found = [ways_out(world, track, t) for t in hits_not_fleeing(track)]
    return {
        "world": world.name,
        "collisions": int(track.get("collisions", 0)),
        "collisions_by_kind": kinds,
        "hits_standing": standing,
        "hit_ways_out": [None if f is None else f.ways_out for f in found],
        "longest_stall_s": round(longest_stall(ts, xs, ys), 2) if len(ts) == len(xs) else math.nan,
        "longest_confined_s": round(longest_stall(ts, xs, ys, CONFINED_RADIUS), 2) if len(ts) == len(xs) else math.nan,
        "min_clearance_m": round(float(min(clear)), 4) if clear else math.nan,
        "path_length_m": round(path, 3),
        "rooms_visited": rooms,
        "door_passages": sum(passages.values()),
        "doors_passed": passages,
        "coverage": round(coverage(world, xs, ys), 4),
        "sim_time_s": round(float(track.get("sim_time", 0.0)), 3),
        "wall_time_s": round(float(track.get("wall_time", 0.0)), 3),
        "speed": track.get("speed"),
        "commands_clamped": track.get("commands_clamped", 0),
        "commands_rejected": track.get("commands_rejected", 0),
        "watchdog_stops": track.get("watchdog_stops", 0),
        "quiet_ends": track.get("quiet_ends", 0),
        "late_frames": track.get("late_frames", 0),
    }
