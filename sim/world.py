"""World files: walls, door gaps, furniture, moving obstacles, a start pose and named rooms.

A world is a TOML file (metres, radians; x right, y up)::

    name = "suite"
    description = "..."
    start = { x = 1.0, y = 1.0, theta = 0.0 }

    [[wall]]                          # a polyline of wall segments
    points = [[0, 0], [14, 0], [14, 12]]

    [[box]]                           # static furniture: a rectangle
    center = [3, 4]
    size = [1.2, 0.6]
    angle = 0.0

    [[mover]]                         # a box that moves along a path once `start` sim seconds pass
    size = [0.4, 0.4]
    path = [[5, 5], [5, 2]]
    speed = 0.6
    start = 5.0
    loop = false                      # true: back to the first point and round again
    kind = "cart"                     # kind, style: labels for the reader (the generator's)

    [[room]]                          # a named polygon, for "rooms visited"
    name = "large"
    polygon = [[0, 2], [14, 2], [14, 8], [0, 8]]

    [[door]]                          # a segment across a doorway, for counting passages
    name = "corridor-large"
    points = [[11, 2], [12, 2]]

Doors are gaps between wall polylines; the ``[[door]]`` entries only name them for scoring.
"""

from __future__ import annotations

import itertools
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from ..errors import ConfigError

WORLDS_DIR = Path(__file__).resolve().parent / "worlds"

Point = tuple[float, float]
T = TypeVar("T")


def edges(corners: Sequence[T]) -> list[tuple[T, T]]:
    """A closed outline's sides: each corner with the next, the last with the first."""
    return list(zip(corners, [*corners[1:], *corners[:1]], strict=True))


@dataclass(frozen=True)
class Box:
    center: Point
    size: Point
    angle: float = 0.0

    def corners(self) -> list[Point]:
        cx, cy = self.center
        hx, hy = self.size[0] / 2, self.size[1] / 2
        c, s = math.cos(self.angle), math.sin(self.angle)
        return [(cx + c * x - s * y, cy + s * x + c * y) for x, y in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))]


@dataclass(frozen=True)
class Mover:
    size: Point
    path: tuple[Point, ...]
    speed: float
    start: float = 0.0
    loop: bool = False

    def corners(self, t: float) -> list[Point]:
        """Its outline at sim time ``t`` (the simulator never turns a mover)."""
        cx, cy = self.position(t)
        hx, hy = self.size[0] / 2, self.size[1] / 2
        return [(cx - hx, cy - hy), (cx + hx, cy - hy), (cx + hx, cy + hy), (cx - hx, cy + hy)]

    def position(self, t: float) -> Point:
        """Where the mover is at sim time ``t`` (it waits at the first point until ``start``)."""
        d = max(0.0, t - self.start) * self.speed
        pts = list(self.path) + ([self.path[0]] if self.loop else [])
        seglens = [math.dist(a, b) for a, b in itertools.pairwise(pts)]
        total = sum(seglens)
        if total <= 0:
            return pts[0]
        if self.loop:
            d %= total
        for (a, b), L in zip(itertools.pairwise(pts), seglens, strict=True):
            if d <= L and L > 0:
                f = d / L
                return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]))
            d -= L
        return pts[-1]


@dataclass(frozen=True)
class Room:
    name: str
    polygon: tuple[Point, ...]

    def contains(self, p: Point) -> bool:
        x, y = p
        inside = False
        pts = self.polygon
        for (x1, y1), (x2, y2) in edges(pts):
            if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
                inside = not inside
        return inside


@dataclass(frozen=True)
class Door:
    name: str
    a: Point
    b: Point


@dataclass
class World:
    name: str
    description: str
    start: tuple[float, float, float]
    walls: list[tuple[Point, Point]] = field(default_factory=list)
    boxes: list[Box] = field(default_factory=list)
    movers: list[Mover] = field(default_factory=list)
    rooms: list[Room] = field(default_factory=list)
    doors: list[Door] = field(default_factory=list)
    file: str = ""

    def solids(self, thickness: float) -> list[list[Point]]:
        """Every static thing as a polygon: each wall a slab ``thickness`` thick, square at its ends
        (so a wall seen end-on still echoes, as a real one does), each box its outline."""
        out: list[list[Point]] = []
        for a, b in self.walls:
            L = math.dist(a, b)
            nx, ny = -(b[1] - a[1]) / L * thickness / 2, (b[0] - a[0]) / L * thickness / 2
            out.append([(a[0] + nx, a[1] + ny), (b[0] + nx, b[1] + ny), (b[0] - nx, b[1] - ny), (a[0] - nx, a[1] - ny)])
        return out + [list(box.corners()) for box in self.boxes]

    def static_segments(self, thickness: float = 0.0) -> list[tuple[Point, Point]]:
        """Every static outline as segments: with a thickness, the edges of ``solids``; without, each
        wall as its line and each box as its outline."""
        if thickness > 0:
            return [e for c in self.solids(thickness) for e in edges(c)]
        return list(self.walls) + [e for box in self.boxes for e in edges(box.corners())]

    def bounds(self) -> tuple[float, float, float, float]:
        xs = [p[0] for s in self.static_segments() for p in s] or [0.0]
        ys = [p[1] for s in self.static_segments() for p in s] or [0.0]
        return min(xs), min(ys), max(xs), max(ys)

    def room_at(self, p: Point) -> str | None:
        for r in self.rooms:
            if r.contains(p):
                return r.name
        return None


def available() -> list[str]:
    return sorted(p.stem for p in WORLDS_DIR.glob("*.toml"))


