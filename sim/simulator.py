"""The simulated robot in its world: pymunk physics on a fixed step, sonars, encoders, collisions.

Nothing here knows the bus. The hardware adapter's ``sim`` backend owns one :class:`Simulator`,
commands it with :meth:`command` and advances it with :meth:`step`.

The robot is a round differential-drive base. Its wheels are velocity-controlled with acceleration
limits; pymunk resolves contacts (the wheels slip against what the robot touches, and a mover shoves
it), and any contact of the robot with a wall or obstacle that begins is counted as one collision
(one that begins within ``REJOIN`` of the last one's end is that one), of one of the kinds in
``COLLISION_KINDS``: with a mover, the blame goes by who was closing on whom along the line between
them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymunk

from ..errors import ConfigError
from . import sonar
from .readings import Readings
from .world import World, edges
from .world import load as load_file

ROBOT_T, WALL_T, MOVER_T = 1, 2, 3
# collision kinds: into a wall or furniture; into a mover; hit by a mover while getting away (at
# least FLEE_SPEED away from it over the last FLEE_WINDOW) or while not (the failure that counts)
STATIC, ROBOT_INTO_MOVER, MOVER_INTO_FLEEING, MOVER_INTO_STILL = "static", "robot_into_mover", "mover_fled", "mover_hit"
COLLISION_KINDS = (STATIC, ROBOT_INTO_MOVER, MOVER_INTO_FLEEING, MOVER_INTO_STILL)
FLEE_WINDOW, FLEE_SPEED = 0.5, 0.05  # [s], [m/s]
STANDING = 0.1  # [m/s] slower than this over FLEE_WINDOW, the robot stood (the measure)
REJOIN = 0.1  # [s] a contact that begins this soon after the last ended is that one (a corner's shove)
COLLISION_SLOP = 0.002  # [m] the overlap pymunk lets be (its default, 0.1, is half the robot's radius)
WALL_THICKNESS = 0.1  # [m]


def _xy(p: tuple[float, float]) -> str:
    return f"({p[0]:g}, {p[1]:g})"


def load_world(name: str) -> World:
    """A world file (or shipped name), loaded and checked as a run needs it, before anything starts:
    errors name the file and the entry, a start the robot's disc cannot stand on among them."""
    w = load_file(name)
    Simulator(w)  # its start check
    return w


def outline(world: World) -> np.ndarray:
    """The world's walls and furniture as the sonars and the body meet them: (x0, y0, x1, y1) rows."""
    return np.array([[*a, *b] for a, b in world.static_segments(WALL_THICKNESS)], dtype=float).reshape(-1, 4)


@dataclass(frozen=True)
class RobotSpec:
    """A base close to the MIT robot's: round, slow, turns in place."""

    radius: float = 0.2
    wheel_base: float = 0.35
    v_max: float = 0.4  # m/s
    w_max: float = 2.0  # rad/s
    accel: float = 1.0  # m/s^2
    alpha: float = 6.0  # rad/s^2
    ticks_per_m: float = 2000.0
    slip: float = 0.0  # std dev of relative wheel slip per step (odometry error)


@dataclass
class Track:
    """Ground truth recorded every frame, for the report and the plot."""

    t: list[float] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)
    theta: list[float] = field(default_factory=list)
    clearance: list[float] = field(default_factory=list)
    # t, x, y, kind, and the robot's mean speed over the FLEE_WINDOW before
    collisions: list[tuple[float, float, float, str, float]] = field(default_factory=list)


