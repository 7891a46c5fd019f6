"""ESCAPE: when something is coming and what the robot is doing will not keep it out of the way, tries
the base's motions against what the sonars see and drives the one that keeps clearest (level 0).

RUNAWAY flees along the force, and TURN and FORWARD drive the flight the way they drive any heading:
an end that COLLIDE halts is not driven, and a robot boxed in fore and aft turns in place, its end
towards the way out. Between two things, one of them coming, that is standing still while it is run
into. Yet a robot with a wall at its tail can still back off along an arc that swings the tail
clear, and one turning towards a gap can drive while it turns: it is motions of the base, not
headings, that get it out of such a place, and which ones only trying them tells.

What the robot knows of the space round it is what the sonars see: each sonar's echo is the nearest
thing in its cone, so the cone is free up to the echo and may be full beyond. A thing that FEELFORCE
judges to be coming (``approach``) is as wide as the cone where it was seen (and ``spread``) and comes on down that
beam at the speed judged, taking the floor behind it. It is kept, where it was seen in the odometry
frame, for ``memory`` seconds: a robot turning or driving judges few of its echoes (FEELFORCE), and a
thing it stopped judging has not stopped. A motion keeps clear while the robot's outline, ``margin``
wider, stays in the free space and off the things coming.

Every frame, while the robot stands (turning in place, perhaps), what it is doing is tried over the
next ``warning`` seconds; if that meets something coming (and would not were nothing moving), ESCAPE
takes the motors. A robot on the move is fleeing or going somewhere already: RUNAWAY and AVOID feel
what comes where it will be (FEELFORCE), and its own motion makes the judgement of its echoes less
sure (a wall met at a grazing angle closes fast on the beams square to the path). ESCAPE tries each
plan (a speed and turn rate held half a second or a second, then another pair, within the base's
speeds and accelerations) over ``horizon`` and drives the one whose nearest approach to anything is
farthest, never one that goes nearer to a still surface than standing would. It drives that plan,
changing it only for one clearly clearer when it meets something it had not seen coming, for at
least ``least`` seconds and until standing still would keep clear; then TURN and FORWARD take over
where they were.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..bus.messages import Approach, Odometry, Sonar, Velocity
from .module import NIL, Module, Outputs, Ports

Array = NDArray[np.float64]


class Coming(NamedTuple):
    """Things judged coming, as seen from ``pose`` (odometry frame) at ``t``: per thing, the bearing
    of its beam (robot frame then), how far off its front was (from the robot's centre), its half
    width and its speed down the beam."""

    t: float
    pose: tuple[float, float, float]
    bearing: Array
    front: Array
    width: Array
    speed: Array


class Escape(Module):
    inputs = {"sonar": Sonar, "approach": Approach, "odometry": Odometry}
    outputs = {"forward": Velocity, "turn": Velocity}

    @dataclass
    class Params:
        radius: float = 0.2  # the robot's [m]
        margin: float = 0.05  # keep this far off everything [m]
        warning: float = 1.5  # act when the present motion meets something coming this soon [s]
        horizon: float = 3.0  # try each plan this far ahead [s]
        spread: float = 0.1  # a thing coming may reach this much wider than the cone it is seen in [m]
        memory: float = 1.0  # a thing judged coming is kept this long after it was last judged so [s]
        v_max: float = 0.35  # the plans' speeds and turn rates go up to these [m/s, rad/s]
        w_max: float = 2.0
        accel: float = 1.0  # and the base gets there this fast [m/s², rad/s²]
        alpha: float = 6.0
        dt: float = 0.1  # plans are stepped this finely [s]
        blind: float = 0.15  # a sonar cannot tell an echo nearer than this [m]: it may be touching
        standing: float = 0.05  # ESCAPE takes over a robot driving slower than this [m/s]
        least: float = 1.0  # and drives a plan at least this long [s]
        keep: float = 0.03  # a new plan must keep this much clearer than the one being driven [m]

    def reset(self) -> None:
        super().reset()
        self.plan: tuple[int, float] | None = None  # the plan ESCAPE drives, and since when
        self.coming: Coming | None = None
        self.before = np.zeros(0, dtype=bool)  # the beams judged coming in the frame before
        self.plans = self.make_plans()

    def make_plans(self) -> tuple[Array, Array]:
        """Each plan's commanded speed and turn rate at every step: one pair held throughout, or one
        for half a second or a second and then another."""
        steps = max(1, round(self.p.horizon / self.p.dt))
        levels = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
        pairs = [(v, w) for v in levels * self.p.v_max for w in levels * self.p.w_max]
        vs, ws = [], []
        for first in pairs:
            vs.append(np.full(steps, first[0]))
            ws.append(np.full(steps, first[1]))
            for lead in (0.5, 1.0):
                k = min(steps, round(lead / self.p.dt))
                for then in pairs:
                    if then != first:
                        vs.append(np.r_[np.full(k, first[0]), np.full(steps - k, then[0])])
                        ws.append(np.r_[np.full(k, first[1]), np.full(steps - k, then[1])])
        return np.array(vs), np.array(ws)

    def remember(self, ring: Sonar, app: Approach, odo: Odometry, now: float) -> None:
        """This frame's things coming, or the last frame's within ``memory``."""
        closing = np.array(app.closing)
        d = np.array(ring.ranges)
        now_coming = (closing > 0) & (d < ring.max_range)
        if len(self.before) != len(d):
            self.before = np.zeros(len(d), dtype=bool)
        # judged so in two frames running, by this beam or a neighbour: one frame's is often noise
        seen = np.flatnonzero(now_coming & (self.before | np.roll(self.before, 1) | np.roll(self.before, -1)))
        self.before = now_coming
        if len(seen):
            front = self.p.radius + np.maximum(d[seen], 0.0)
            bearing = np.array([ring.bearing(int(i)) for i in seen])
            width = front * math.tan(math.pi / len(d)) + self.p.spread
            self.coming = Coming(now, (odo.x, odo.y, odo.theta), bearing, front, width, closing[seen])
        elif self.coming is not None and now - self.coming.t > self.p.memory:
            self.coming = None

    def clearance(self, ring: Sonar, odo: Odometry, now: float, cmd_v: Array, cmd_w: Array) -> tuple[Array, Array]:
        """For each plan (rows of commanded speeds and turn rates), at each step, how far the robot's
        outline (``margin`` wider) stays inside the free space (negative: into something): with the
        things coming where they will be, and with everything where it is now."""
        p = self.p
        n = len(ring.ranges)
        d = np.array(ring.ranges)
        d[d >= ring.max_range] = np.inf  # no echo: nothing seen
        d[d <= p.blind] = 0.0
        steps = cmd_v.shape[1]
        x, y, th = (np.zeros(cmd_v.shape[0]) for _ in range(3))
        v, w = np.full(cmd_v.shape[0], odo.v), np.full(cmd_v.shape[0], odo.w)
        xs, ys = np.empty(cmd_v.shape), np.empty(cmd_v.shape)
        for k in range(steps):  # the base's accelerations, from its motion now (robot frame at this frame)
            v = v + np.clip(cmd_v[:, k] - v, -p.accel * p.dt, p.accel * p.dt)
            w = w + np.clip(cmd_w[:, k] - w, -p.alpha * p.dt, p.alpha * p.dt)
            th = th + w * p.dt
            x, y = x + v * np.cos(th) * p.dt, y + v * np.sin(th) * p.dt
            xs[:, k], ys[:, k] = x, y
        rim = np.linspace(0, 2 * math.pi, 12, endpoint=False)
        rho = p.radius + p.margin
        px = xs[..., None] + rho * np.cos(rim)
        py = ys[..., None] + rho * np.sin(rim)
        cone = np.floor((np.arctan2(py, px) - ring.angle0) / (2 * math.pi / n) + 0.5).astype(int) % n
        still = p.radius + d[cone] - np.hypot(px, py)
        coming = still
        if (c := self.coming) is not None:
            # each thing's beam where it was seen, in the robot's frame now
            x0, y0, th0 = c.pose
            dth = th0 - odo.theta
            cos, sin = math.cos(odo.theta), math.sin(odo.theta)
            ox, oy = (x0 - odo.x) * cos + (y0 - odo.y) * sin, (y0 - odo.y) * cos - (x0 - odo.x) * sin
            t = (np.arange(steps) + 1)[None, :, None] * p.dt + (now - c.t)
            for b, front, width, speed in zip(c.bearing, c.front, c.width, c.speed, strict=True):
                ux, uy = math.cos(b + dth), math.sin(b + dth)
                along = (px - ox) * ux + (py - oy) * uy
                across = (py - oy) * ux - (px - ox) * uy
                coming = np.minimum(coming, np.maximum(front - speed * t - along, np.abs(across) - width))
        return coming.min(axis=2), still.min(axis=2)

    def threatened(self, ring: Sonar, odo: Odometry, now: float, cmd_v: Array, cmd_w: Array) -> bool:
        """Whether these commands (one row) meet something coming that they would not meet were
        everything still."""
        coming, still = self.clearance(ring, odo, now, cmd_v[None, :], cmd_w[None, :])
        return bool(coming.min() < 0 and coming.min() < still.min() - 1e-9)

    def scores(self, ring: Sonar, odo: Odometry, now: float, cmd_v: Array, cmd_w: Array) -> Array:
        """Each plan's nearest approach to anything, things coming where they will be; -inf for one
        that goes nearer to a still surface than standing still (if that is in reach)."""
        coming, still = self.clearance(ring, odo, now, cmd_v, cmd_w)
        standing = self.clearance(ring, odo, now, np.zeros((1, 1)), np.zeros((1, 1)))[1].min()
        return np.where(still.min(axis=1) >= min(0.0, standing) - 1e-9, coming.min(axis=1), -np.inf)

    def step(self, ports: Ports, now: float) -> Outputs:
        ring = ports.get("sonar", Sonar)
        app = ports.get("approach", Approach)
        odo = ports.get("odometry", Odometry)
        if not ports.new("approach") or ring is None or app is None or odo is None:
            return {}
        if len(app.closing) != len(ring.ranges):
            return {}
        self.remember(ring, app, odo, now)
        if self.coming is None and self.plan is None:
            return {}
        cmd_v, cmd_w = self.plans
        warn = max(1, round(self.p.warning / self.p.dt))
        stand = np.zeros(warn)
        if self.plan is None:  # a robot standing (turning in place, perhaps): what it does, held
            if abs(odo.v) > self.p.standing or not self.threatened(
                ring, odo, now, np.full(warn, odo.v), np.full(warn, odo.w)
            ):
                return {}
            self.plan = (int(np.argmax(self.scores(ring, odo, now, cmd_v, cmd_w))), now)
        i, k = self.plan[0], int((now - self.plan[1]) / self.p.dt + 1e-9)
        if now - self.plan[1] >= self.p.least and (
            self.coming is None or not self.threatened(ring, odo, now, stand, stand)
        ):  # standing still would now keep clear: back to TURN and FORWARD
            self.plan, self.state = None, NIL
            return {"forward": Velocity(0.0, 0.0), "turn": Velocity(0.0, 0.0)}
        if k >= cmd_v.shape[1]:  # the plan is driven, and standing still would meet something coming
            self.plan, k = (int(np.argmax(self.scores(ring, odo, now, cmd_v, cmd_w))), now), 0
        elif self.coming is not None and self.threatened(ring, odo, now, cmd_v[i, k:], cmd_w[i, k:]):
            # something the plan did not see coming: another, if it keeps clearly clearer
            ahead = self.scores(ring, odo, now, cmd_v[i : i + 1, k:], cmd_w[i : i + 1, k:])[0]
            score = self.scores(ring, odo, now, cmd_v, cmd_w)
            if score.max() > ahead + self.p.keep:
                self.plan, k = (int(np.argmax(score)), now), 0
        i = self.plan[0]
        self.state = "escaping"
        return {"forward": Velocity(float(cmd_v[i, k]), 0.0), "turn": Velocity(0.0, float(cmd_w[i, k]))}