def load(name: str) -> World:
    """A world by name (shipped in ``sim/worlds``) or by path; errors name the file and the entry."""
    path = Path(name)
    if not path.is_file():
        path = WORLDS_DIR / f"{name}.toml"
    if not path.is_file():
        raise ConfigError(f"no world {name!r}; shipped worlds: {', '.join(available())}", entry=name)
    f = str(path)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"not valid TOML: {err}", file=f) from None
    return parse(data, f)


def _point(v: Any, f: str, entry: str) -> Point:
    if (
        not isinstance(v, (list, tuple))
        or len(v) != 2
        or not all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in v)
    ):
        raise ConfigError(f"expected a point [x, y] of finite numbers, got {v!r}", file=f, entry=entry)
    return (float(v[0]), float(v[1]))


def _points(v: Any, f: str, entry: str, least: int) -> tuple[Point, ...]:
    if not isinstance(v, list) or len(v) < least:
        raise ConfigError(f"expected a list of at least {least} points", file=f, entry=entry)
    return tuple(_point(p, f, f"{entry}[{i}]") for i, p in enumerate(v))


def _num(v: Any, f: str, entry: str, lo: float = -math.inf, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"expected a finite number, got {v!r}", file=f, entry=entry)
    if positive and v <= 0:
        raise ConfigError(f"must be > 0, got {v!r}", file=f, entry=entry)
    if v < lo:
        raise ConfigError(f"must be >= {lo}, got {v!r}", file=f, entry=entry)
    return float(v)


def _tables(data: dict[str, Any], key: str, f: str) -> list[dict[str, Any]]:
    v = data.get(key, [])
    if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
        raise ConfigError(f"must be an array of tables [[{key}]]", file=f, entry=key)
    return v


def _keys(t: dict[str, Any], known: set[str], f: str, entry: str) -> None:
    """Every key of ``t`` is one the entry has: a misspelt optional key (``angel``, ``looping``)
    would otherwise be ignored and the world run without it."""
    for k in t:
        if k not in known:
            where = f"{entry}.{k}" if entry else k
            raise ConfigError(f"unknown key {k!r}; expected one of {sorted(known)}", file=f, entry=where)


def _bool(v: Any, f: str, entry: str) -> bool:
    if not isinstance(v, bool):
        raise ConfigError(f"expected true or false, got {v!r}", file=f, entry=entry)
    return v


def parse(data: dict[str, Any], f: str = "<world>") -> World:
    _keys(data, {"name", "description", "start", "wall", "box", "mover", "room", "door"}, f, "")
    start = data.get("start", {})
    if not isinstance(start, dict):
        raise ConfigError("start must be a table {x, y, theta}", file=f, entry="start")
    _keys(start, {"x", "y", "theta"}, f, "start")
    w = World(
        name=str(data.get("name", Path(f).stem)),
        description=str(data.get("description", "")),
        start=(
            _num(start.get("x", 0.0), f, "start.x"),
            _num(start.get("y", 0.0), f, "start.y"),
            _num(start.get("theta", 0.0), f, "start.theta"),
        ),
        file=f,
    )
    for i, t in enumerate(_tables(data, "wall", f)):
        _keys(t, {"points"}, f, f"wall[{i}]")
        pts = _points(t.get("points"), f, f"wall[{i}].points", 2)
        w.walls += [(a, b) for a, b in itertools.pairwise(pts) if a != b]
    for i, t in enumerate(_tables(data, "box", f)):
        _keys(t, {"center", "size", "angle"}, f, f"box[{i}]")
        size = _point(t.get("size"), f, f"box[{i}].size")
        if min(size) <= 0:
            raise ConfigError("sizes must be > 0", file=f, entry=f"box[{i}].size")
        w.boxes.append(
            Box(
                _point(t.get("center"), f, f"box[{i}].center"),
                size,
                _num(t.get("angle", 0.0), f, f"box[{i}].angle"),
            )
        )
    for i, t in enumerate(_tables(data, "mover", f)):
        e = f"mover[{i}]"
        _keys(t, {"size", "path", "speed", "start", "loop", "kind", "style"}, f, e)  # kind, style: labels
        size = _point(t.get("size"), f, f"{e}.size")
        if min(size) <= 0:
            raise ConfigError("sizes must be > 0", file=f, entry=f"{e}.size")
        w.movers.append(
            Mover(
                size,
                _points(t.get("path"), f, f"{e}.path", 1),
                _num(t.get("speed"), f, f"{e}.speed", positive=True),
                _num(t.get("start", 0.0), f, f"{e}.start", lo=0.0),
                _bool(t.get("loop", False), f, f"{e}.loop"),
            )
        )
    for i, t in enumerate(_tables(data, "room", f)):
        _keys(t, {"name", "polygon"}, f, f"room[{i}]")
        name = t.get("name")
        if not isinstance(name, str) or not name:
            raise ConfigError("a room needs a name", file=f, entry=f"room[{i}].name")
        w.rooms.append(Room(name, _points(t.get("polygon"), f, f"room[{i}].polygon", 3)))
    for i, t in enumerate(_tables(data, "door", f)):
        _keys(t, {"name", "points"}, f, f"door[{i}]")
        pts = _points(t.get("points"), f, f"door[{i}].points", 2)
        name = t.get("name", f"door{i}")
        if not isinstance(name, str) or not name:
            raise ConfigError(f"a door's name is a string, got {name!r}", file=f, entry=f"door[{i}].name")
        w.doors.append(Door(name, pts[0], pts[1]))
    if not w.walls:
        raise ConfigError("a world needs at least one [[wall]]", file=f, entry="wall")
    return w