class Simulator:
    def __init__(
        self,
        world: World,
        *,
        robot: RobotSpec | None = None,
        ring: sonar.SonarRing | None = None,
        dt: float = 0.01,
        seed: int = 0,
    ) -> None:
        self.world = world
        self.spec = robot or RobotSpec()
        self.ring = ring or sonar.SonarRing()
        self.dt = dt
        self.rng = np.random.default_rng(seed)
        self.t = 0.0
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.space.collision_slop = COLLISION_SLOP
        self._static = outline(world)
        names = [f"the wall from {_xy(a)} to {_xy(b)}" for a, b in world.walls]
        names += [f"box[{i}]" for i in range(len(world.boxes))]
        entries: dict[pymunk.Shape, str] = {}
        for solid, name in zip(world.solids(WALL_THICKNESS), names, strict=True):
            shape = pymunk.Poly(self.space.static_body, solid)  # the body meets exactly what the sonars see
            shape.collision_type = WALL_T
            shape.friction = 0.3
            self.space.add(shape)
            entries[shape] = name
        self._movers: list[tuple[pymunk.Body, pymunk.Poly]] = []
        for i, m in enumerate(world.movers):
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            body.position = m.path[0]
            poly = pymunk.Poly.create_box(body, m.size)
            poly.collision_type = MOVER_T
            self.space.add(body, poly)
            self._movers.append((body, poly))
            entries[poly] = f"mover[{i}] (where it waits until its start)"
        x, y, th = world.start
        mass = 10.0
        self.body = pymunk.Body(mass, pymunk.moment_for_circle(mass, 0, self.spec.radius))
        self.body.position = (x, y)
        self.body.angle = th
        self.shape = pymunk.Circle(self.body, self.spec.radius)
        self.shape.collision_type = ROBOT_T
        self.shape.friction = 0.3
        self.space.add(self.body, self.shape)
        self._check_start(entries)
        self.contacts = 0
        self._parted = -math.inf  # when the last contact ended
        self.collisions = 0
        self.space.on_collision(ROBOT_T, WALL_T, begin=self._begin, separate=self._separate)
        self.space.on_collision(ROBOT_T, MOVER_T, begin=self._begin, separate=self._separate)
        self._cmd = (0.0, 0.0)
        self._v = 0.0
        self._w = 0.0
        # dead reckoning from the encoders
        self._ticks = [0.0, 0.0]
        self._odo = [x, y, th, 0.0]
        self._last_wheels = (0.0, 0.0)
        self.track = Track()

    def _check_start(self, entries: dict[pymunk.Shape, str]) -> None:
        """A start the robot's disc cannot stand on is a wrong world file, not a collision at t = 0."""
        self.space.reindex_shapes_for_body(self.body)
        hit = [entries[q.shape] for q in self.space.shape_query(self.shape) if q.shape in entries]
        if hit:
            x, y, _ = self.world.start
            raise ConfigError(
                f"the robot (a disc of radius {self.spec.radius:g} m) at {_xy((x, y))} overlaps "
                f"{', '.join(hit)}: move the start or what it overlaps",
                file=self.world.file or None,
                entry="start",
            )

    # -- collisions -----------------------------------------------------------------------------

    def _begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        if self.contacts == 0 and self.t - self._parted > REJOIN:
            self.collisions += 1
            p = self.body.position
            other = next((s for s in arbiter.shapes if s is not self.shape), None)
            rv = self._recent_velocity()
            kind = STATIC
            if other is not None and other.collision_type == MOVER_T and other.body is not None:
                kind = self._blame(other.body, rv)
            self.track.collisions.append((self.t, p.x, p.y, kind, round(math.hypot(*rv), 4)))
        self.contacts += 1

    def _recent_velocity(self) -> tuple[float, float]:
        """The robot's mean velocity over the last FLEE_WINDOW (ground truth)."""
        p, tr = self.body.position, self.track
        k = next((i for i in range(len(tr.t) - 1, -1, -1) if self.t - tr.t[i] >= FLEE_WINDOW), 0)
        dt = self.t - tr.t[k] if tr.t else 0.0
        return ((p.x - tr.x[k]) / dt, (p.y - tr.y[k]) / dt) if dt > 0 else (0.0, 0.0)

    def _blame(self, body: pymunk.Body, rv: tuple[float, float]) -> str:
        """Who ran into whom: the robot's mean velocity ``rv`` over the last half second against the
        mover's, along the line between them."""
        p = self.body.position
        ux, uy = p.x - body.position.x, p.y - body.position.y  # from the mover to the robot
        n = math.hypot(ux, uy) or 1.0
        ux, uy = ux / n, uy / n
        rvx, rvy = rv
        away = rvx * ux + rvy * uy  # the robot's speed away from the mover
        closing = body.velocity.x * ux + body.velocity.y * uy  # the mover's speed towards the robot
        if -away > closing:
            return ROBOT_INTO_MOVER
        return MOVER_INTO_FLEEING if away >= FLEE_SPEED else MOVER_INTO_STILL

    def _separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        self.contacts = max(0, self.contacts - 1)
        if self.contacts == 0:
            self._parted = self.t

    # -- control --------------------------------------------------------------------------------

    def command(self, v: float, w: float) -> None:
        """Wheel speeds as forward speed and turn rate; the caller has already clamped them."""
        self._cmd = (v, w)

    @property
    def pose(self) -> tuple[float, float, float]:
        p = self.body.position
        return (p.x, p.y, self.body.angle)

    def step(self) -> None:
        """Advance one physics step of ``dt``."""
        dt = self.dt
        s = self.spec
        v_cmd, w_cmd = self._cmd
        dv, dw = s.accel * dt, s.alpha * dt
        self._v += max(-dv, min(dv, v_cmd - self._v))
        self._w += max(-dw, min(dw, w_cmd - self._w))
        th = self.body.angle
        for m, (body, _) in zip(self.world.movers, self._movers, strict=True):
            x0, y0 = body.position
            x1, y1 = m.position(self.t + dt)
            body.velocity = ((x1 - x0) / dt, (y1 - y0) / dt)
        self.body.velocity = self._in_contact(self._v * math.cos(th), self._v * math.sin(th))
        self.body.angular_velocity = self._w
        p0, a0 = self.body.position, self.body.angle
        self.space.step(dt)
        self.t += dt
        # encoders: what the wheels actually turned, given where the body actually went
        dp = self.body.position - p0
        ds = dp.x * math.cos(a0) + dp.y * math.sin(a0)
        da = self.body.angle - a0
        dl = ds - da * s.wheel_base / 2
        dr = ds + da * s.wheel_base / 2
        if s.slip > 0:
            dl *= 1 + self.rng.normal(0, s.slip)
            dr *= 1 + self.rng.normal(0, s.slip)
        self._ticks[0] += dl * s.ticks_per_m
        self._ticks[1] += dr * s.ticks_per_m
        # odometry from the (quantised) encoder ticks
        left, right = self.encoders
        dl_q = (left - self._last_wheels[0]) / s.ticks_per_m
        dr_q = (right - self._last_wheels[1]) / s.ticks_per_m
        self._last_wheels = (left, right)
        d = (dl_q + dr_q) / 2
        dth = (dr_q - dl_q) / s.wheel_base
        ox, oy, oth, os_ = self._odo
        mid = oth + dth / 2
        self._odo = [ox + d * math.cos(mid), oy + d * math.sin(mid), oth + dth, os_ + abs(d)]

    def _in_contact(self, vx: float, vy: float) -> tuple[float, float]:
        """The wheels' velocity as the robot can have it: a body it touches takes away the part that
        drives into it (the wheels slip), and a mover shoves it along. Set as it is every step, the
        wheels' velocity would drive the robot on into a wall, and keep it still under a mover, until
        the solver's overlap correction balanced it (7 cm deep at 0.4 m/s)."""
        pushes: list[tuple[float, float, float, float]] = []

        def touching(arb: pymunk.Arbiter) -> None:
            n = arb.contact_point_set.normal  # from the arbiter's first shape to its second
            first, second = arb.shapes
            other, sign = (second, 1.0) if first is self.shape else (first, -1.0)
            u = other.body.velocity if other.body is not None else pymunk.Vec2d(0.0, 0.0)
            pushes.append((sign * n.x, sign * n.y, u.x, u.y))

        self.body.each_arbiter(touching)
        for nx, ny, ux, uy in pushes:  # n: from the robot towards what it touches
            closing = (vx - ux) * nx + (vy - uy) * ny
            if closing > 0:
                vx, vy = vx - closing * nx, vy - closing * ny
        return vx, vy

    @property
    def encoders(self) -> tuple[int, int]:
        return (round(self._ticks[0]), round(self._ticks[1]))

    def segments(self) -> np.ndarray:
        """All segments sonars can see now: static walls plus the movers' current outlines."""
        if not self._movers:
            return self._static
        extra = []
        for body, poly in self._movers:
            vs = [body.local_to_world(v) for v in poly.get_vertices()]
            extra += [[a.x, a.y, b.x, b.y] for a, b in edges(vs)]
        return np.vstack([self._static, np.array(extra)])

    def _distances(self, segs: np.ndarray) -> np.ndarray:
        """Distance from the robot's centre to each segment."""
        x, y = self.body.position
        a, b = segs[:, :2], segs[:, 2:]
        ab = b - a
        t = np.clip(((np.array([x, y]) - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-12), 0, 1)
        nearest = a + ab * t[:, None]
        out: np.ndarray = np.hypot(nearest[:, 0] - x, nearest[:, 1] - y)
        return out

    def clearance(self) -> float:
        """Distance from the robot's surface to the nearest surface (negative when touching)."""
        return float(self._distances(self.segments()).min() - self.spec.radius)

    def read(self) -> Readings:
        """Sense: one sonar frame, odometry, encoders and the bump switch; and record ground truth."""
        x, y, th = self.pose
        segs = self.segments()
        dist = self._distances(segs)
        # only what is within the sonars' reach can echo: cast against those segments alone
        near = segs[dist <= self.ring.max_range + self.spec.radius]
        ranges = sonar.read(self.ring, (x, y, th), self.spec.radius, near, self.rng)
        ox, oy, oth, os_ = self._odo
        tr = self.track
        tr.t.append(self.t)
        tr.x.append(x)
        tr.y.append(y)
        tr.theta.append(th)
        tr.clearance.append(float(dist.min() - self.spec.radius))
        return Readings(self.t, ranges, (ox, oy, oth, os_, self._v, self._w), self.encoders, self.contacts > 0)
