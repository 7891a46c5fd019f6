"""AVOID: adds an attractive vector (WANDER's heading, WALL's vector, PATHPLAN's or SEEK's goal) to
FEELFORCE's repulsive force and sends the resulting heading on to TURN, suppressing RUNAWAY: the
heading "usually points in roughly the right direction, but is perturbed to avoid any obvious
obstacles" (Brooks 1986, level 1). The same module serves the wandering and the wall-hugging robot.

All the way, not only where the leg began: WANDER speaks once every 10 s, and a heading perturbed
only where its leg began drove the robot at a wall and left RUNAWAY to stop it there. So an
attraction is held in the odometry frame for its leg, and the heading perturbed afresh as the force
changes: the robot slides along a wall in its way. The hold ends when the leg is travelled, or
after ``hold`` seconds: a robot that cannot go is let be, idle, and WHENLOOK may look. (Held
longer, 6 s, a leg filled WANDER's 10 s, the robot was never idle the 2 s WHENLOOK waits for, and
level 2 looked late.)
An AVOID given no odometry holds nothing (WALL speaks every frame: the wall-hugger needs no hold).

When the repulsion is as strong as RUNAWAY's threshold, something is too close (or coming fast) and
the attraction yields: AVOID heads straight along the force, as RUNAWAY would, since it is AVOID that
keeps RUNAWAY suppressed — a goal must never steer the robot into the thing it should be fleeing.
And it flees as soon as such a force arrives, not at the attraction's next message: while AVOID is in
control, RUNAWAY is silenced, and a goal that updates twice a second would leave the robot standing
for half a second with something coming at it. It flees as RUNAWAY does: along the force, or the
nearest clear way when that one is blocked.

Unless the force is all of still things beside an open way: ``coming``, from FEELFORCE, says nothing
is coming, and a heading between the goal's and the one the force makes of it is clear for ``open``.
At a 1.2 m corridor's mouth the walls either side, 0.4 m off, sum to about the threshold, pointing
out, and the robot fled from every corridor that narrow. There they only steer it, as the paper's
AVOID does — as much of their force as leaves the heading open (all, half, a quarter or none: off
the corridor's axis the whole force turns the robot onto a jamb); boxed in, every heading is shut and
it flees as before. Nor is a way open that the robot's body would not clear: an echo nearer than
``near`` (one that alone is about RUNAWAY's threshold) must lie beside the way, taken where in its
sonar's cone it would be nearest it. Reversing towards a goal behind, with the pair of sonars
either side of the tail seeing a metre, the wall-hugger scraped along a wall 0.15 m off its
quarter into a collision, the force of it only steering.
The wall-hugger's AVOID is given ``coming``, and so is the wanderer's from level 2, where PATHPLAN
steers it to a freeway through a door; level 1's wanderer is not (with it, it fled less and was hit
more), and without it AVOID flees as it always did.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Force, Heading, Odometry, Sonar
from .module import Flight, Module, Outputs, Ports, way_clear, wrap_angle


class Avoid(Module):
    inputs = {"force": Force, "coming": Force, "attract": Force, "sonar": Sonar, "odometry": Odometry}
    outputs = {"heading": Heading}

    @dataclass
    class Params:
        repulsion: float = 1.0  # weight of the repulsive force in the sum
        distance: float = 2.0  # the longest leg it commands [m]; shorter for weaker vectors
        stale: float = 1.0  # a force older than this [s] is ignored
        danger: float = 1.2  # |force| at which the attraction yields and AVOID flees (RUNAWAY's threshold)
        flee: float = 0.5  # how far it flees then [m]
        clearance: float = 0.6  # a way to flee is clear when nothing is nearer along it [m] (RUNAWAY's)
        widest: float = 120.0  # the farthest it turns off the force for a clear way [degrees]
        patience: float = 1.0  # no way all round clear this long [s]: the longest single return (RUNAWAY's)
        hold: float = 3.0  # an attraction is held for its leg this long at most [s]
        resteer: float = 0.5  # and the heading perturbed afresh this often while held [s]
        open: float = 0.8  # a heading is open when the sonars facing it see nothing nearer [m]; 0: off
        near: float = 0.3  # and an echo nearer than this [m] must be cleared by the robot's body on it
        radius: float = 0.2  # the robot's, from its centre to the sonars [m]

    def reset(self) -> None:
        super().reset()
        self.held: tuple[float, float, float, float] | None = None  # angle (odometry frame), leg, odometer, when
        self.steered = -math.inf
        self.flight = Flight(self.p.patience, self.p.clearance, math.radians(self.p.widest))

    def holding(self, odo: Odometry | None, now: float) -> tuple[float, float] | None:
        """The held attraction in the robot frame now, as long as what is left of its leg, or None."""
        if self.held is None or odo is None or now - self.held[3] > self.p.hold:
            return None
        left, angle = self.held[1] - (odo.s - self.held[2]), self.held[0] - odo.theta
        return (left * math.cos(angle), left * math.sin(angle)) if left >= 0.1 else None

    def beside(self, force: Force, coming: Force | None, ring: Sonar | None, goal: tuple[float, float]) -> float | None:
        """How much of the force may steer the robot, when it is all of still things beside its way
        rather than in it (the walls of a corridor, at its mouth and along it); None when it is not.
        So it is when nothing is coming (FEELFORCE says so; without its word, who knows) and a heading
        between the goal's and the one the force makes of it is open: the sonars facing it see
        nothing within ``open``. The most of the force that leaves an open heading steers; boxed in,
        every heading is shut, and the robot flees as before."""
        if coming is None or ring is None or self.p.open <= 0 or coming.x != 0.0 or coming.y != 0.0:
            return None
        for share in (1.0, 0.5, 0.25, 0.0):
            k = share * self.p.repulsion
            a = math.atan2(goal[1] + k * force.y, goal[0] + k * force.x)
            if way_clear(ring, a, self.p.open) and self.passes(ring, a):
                return share
        return None

    def passes(self, ring: Sonar, angle: float) -> bool:
        """Whether a robot driving along ``angle`` clears every echo nearer than ``near``, each taken
        where in its sonar's cone it would be nearest the way."""
        half = math.pi / len(ring.ranges)
        for i, d in enumerate(ring.ranges):
            off = abs(wrap_angle(ring.bearing(i) - angle)) - half
            if d < self.p.near and off < math.pi / 2 and (d + self.p.radius) * math.sin(max(off, 0.0)) < self.p.radius:
                return False
        return True

    def step(self, ports: Ports, now: float) -> Outputs:
        att = ports.get("attract", Force)
        odo = ports.get("odometry", Odometry)
        force = ports.fresh("force", Force, now, self.p.stale)
        fresh = ports.fresh("attract", Force, now, self.p.stale) is not None
        held = self.holding(odo, now)
        in_control = fresh or held is not None  # RUNAWAY is silenced
        ring = ports.get("sonar", Sonar)
        if ring is not None and ports.new("sonar"):
            self.flight.see(ring, now)
        goal = (att.x, att.y) if fresh and att is not None else held
        coming = ports.fresh("coming", Force, now, self.p.stale)
        share = None if force is None or goal is None else self.beside(force, coming, ring, goal)
        if force is not None and share is not None:
            force = Force(share * force.x, share * force.y)  # beside the way: they only steer
        elif (
            force is not None
            and math.hypot(force.x, force.y) > self.p.danger
            and (ports.new("attract") or (ports.new("force") and in_control))
        ):
            self.state = "fleeing"
            way = self.flight.way(ring, math.atan2(force.y, force.x), now)
            return {"heading": Heading(way, self.p.flee)}
        if att is not None and ports.new("attract"):
            x, y = att.x, att.y
            if odo is not None:
                self.held = (odo.theta + math.atan2(y, x), min(self.p.distance, math.hypot(x, y)), odo.s, now)
        elif held is not None and ports.new("force") and now - self.steered >= self.p.resteer:
            x, y = held
        else:
            return {}
        self.steered = now
        dist = min(self.p.distance, math.hypot(x, y))
        if force is not None:
            x += self.p.repulsion * force.x
            y += self.p.repulsion * force.y
        if x == 0.0 and y == 0.0:
            return {}
        self.state = "steering"
        return {"heading": Heading(math.atan2(y, x), dist)}
