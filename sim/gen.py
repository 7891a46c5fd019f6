"""Seeded floor plans nobody tuned a behaviour to: rooms, clutter, corridors with bends, and movers.

A plan is a set of axis-aligned rectangles (rooms and corridor legs) that touch along shared edges.
Walls are the union of the rectangles' edges less the gaps: a door (0.9-1.5 m, anywhere along a
shared edge, near corners too) or a corridor's open bend. Rooms are split by binary space partition
with one door on every split, so every room is reachable by construction; :func:`check` proves it
anyway on a grid (the robot's disc must fit through), and a plan that fails is drawn again.

Movers (carts and people) move back and forth or round a loop, at speeds up to the robot's top
speed, some head-on at the robot's start, some from behind it, some across; their paths keep 1 m of
floor free on each side, so there is always somewhere to get out of their way.

``crowd`` is a hall of crates with four to six movers, not one to three: not one of the bench's
default kinds, but where the robots are hit about 20 times as often per sim-minute, so a change to
how they get out of movers' way can be told from chance in fewer runs (docs/robustness.md).

Nothing here knows the bus. ``subsume sim gen`` writes the TOML that :mod:`sim.world` reads.
"""

from __future__ import annotations

import itertools
import json
import math
import random
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError
from . import world as worlds

SWEEP_KINDS = ("rooms", "clutter", "corridors", "mixed")  # the bench's default kinds, in turn
KINDS = (*SWEEP_KINDS, "crowd")
ROBOT_RADIUS = 0.2
TOP_SPEED = 0.35  # FORWARD's v_max: no mover is faster than the robot can drive
DOOR_WIDTH = (0.9, 1.5)
FREE_BESIDE = 0.8  # [m] of floor beside a mover's path, all along it: room to step aside
GRID = 0.1  # [m] cells of the validity check
WALL_HALF = 0.05  # the simulator's walls are 0.1 m slabs


@dataclass
class Rect:
    name: str
    x0: float
    y0: float
    x1: float
    y1: float
    corridor: bool = False

    @property
    def w(self) -> float:
        return self.x1 - self.x0

    @property
    def h(self) -> float:
        return self.y1 - self.y0

    def overlaps(self, o: Rect, eps: float = 1e-6) -> bool:
        return self.x0 < o.x1 - eps and o.x0 < self.x1 - eps and self.y0 < o.y1 - eps and o.y0 < self.y1 - eps


@dataclass(frozen=True)
class Gap:
    """An opening in the line ``axis = coord`` over [a, b]: ``axis`` "y" is a horizontal line y = coord."""

    axis: str
    coord: float
    a: float
    b: float
    name: str | None = None  # a named door is scored; a corridor's bend is not

    def segment(self) -> tuple[tuple[float, float], tuple[float, float]]:
        if self.axis == "y":
            return (self.a, self.coord), (self.b, self.coord)
        return (self.coord, self.a), (self.coord, self.b)


