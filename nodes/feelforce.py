"""FEELFORCE: every sonar return is a repulsive force falling off as the square of its distance;
the module sums them into one composite force vector (Brooks 1986, level 0).

An echo that comes closer than the robot's own motion brings it is something moving towards it: it
is felt where it will be ``lookahead`` seconds from now, so that RUNAWAY (and AVOID, which adds this
force to its goal) get the robot out of its way before it is close, not after. So is a thing that
keeps up with a robot driving away from it (below): felt only where it is, it stopped being felt the
moment the flight from it worked, the flight ended, the robot slowed to a stop over the last of its
half metre, and the thing caught up. Each beam is compared with what was seen half a second before
in the direction it looks now: by the beam that looked there then, if the robot turned (a robot
turning in place, as TURN does before it drives, sees still surfaces at the ranges they were). While
the robot stands (nearly) still, every echo is judged. While it moves:

- the sonars it drives towards: along the path a still surface closes at the robot's own speed,
  whatever its shape; that is taken out, and anything closing faster is coming;
- the sonars it drives away from: a still surface never closes on them (a wall alongside keeps its
  range, a post falls behind); anything that closes at all is catching up, at that closing speed;
- the sonars square to the path, on echoes within a metre: driving by, a wall alongside keeps its
  range and a post's changes by a quarter of the robot's speed at most; a mover from the side closes
  at its own speed. Farther, a wall met at a grazing angle closes fast on these beams; and one the
  robot steers towards closes at its speed times the sine of the angle, so only what closes faster
  than ``across_approach`` counts (a robot bending in to hold a wall swayed on its own echo);
- not the oblique ones (45° off the path): there the change of a still surface's range depends on
  the angle of the surface, and the robot's motion cannot be taken out of it.

Caught between two things coming from opposite sides (a corridor with people both ways), their pushes
cancel, and the nearer one's sends the robot towards the other: there is no way out along their line.
Then the way out is across it, and it must be taken early, for a step aside takes a turn and half a
metre: the pair pushes square to their line, to the side with more room, felt where they will be
``pincer_lookahead`` seconds from now; the side is kept while the pincer lasts. One of the two may be
keeping up with a robot fleeing from it, which no beam sees closing: behind a robot on the move a
still thing falls back as fast as it drives, so one that does not is coming too.

Besides the force, it says which part of it is things coming (``coming``: what the lookahead and a
pincer's push added; nothing while all is still), so that AVOID can tell walls beside the robot's way,
which only need steering round, from something coming down it, which must be fled.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

from ..bus.messages import Force, Odometry, Sonar
from .module import Module, Outputs, Ports, wrap_angle


class Judged(NamedTuple):
    """What a window of sonar frames says of each echo: its speed towards the robot where it is coming
    (0 elsewhere), the speed of something keeping up behind, and whether the beams swung hardly at all
    off the directions they were compared in."""

    coming: list[float]
    following: list[float]
    steady: bool


class Feelforce(Module):
    inputs = {"sonar": Sonar, "odometry": Odometry}
    outputs = {"coming": Force, "force": Force}

    @dataclass
    class Params:
        gain: float = 0.1  # force of an obstacle 1 m away
        floor: float = 0.1  # ranges below this count as this (no infinite forces)
        lookahead: float = 1.5  # feel an approaching echo where it will be this much later [s]; 0: off
        window: float = 0.5  # judge approach over this much time [s]
        settle: float = 0.12  # and average each echo's closing speed over this long [s] (the sonar's noise)
        approach: float = 0.1  # an echo closing faster than this [m/s] is approaching
        still: float = 0.03  # the robot moved less than this over the window [m]: it stood still
        jump: float = 1.2  # faster than this is the beam finding another surface, not motion [m/s]
        near: float = 2.5  # only echoes nearer than this [m] are judged
        sweep: float = 0.15  # beams that swung further than this off a direction [rad] see other things there
        axis: float = 0.9  # while moving, sonars this aligned with the path (|cosine of the angle|) are judged
        across: float = 0.3  # and those this square to it (a mover from the side); the oblique ones are not
        across_near: float = 1.0  # square to the path, only echoes nearer than this [m]
        across_approach: float = 0.2  # closing faster than this [m/s]: steering towards a wall closes slower
        pincer: float = 120.0  # two approaching echoes this far apart [degrees] close from opposite sides
        pincer_lookahead: float = 3.0  # a pincer is felt where its jaws will be this much later [s]
        pincer_near: float = 1.5  # both jaws of a pincer nearer than this [m]
        follow_moved: float = 0.1  # something keeping up is judged when the robot drove this far [m]
        follow_spread: float = 0.15  # and both beams of the end it drove away from see it this alike [m]
        pincer_turn: float = 0.1  # and judged on beams swung less than this off where they were compared [rad]
        pincer_persist: float = 0.15  # a pincer seen this long [s] (gaps up to ``pincer_gap``) is acted on
        pincer_gap: float = 0.1
        pincer_hold: float = 1.0  # and its push kept this long after it was last seen [s]

    def reset(self) -> None:
        super().reset()
        self.past: deque[tuple[float, tuple[float, ...], Odometry | None]] = deque()
        self.recent: deque[tuple[float, list[float | None]]] = deque()  # each frame's closing speeds
        self.seen: tuple[float, float] | None = None  # a pincer seen since, and last
        self.aside: tuple[float, float, float] | None = None  # the side stepped to (odometry frame), how hard, when

    def judge(self, ring: Sonar, odo: Odometry | None, now: float) -> Judged:
        """Each echo's own speed towards the robot over the last ``window``, the robot's motion taken out,
        averaged over ``settle``: judged from two frames, 2 cm of sonar noise is a speed of ±0.06 m/s, and
        one of a standing robot's twelve echoes seemed to close faster than 0.1 m/s in a third of its frames."""
        n = len(ring.ranges)
        out, following = [0.0] * n, [0.0] * n
        self.past.append((now, ring.ranges, odo))
        while len(self.past) > 1 and now - self.past[1][0] >= self.p.window:
            self.past.popleft()
        closing: list[float | None] = [None] * n  # this frame's closing speeds, and what each must beat
        need = [math.inf] * n
        self.recent.append((now, closing))
        while now - self.recent[0][0] > self.p.settle:
            self.recent.popleft()
        if odo is None or (base := self.baseline(odo, now, n)) is None:
            return Judged(out, following, False)  # the beams swept round: their ranges are of other things
        t0, old, odo0, swept = base
        dt = now - t0
        moved = (odo.x - odo0.x) * math.cos(odo0.theta) + (odo.y - odo0.y) * math.sin(odo0.theta)
        moving = math.hypot(odo.x - odo0.x, odo.y - odo0.y) > self.p.still
        for i, (d, d0) in enumerate(zip(ring.ranges, old, strict=True)):
            if d >= min(self.p.near, ring.max_range) or d0 >= ring.max_range:
                continue
            cos_a = math.cos(ring.bearing(i))
            if moving and self.p.across < abs(cos_a) < self.p.axis:
                continue  # oblique to the path: its own motion changes the range by an unknown amount
            square = moving and abs(cos_a) <= self.p.across
            if square and d >= self.p.across_near:
                continue  # square to the path, far: a wall met at a grazing angle closes fast there
            towards = moved * cos_a  # how much nearer its own motion brought a point on this beam
            c = (d0 - d - (towards if moving and towards > 0 else 0.0)) / dt
            # over a shorter window the sonar's noise is a faster speed: it must close as far as over a whole one
            need[i] = (self.p.across_approach if square else self.p.approach) * self.p.window / dt
            if c < self.p.jump:
                closing[i] = c
        for i in range(n):
            seen = [speeds[i] for _, speeds in self.recent]
            if all(c is not None for c in seen):
                c = sum(c for c in seen if c is not None) / len(seen)
                if c > need[i]:
                    out[i] = c
        if abs(moved) >= self.p.follow_moved:
            self.followers(ring, old, moved, dt, following)
        return Judged(out, following, swept <= self.p.pincer_turn)

    def baseline(self, odo: Odometry, now: float, n: int) -> tuple[float, tuple[float, ...], Odometry, float] | None:
        """What each beam saw where it looks now, from the oldest frame of the window (at least half of
        it old) from which the robot turned by a whole number of sonar spacings, give or take ``sweep``;
        with the swing left over. None when in every frame the beams looked elsewhere.

        A beam's cone now lies within two of that frame's cones: the one that many beams round and its
        neighbour on the side of the swing left over. A sonar returns the nearest echo in its cone, so a
        still surface is now no nearer than the nearer of those two (a turn in place changes no still
        surface's range), and whatever is nearer came closer."""
        spacing = 2 * math.pi / n
        for t0, old, odo0 in self.past:
            if now - t0 < self.p.window / 2:
                break
            if odo0 is None or len(old) != n:
                continue
            turned = wrap_angle(odo.theta - odo0.theta)
            k = round(turned / spacing)
            swept = abs(turned - k * spacing)
            if swept <= self.p.sweep:
                side = 1 if turned > k * spacing else -1
                return t0, tuple(min(old[(i + k) % n], old[(i + k + side) % n]) for i in range(n)), odo0, swept
        return None

    def followers(self, ring: Sonar, old: tuple[float, ...], moved: float, dt: float, out: list[float]) -> None:
        """Something keeping up with the robot at the end it drives away from, into ``out``: both beams
        of that end see it, at ranges alike (a wall alongside is in one of them only), and its range
        shrank, or grew by less than half what a still thing's would (straight behind, that is the
        distance driven)."""
        n = len(ring.ranges)
        end = [i for i in range(n) if -math.cos(ring.bearing(i)) * math.copysign(1, moved) >= self.p.axis]
        ranges = [ring.ranges[i] for i in end]
        if len(end) != 2 or max(ranges) >= self.p.pincer_near or max(ranges) - min(ranges) > self.p.follow_spread:
            return
        keeps = [(old[i] - ring.ranges[i] + abs(moved) * abs(math.cos(ring.bearing(i)))) / dt for i in end]
        if min(keeps) > abs(moved) / dt / 2 and max(keeps) < self.p.jump:
            for i, k in zip(end, keeps, strict=True):
                out[i] = k

    def step(self, ports: Ports, now: float) -> Outputs:
        ring = ports.get("sonar", Sonar)
        if ring is None or not ports.new("sonar"):
            return {}
        n = len(ring.ranges)
        odo = ports.get("odometry", Odometry)
        judged = self.judge(ring, odo, now) if self.p.lookahead > 0 else Judged([0.0] * n, [0.0] * n, False)
        closing = [max(c, k) for c, k in zip(judged.coming, judged.following, strict=True)]
        fx = fy = cx = cy = 0.0  # the force, and the part of it that is things coming
        for i, d in enumerate(ring.ranges):
            if d >= ring.max_range:
                continue  # no echo: nothing there
            a = ring.bearing(i)
            f = self.p.gain / max(d - closing[i] * self.p.lookahead, self.p.floor) ** 2
            more = f - self.p.gain / max(d, self.p.floor) ** 2
            fx, fy = fx - f * math.cos(a), fy - f * math.sin(a)
            cx, cy = cx - more * math.cos(a), cy - more * math.sin(a)
        self.state = "approached" if any(closing) else "feeling"
        push = self.pincer_push(ring, judged, odo, now)
        if push is not None:
            fx, fy, cx, cy = fx + push[0], fy + push[1], cx + push[0], cy + push[1]
            self.state = "pinched"
        return {"coming": Force(cx, cy), "force": Force(fx, fy)}

    def pincer_push(self, ring: Sonar, judged: Judged, odo: Odometry | None, now: float) -> tuple[float, float] | None:
        """The push square to the line of two things closing from opposite sides, or None.

        One jaw is coming, the other coming too or keeping up; both within ``pincer_near``, judged on
        beams that swung hardly at all off the directions they were compared in (swinging, they sweep
        across surfaces). A pincer is acted on once it has been seen for ``pincer_persist`` (one frame's
        two echoes are not yet two things); the push, and its side, are then kept in the odometry frame
        for ``pincer_hold``, through the frames in which the robot turns aside and its echoes are not
        judged so."""
        jaw = (  # (bearing, range, speed, whether coming rather than keeping up)
            [
                (ring.bearing(i), ring.ranges[i], max(c, k), c > 0)
                for i, (c, k) in enumerate(zip(judged.coming, judged.following, strict=True))
                if (c > 0 or k > 0) and ring.ranges[i] < self.p.pincer_near
            ]
            if judged.steady
            else []
        )
        jaws, felt = None, 0.0
        for (a1, d1, c1, k1), (a2, d2, c2, k2) in itertools.combinations(jaw, 2):
            if not (k1 or k2) or abs(wrap_angle(a1 - a2)) < math.radians(self.p.pincer):
                continue
            f = sum(
                self.p.gain / max(d - c * self.p.pincer_lookahead, self.p.floor) ** 2 for d, c in ((d1, c1), (d2, c2))
            )
            if f > felt:
                jaws, felt = (a1, a2), f
        if jaws is not None:
            since = self.seen[0] if self.seen is not None and now - self.seen[1] <= self.p.pincer_gap else now
            self.seen = (since, now)
        if jaws is not None and now - since >= self.p.pincer_persist and odo is not None:
            # square to the line through the two: the bisector of one and the opposite of the other, turned
            line = math.atan2(math.sin(jaws[0]) - math.sin(jaws[1]), math.cos(jaws[0]) - math.cos(jaws[1]))
            sides = (wrap_angle(line + math.pi / 2), wrap_angle(line - math.pi / 2))
            if self.aside is not None and now - self.aside[2] <= self.p.pincer_hold:
                held = self.aside[0]
                side = min(sides, key=lambda a: abs(wrap_angle(a + odo.theta - held)))
            else:
                side = max(sides, key=lambda a: self.room(ring, a))
            self.aside = (wrap_angle(side + odo.theta), felt, now)
        if self.aside is None or odo is None or now - self.aside[2] > self.p.pincer_hold:
            return None
        side, felt = self.aside[0] - odo.theta, self.aside[1]
        return (felt * math.cos(side), felt * math.sin(side))

    def room(self, ring: Sonar, angle: float) -> float:
        """How much floor the sonars facing ``angle`` (within 60°) see, each echo up to ``near``."""
        return sum(min(d, self.p.near) for i, d in enumerate(ring.ranges) if math.cos(ring.bearing(i) - angle) > 0.5)