@dataclass
class Plan:
    rects: list[Rect] = field(default_factory=list)
    gaps: list[Gap] = field(default_factory=list)
    boxes: list[dict[str, Any]] = field(default_factory=list)
    movers: list[dict[str, Any]] = field(default_factory=list)
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def shared(self, r: Rect, o: Rect) -> Gap | None:
        """The edge interval two rectangles share, if it has length."""
        for axis, c1, c2 in (("y", r.y1, o.y0), ("y", r.y0, o.y1), ("x", r.x1, o.x0), ("x", r.x0, o.x1)):
            if abs(c1 - c2) > 1e-6:
                continue
            lo, hi = (max(r.x0, o.x0), min(r.x1, o.x1)) if axis == "y" else (max(r.y0, o.y0), min(r.y1, o.y1))
            if hi - lo > 1e-6:
                return Gap(axis, c1, lo, hi)
        return None

    def door(self, r: Rect, o: Rect, rng: random.Random, edge: Gap | None = None) -> bool:
        """Cut a door of random width anywhere along the edge ``r`` and ``o`` share (or ``edge``)."""
        e = edge or self.shared(r, o)
        width = rng.uniform(*DOOR_WIDTH)
        if e is None or e.b - e.a < width + 0.2:
            return False
        lo = e.a + 0.1 + rng.uniform(0, e.b - e.a - width - 0.2)
        self.gaps.append(Gap(e.axis, e.coord, lo, lo + width, f"{r.name}-{o.name}"))
        return True

    def walls(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        """Every rectangle's edges, merged along each line, less the gaps."""
        lines: dict[tuple[str, float], list[tuple[float, float]]] = {}
        for r in self.rects:
            for axis, c, a, b in (
                ("y", r.y0, r.x0, r.x1),
                ("y", r.y1, r.x0, r.x1),
                ("x", r.x0, r.y0, r.y1),
                ("x", r.x1, r.y0, r.y1),
            ):
                lines.setdefault((axis, round(c, 6)), []).append((a, b))
        out = []
        for (axis, c), spans in sorted(lines.items()):
            cuts = sorted((g.a, g.b) for g in self.gaps if g.axis == axis and abs(g.coord - c) < 1e-6)
            for a, b in _subtract(_union(spans), cuts):
                if b - a > 1e-3:
                    out.append(((a, c), (b, c)) if axis == "y" else ((c, a), (c, b)))
        return out

    def data(self, name: str, description: str) -> dict[str, Any]:
        """The world as :mod:`sim.world` reads it."""
        rooms = []
        for r in self.rects:
            rooms.append({"name": r.name, "polygon": [[r.x0, r.y0], [r.x1, r.y0], [r.x1, r.y1], [r.x0, r.y1]]})
        x, y, th = self.start
        return {
            "name": name,
            "description": description,
            "start": {"x": x, "y": y, "theta": th},
            "wall": [{"points": [list(a), list(b)]} for a, b in self.walls()],
            "box": self.boxes,
            "mover": self.movers,
            "room": rooms,
            "door": [{"name": g.name, "points": [list(p) for p in g.segment()]} for g in self.gaps if g.name],
        }


def _union(spans: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    for a, b in sorted(spans):
        if out and a <= out[-1][1] + 1e-6:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def _subtract(spans: list[tuple[float, float]], cuts: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out = []
    for a, b in spans:
        pieces = [(a, b)]
        for ca, cb in cuts:
            pieces = [q for p0, p1 in pieces for q in ((p0, min(p1, ca)), (max(p0, cb), p1)) if q[1] > q[0]]
        out += pieces
    return out


# -- floor plans ------------------------------------------------------------------------------------


def _bsp(plan: Plan, r: Rect, rng: random.Random, min_side: float, rooms_left: list[int]) -> list[Rect]:
    """Split ``r`` into rooms, one door on every split, no split ending inside a door."""
    can_x, can_y = r.w >= 2 * min_side, r.h >= 2 * min_side
    if rooms_left[0] <= 1 or not (can_x or can_y):
        return [r]
    axis = "x" if (can_x and (not can_y or rng.random() < r.w / (r.w + r.h))) else "y"
    lo, hi = (r.x0, r.x1) if axis == "x" else (r.y0, r.y1)
    for _ in range(30):
        c = round(rng.uniform(lo + min_side, hi - min_side), 2)
        if axis == "x":
            a, b = Rect(r.name + "a", r.x0, r.y0, c, r.y1), Rect(r.name + "b", c, r.y0, r.x1, r.y1)
            ends = [(c, r.y0), (c, r.y1)]
        else:
            a, b = Rect(r.name + "a", r.x0, r.y0, r.x1, c), Rect(r.name + "b", r.x0, c, r.x1, r.y1)
            ends = [(r.x0, c), (r.x1, c)]
        if not any(_in_gap(plan.gaps, p, 0.3) for p in ends):
            break
    else:
        return [r]
    plan.door(a, b, rng)
    rooms_left[0] -= 1
    first, second = (a, b) if rng.random() < 0.5 else (b, a)
    return _bsp(plan, first, rng, min_side, rooms_left) + _bsp(plan, second, rng, min_side, rooms_left)


def _in_gap(gaps: list[Gap], p: tuple[float, float], margin: float) -> bool:
    for g in gaps:
        c, t = (p[1], p[0]) if g.axis == "y" else (p[0], p[1])
        if abs(c - g.coord) < 1e-6 and g.a - margin < t < g.b + margin:
            return True
    return False


def _rooms(plan: Plan, rng: random.Random, ox: float = 0.0, oy: float = 0.0) -> None:
    w, h = round(rng.uniform(7, 16), 1), round(rng.uniform(6, 12), 1)
    min_side = rng.uniform(2.4, 3.5)
    leaves = _bsp(plan, Rect("r", ox, oy, ox + w, oy + h), rng, min_side, [rng.randint(2, 6)])
    for i, leaf in enumerate(leaves):
        leaf.name = f"room-{i + 1}"
    plan.gaps = [Gap(g.axis, g.coord, g.a, g.b, _door_name(leaves, g)) for g in plan.gaps]
    plan.rects += leaves
    # a few more doors between rooms that touch: loops, not just a tree
    for i, a in enumerate(leaves):
        for b in leaves[i + 1 :]:
            e = plan.shared(a, b)
            if e is not None and not any(_overlap(e, g) for g in plan.gaps) and rng.random() < 0.3:
                plan.door(a, b, rng, e)


def _overlap(e: Gap, g: Gap) -> bool:
    return e.axis == g.axis and abs(e.coord - g.coord) < 1e-6 and g.a < e.b and e.a < g.b


def _door_name(rects: list[Rect], g: Gap) -> str:
    """Name a door after the two rooms whose shared edge holds it."""
    mid = ((g.a + g.b) / 2, g.coord) if g.axis == "y" else (g.coord, (g.a + g.b) / 2)
    names = [r.name for r in rects if _on_edge(r, g.axis, mid)]
    return "-".join(names[:2]) if len(names) >= 2 else (g.name or "door")


def _on_edge(r: Rect, axis: str, p: tuple[float, float]) -> bool:
    x, y = p
    if axis == "y":
        return (abs(y - r.y0) < 1e-6 or abs(y - r.y1) < 1e-6) and r.x0 < x < r.x1
    return (abs(x - r.x0) < 1e-6 or abs(x - r.x1) < 1e-6) and r.y0 < y < r.y1


def _corridors(plan: Plan, rng: random.Random) -> None:
    """A corridor of 2-4 legs with bends (L, U, Z shapes), rooms off its sides through doors."""
    for _ in range(50):
        width = round(rng.uniform(1.2, 2.5), 2)
        legs = rng.randint(2, 4)
        pts = [(0.0, 0.0)]
        heading = rng.choice([0, 1, 2, 3])
        for _ in range(legs):
            L = rng.uniform(5, 12)
            dx, dy = [(1, 0), (0, 1), (-1, 0), (0, -1)][heading]
            x, y = pts[-1]
            pts.append((round(x + dx * L, 2), round(y + dy * L, 2)))
            heading = (heading + rng.choice([1, 3])) % 4
        rects = []
        for i, (p, q) in enumerate(itertools.pairwise(pts)):
            hw = width / 2
            if p[1] == q[1]:
                s = 1 if q[0] > p[0] else -1
                a = p[0] - s * hw if i == 0 else p[0] + s * hw
                b = q[0] + s * hw
                rects.append(Rect("corridor", min(a, b), p[1] - hw, max(a, b), p[1] + hw, corridor=True))
            else:
                s = 1 if q[1] > p[1] else -1
                a = p[1] - s * hw if i == 0 else p[1] + s * hw
                b = q[1] + s * hw
                rects.append(Rect("corridor", p[0] - hw, min(a, b), p[0] + hw, max(a, b), corridor=True))
        if all(not a.overlaps(b) for i, a in enumerate(rects) for b in rects[i + 1 :]):
            break
    plan.rects += rects
    for leg1, leg2 in itertools.pairwise(rects):
        e = plan.shared(leg1, leg2)
        if e is not None:
            plan.gaps.append(e)  # the bend is open
    # a pillar in a wide bend
    for p in pts[1:-1]:
        side = round(rng.uniform(0.25, 0.4), 2)
        if width >= side + 1.5 and rng.random() < 0.6:  # 0.75 m of floor on each side of it
            off = (width / 2 - side / 2 - 0.75) * rng.uniform(-1, 1)
            box = {"center": [p[0] + off, p[1] - off], "size": [side, side], "angle": rng.uniform(0, 1.5)}
            plan.boxes.append(box)
    # rooms along the legs' sides
    n = 0
    for leg in rects:
        for edge in ("lo", "hi"):
            along = (leg.x0, leg.x1) if leg.w > leg.h else (leg.y0, leg.y1)
            t = along[0] + rng.uniform(0, 1.5)
            while t < along[1] - 2.5:
                wid = rng.uniform(2.5, 5.0)
                depth = rng.uniform(2.5, 5.0)
                t1 = min(t + wid, along[1])
                if leg.w > leg.h:
                    y0, y1 = (leg.y0 - depth, leg.y0) if edge == "lo" else (leg.y1, leg.y1 + depth)
                    room = Rect(f"room-{n + 1}", round(t, 2), round(y0, 2), round(t1, 2), round(y1, 2))
                else:
                    x0, x1 = (leg.x0 - depth, leg.x0) if edge == "lo" else (leg.x1, leg.x1 + depth)
                    room = Rect(f"room-{n + 1}", round(x0, 2), round(t, 2), round(x1, 2), round(t1, 2))
                fits = room.w >= 2.4 and room.h >= 2.4 and not any(room.overlaps(o) for o in plan.rects)
                if fits and rng.random() < 0.75 and plan.door(room, leg, rng):
                    plan.rects.append(room)
                    n += 1
                t = t1 + rng.uniform(0, 2.0)
    if n == 0:  # a corridor alone is one room: give it a second
        leg = rects[0]
        room = Rect("room-1", leg.x0, leg.y1, leg.x0 + max(3.0, min(leg.w, 5.0)), leg.y1 + 3.5)
        if not any(room.overlaps(o) for o in plan.rects) and plan.door(room, leg, rng):
            plan.rects.append(room)
    rooms = [r for r in plan.rects if not r.corridor]
    for i, ra in enumerate(rooms):
        for rb in rooms[i + 1 :]:
            e = plan.shared(ra, rb)
            if e is not None and rng.random() < 0.4:
                plan.door(ra, rb, rng, e)


def _clutter(plan: Plan, rng: random.Random) -> None:
    w, h = round(rng.uniform(7, 14), 1), round(rng.uniform(5, 10), 1)
    plan.rects.append(Rect("hall", 0.0, 0.0, w, h))


# -- furniture, start, movers -----------------------------------------------------------------------


class Floor:
    """Clearance of every grid cell from the static outline: what :func:`check` and placement use."""

    def __init__(self, segs: np.ndarray, w: worlds.World) -> None:
        x0, y0, x1, y1 = w.bounds()
        self.x0, self.y0 = x0 - 0.5, y0 - 0.5
        nx, ny = int((x1 - x0 + 1) / GRID) + 1, int((y1 - y0 + 1) / GRID) + 1
        gx = self.x0 + (np.arange(nx) + 0.5) * GRID
        gy = self.y0 + (np.arange(ny) + 0.5) * GRID
        self.gx, self.gy = np.meshgrid(gx, gy)
        self.clear = _clearance(segs, self.gx.ravel(), self.gy.ravel()).reshape(self.gx.shape)
        self.rooms = {r.name: np.zeros(self.gx.shape, dtype=bool) for r in w.rooms}
        for r in w.rooms:
            self.rooms[r.name] |= inside(r.polygon, self.gx, self.gy)
        self.inside = np.logical_or.reduce(list(self.rooms.values())) if self.rooms else np.ones_like(self.clear > 0)
        self.clear[~self.inside] = 0.0  # outside the building is not floor

    def cell(self, p: tuple[float, float]) -> tuple[int, int]:
        i = int((p[1] - self.y0) / GRID)
        j = int((p[0] - self.x0) / GRID)
        return min(max(i, 0), self.clear.shape[0] - 1), min(max(j, 0), self.clear.shape[1] - 1)

    def cells(self, px: np.ndarray, py: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``cell`` for many points at once (``cell`` stays scalar: placement calls it in its loops,
        where numpy's overhead on one point made generating a world a third slower)."""
        i = np.clip(((py - self.y0) / GRID).astype(int), 0, self.clear.shape[0] - 1)
        j = np.clip(((px - self.x0) / GRID).astype(int), 0, self.clear.shape[1] - 1)
        return i, j

    def at(self, p: tuple[float, float]) -> float:
        return float(self.clear[self.cell(p)])

    def reachable(self, start: tuple[float, float], radius: float) -> np.ndarray:
        """Cells the centre of a disc of ``radius`` can reach from ``start`` (4-connected)."""
        free = self.clear > radius
        seen = np.zeros_like(free)
        s = self.cell(start)
        if not free[s]:
            return seen
        seen[s] = True
        q = deque([s])
        ni, nj = free.shape
        while q:
            i, j = q.popleft()
            for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
                if 0 <= a < ni and 0 <= b < nj and free[a, b] and not seen[a, b]:
                    seen[a, b] = True
                    q.append((a, b))
        return seen


def _clearance(segs: np.ndarray, px: np.ndarray, py: np.ndarray) -> np.ndarray:
    """Distance from each point to the nearest segment (n, 4)."""
    best = np.full(px.shape, np.inf)
    for chunk in np.array_split(segs, max(1, len(segs) // 64)):
        ax, ay, bx, by = (chunk[:, i][None, :] for i in range(4))
        ex, ey = bx - ax, by - ay
        t = np.clip(((px[:, None] - ax) * ex + (py[:, None] - ay) * ey) / np.maximum(ex * ex + ey * ey, 1e-12), 0, 1)
        d = np.hypot(px[:, None] - (ax + t * ex), py[:, None] - (ay + t * ey)).min(axis=1)
        best = np.minimum(best, d)
    return best


def _outline(w: worlds.World) -> np.ndarray:
    """The world's static outline as the simulator builds it (walls as slabs), shape (n, 4)."""
    return np.array([[*a, *b] for a, b in w.static_segments(2 * WALL_HALF)], dtype=float).reshape(-1, 4)


def _segments(plan: Plan) -> np.ndarray:
    return _outline(worlds.parse(plan.data("draft", ""), "<generated>"))


def _box_segments(center: tuple[float, float], size: tuple[float, float], angle: float) -> np.ndarray:
    c = worlds.Box(center, size, angle).corners()
    return np.array([[*a, *b] for a, b in worlds.edges(c)])


def _furnish(plan: Plan, rng: random.Random, crates: int, pillars: int) -> None:
    """Crates at random angles and pillars, each with 0.8 m of floor round it and clear of doorways."""
    rooms = [r for r in plan.rects if not r.corridor] or plan.rects
    doors = [((g.a + g.b) / 2, g.coord) if g.axis == "y" else (g.coord, (g.a + g.b) / 2) for g in plan.gaps]
    segs = _segments(plan)
    # each mover's lane: its path, with its half-size and the floor beside it kept free
    lane_list = [[*p, *q] for m in plan.movers for p, q in worlds.edges(m["path"])]
    lanes = np.array(lane_list, dtype=float) if lane_list else None
    lane_need = max((math.hypot(*m["size"]) / 2 + FREE_BESIDE for m in plan.movers), default=0.0)
    for k in range(crates + pillars):
        for _ in range(40):
            r = rng.choice(rooms)
            if k < crates:
                size = (round(rng.uniform(0.4, 1.3), 2), round(rng.uniform(0.4, 1.0), 2))
                angle = round(rng.uniform(-math.pi / 2, math.pi / 2), 3)
            else:
                s = round(rng.uniform(0.25, 0.45), 2)
                size, angle = (s, s), round(rng.uniform(0, 1.5), 3)
            half = math.hypot(*size) / 2
            if r.w < 2 * (half + 0.8) or r.h < 2 * (half + 0.8):
                continue
            c = (
                round(rng.uniform(r.x0 + half + 0.8, r.x1 - half - 0.8), 2),
                round(rng.uniform(r.y0 + half + 0.8, r.y1 - half - 0.8), 2),
            )
            mine = _box_segments(c, size, angle)
            corners = mine[:, :2]
            if _clearance(segs, corners[:, 0], corners[:, 1]).min() < 0.8:
                continue
            if _clearance(mine, segs[:, 0], segs[:, 1]).min() < 0.8:
                continue
            if any(math.dist(c, d) < half + 1.0 for d in doors) or math.dist(c, plan.start[:2]) < half + 1.0:
                continue
            if lanes is not None and _clearance(lanes[:, :4], corners[:, 0], corners[:, 1]).min() < lane_need:
                continue
            if lanes is not None and _clearance(mine, lanes[:, 0], lanes[:, 1]).min() < lane_need:
                continue
            plan.boxes.append({"center": list(c), "size": list(size), "angle": angle})
            segs = np.vstack([segs, mine])
            break


def _place_start(plan: Plan, rng: random.Random, floor: Floor, open_floor: bool) -> bool:
    """A free start; where movers will come, on open floor, so that there is room to get away."""
    ok = np.argwhere(floor.clear > (min(1.3, 0.85 * float(floor.clear.max())) if open_floor else 0.7))
    if len(ok) == 0:
        return False
    i, j = ok[rng.randrange(len(ok))]
    x, y = float(floor.gx[i, j]), float(floor.gy[i, j])
    plan.start = (round(x, 2), round(y, 2), round(rng.uniform(-math.pi, math.pi), 3))
    return True


def _path_clear(floor: Floor, pts: list[tuple[float, float]], need: float) -> bool:
    for p, q in itertools.pairwise(pts):
        n = max(2, int(math.dist(p, q) / (GRID / 2)))
        for f in np.linspace(0, 1, n):
            if floor.at((p[0] + f * (q[0] - p[0]), p[1] + f * (q[1] - p[1]))) < need:
                return False
    return True


def _free_run(floor: Floor, p: tuple[float, float], a: float, need: float, most: float) -> float:
    """How far from ``p`` along angle ``a`` the floor stays ``need`` clear (up to ``most``)."""
    d = 0.0
    while d < most and floor.at((p[0] + (d + GRID) * math.cos(a), p[1] + (d + GRID) * math.sin(a))) >= need + 0.05:
        d += GRID / 2
    return min(d, most)


def _movers(plan: Plan, rng: random.Random, floor: Floor, count: int) -> None:
    """Carts and people: head-on at the robot's start, from behind it, across its way, or round a loop.

    The robot faces along the first mover's lane, so the first one comes at it head-on or from behind.
    """
    sx, sy, sth = plan.start
    first = rng.choice(["head-on", "behind"])
    styles = [first, *rng.sample([s for s in ("head-on", "behind", "across", "loop") if s != first], 3)]
    for k in range(count):
        style = styles[k % 4]
        for _ in range(80):
            person = rng.random() < 0.5
            size = (0.45, 0.45) if person else (round(rng.uniform(0.5, 0.8), 2), round(rng.uniform(0.4, 0.6), 2))
            need = math.hypot(*size) / 2 + FREE_BESIDE
            speed = round(min(TOP_SPEED, rng.uniform(0.12, 0.45)), 3)
            if style in ("head-on", "behind"):
                a = sth + rng.uniform(-0.3, 0.3)
                if not plan.movers:  # the first lane decides where the robot starts, and its heading
                    ok = np.argwhere(floor.clear > need + 0.2)
                    if len(ok) == 0:
                        break
                    i, j = ok[rng.randrange(len(ok))]
                    sx, sy, a = float(floor.gx[i, j]), float(floor.gy[i, j]), rng.uniform(-math.pi, math.pi)
                ahead = _free_run(floor, (sx, sy), a, need, 7.0)
                back = _free_run(floor, (sx, sy), a + math.pi, need, 5.0)
                if ahead < 3.0 or back < 1.5 or floor.at((sx, sy)) < need:
                    continue
                u = (math.cos(a), math.sin(a))
                d0, d1 = rng.uniform(2.5, ahead), rng.uniform(1.5, back)
                far, near = (sx + u[0] * d0, sy + u[1] * d0), (sx - u[0] * d1, sy - u[1] * d1)
                pts = [far, near] if style == "head-on" else [near, far]
                if not plan.movers:
                    sx, sy, sth = round(sx, 2), round(sy, 2), round(a, 3)
                    plan.start = (sx, sy, sth)
            elif style == "across":
                f = rng.uniform(1.0, 4.0)
                c = (sx + math.cos(sth) * f, sy + math.sin(sth) * f)
                a = sth + math.pi / 2 + rng.uniform(-0.4, 0.4)
                left, right = _free_run(floor, c, a, need, 5.0), _free_run(floor, c, a + math.pi, need, 5.0)
                if left + right < 3.0:
                    continue
                u = (math.cos(a), math.sin(a))
                pts = [(c[0] + u[0] * left, c[1] + u[1] * left), (c[0] - u[0] * right, c[1] - u[1] * right)]
            else:
                ok = np.argwhere(floor.clear > need)
                if len(ok) == 0:
                    break
                i, j = ok[rng.randrange(len(ok))]
                cx, cy = float(floor.gx[i, j]), float(floor.gy[i, j])
                rx, ry = rng.uniform(0.8, 3.0), rng.uniform(0.8, 3.0)
                pts = [(cx - rx, cy - ry), (cx + rx, cy - ry), (cx + rx, cy + ry), (cx - rx, cy + ry)]
            pts = [(round(p[0], 2), round(p[1], 2)) for p in pts]
            if not _path_clear(floor, [*pts, pts[0]], need):
                continue
            if math.dist(pts[0], (sx, sy)) < math.hypot(*size) / 2 + 1.2:
                continue
            plan.movers.append(
                {
                    "size": list(size),
                    "path": [list(p) for p in pts],
                    "speed": speed,
                    "start": round(rng.uniform(1.0, 20.0), 1),
                    "loop": True,
                    "kind": "person" if person else "cart",
                    "style": style,
                }
            )
            break


# -- the generator ----------------------------------------------------------------------------------


def generate(seed: int, kind: str = "mixed") -> dict[str, Any]:
    """A valid world (as TOML data) for ``seed`` and ``kind``: the same seed gives the same world."""
    if kind not in KINDS:
        raise ConfigError(f"unknown kind {kind!r}; expected one of {', '.join(KINDS)}", entry="--kind")
    for attempt in range(100):
        rng = random.Random(f"{kind}:{seed}:{attempt}")
        plan = Plan()
        # the draw only for mixed: the other kinds' worlds stay the ones every sweep so far has measured
        layout = rng.choice(["rooms", "corridors"]) if kind == "mixed" else {"crowd": "clutter"}.get(kind, kind)
        if layout == "rooms":
            _rooms(plan, rng)
        elif layout == "corridors":
            _corridors(plan, rng)
        else:
            _clutter(plan, rng)
        counts = {  # every entry draws, for every kind: a new kind is drawn after, or the old worlds change
            "rooms": (rng.randint(0, 3), rng.randint(0, 1), rng.randint(0, 1)),
            "clutter": (rng.randint(4, 12), rng.randint(0, 4), rng.randint(1, 3)),
            "corridors": (rng.randint(0, 2), rng.randint(0, 1), rng.randint(0, 1)),
            "mixed": (rng.randint(2, 8), rng.randint(0, 3), rng.randint(1, 3)),
        }
        crates, pillars, movers = (
            counts[kind] if kind in counts else (rng.randint(4, 10), rng.randint(0, 3), rng.randint(4, 6))
        )
        # movers first, on the bare floor plan; then furniture, clear of the start and of their lanes
        w = worlds.parse(plan.data("", ""), "<generated>")
        floor = Floor(_outline(w), w)
        if not _place_start(plan, rng, floor, movers > 0):
            continue
        _movers(plan, rng, floor, movers)
        _furnish(plan, rng, crates, pillars)
        name = f"gen-{kind}-{seed}"
        n_rooms = len({r.name for r in plan.rects})
        desc = (
            f"Generated by `subsume sim gen --seed {seed} --kind {kind}`: {n_rooms} rooms, "
            f"{sum(1 for g in plan.gaps if g.name)} doors, {len(plan.boxes)} crates and pillars, "
            f"{len(plan.movers)} movers."
        )
        data = plan.data(name, desc)
        problems = check(worlds.parse(data, f"<{name}>"))
        if not problems:
            return data
    raise ConfigError(f"no valid world after 100 attempts for seed {seed}", entry="--seed")


def suffix(turned: bool, mirror: bool) -> str:
    """What a turned or mirrored world's name adds to its own: ``-turned``, ``-mirrored``, both or none."""
    return "-turned" * turned + "-mirrored" * mirror


def turned(data: dict[str, Any], angle: float, mirror: bool = False) -> dict[str, Any]:
    """The same world turned by ``angle`` about the origin (and first mirrored left for right, when
    ``mirror``): the generator's walls all run along x and y, and a floor plan of one's own need not;
    a wall-hugger that keeps to one hand meets every corner of a mirrored world the other way round.
    A robot that depends on neither does as well in the turned world (movers keep their outlines
    square to the axes: the simulator never turns one)."""
    c, s, m = math.cos(angle), math.sin(angle), -1.0 if mirror else 1.0

    def pt(p: list[float]) -> list[float]:
        x, y = m * p[0], p[1]
        return [round(c * x - s * y, 4), round(s * x + c * y, 4)]

    how = [f"turned by {angle:.3f} rad"] * bool(angle) + ["mirrored"] * mirror
    name = data["name"] + suffix(bool(angle), mirror)
    out = {**data, "name": name, "description": f"{data['description']} {', '.join(how).capitalize()}."}
    x, y = pt([data["start"]["x"], data["start"]["y"]])
    th = data["start"].get("theta", 0.0)
    out["start"] = {"x": x, "y": y, "theta": (math.pi - th if mirror else th) + angle}
    for table, key in (("wall", "points"), ("mover", "path"), ("room", "polygon"), ("door", "points")):
        out[table] = [{**item, key: [pt(p) for p in item[key]]} for item in data.get(table, [])]
    out["box"] = [
        {**b, "center": pt(b["center"]), "angle": m * b.get("angle", 0.0) + angle} for b in data.get("box", [])
    ]
    return out


def check(w: worlds.World) -> list[str]:
    """What makes a world unfair to a robot: a start pose that is not free, a room it cannot reach."""
    floor = Floor(_outline(w), w)
    x, y, _ = w.start
    problems = []
    if floor.at((x, y)) < ROBOT_RADIUS + 0.2:
        problems.append(f"the start ({x}, {y}) is not free")
    for m in w.movers:
        if math.dist(m.path[0], (x, y)) < math.hypot(*m.size) / 2 + ROBOT_RADIUS + 0.3:
            problems.append(f"a mover waits on the start at {m.path[0]}")
    seen = floor.reachable((x, y), ROBOT_RADIUS + 0.05)
    for name, mask in floor.rooms.items():
        if not (seen & mask).any():
            problems.append(f"room {name!r} cannot be reached from the start")
    return problems


def inside(poly: tuple[tuple[float, float], ...], px: np.ndarray, py: np.ndarray) -> np.ndarray:
    """Point-in-polygon for every grid point at once (even-odd rule)."""
    odd = np.zeros(px.shape, dtype=bool)
    for (x1, y1), (x2, y2) in worlds.edges(poly):
        if y1 == y2:
            continue
        crosses = ((y1 > py) != (y2 > py)) & (px < x1 + (py - y1) * (x2 - x1) / (y2 - y1))
        odd ^= crosses
    return odd


def to_toml(data: dict[str, Any]) -> str:
    """The world as a TOML file (the tables :mod:`sim.world` reads; plain values only)."""

    def val(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float):
            return repr(round(v, 4))
        if isinstance(v, int):
            return str(v)
        if isinstance(v, str):
            return json.dumps(v)  # a TOML basic string: JSON's escapes (a newline in a description too)
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {val(x)}" for k, x in v.items()) + " }"
        raise TypeError(type(v))

    lines = [
        f"name = {val(data['name'])}",
        f"description = {val(data['description'])}",
        f"start = {val(data['start'])}",
    ]
    for table in ("wall", "box", "mover", "room", "door"):
        for item in data.get(table, []):
            lines += ["", f"[[{table}]]"] + [f"{k} = {val(v)}" for k, v in item.items()]
    return "\n".join(lines) + "\n"
