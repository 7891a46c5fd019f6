"""AVOID: adds an attractive vector (WANDER's heading, WALL's vector, PATHPLAN's or SEEK's goal) to
FEELFORCE's repulsive force and sends the resulting heading on to TURN, suppressing RUNAWAY: the
heading "usually points in roughly the right direction, but is perturbed to avoid any obvious
obstacles" (Brooks 1986, level 1). The same module serves the wandering and the wall-hugging robot.

When the repulsion is as strong as RUNAWAY's threshold, something is too close (or coming fast) and
the attraction yields: AVOID heads straight along the force, as RUNAWAY would, since it is AVOID that
keeps RUNAWAY suppressed — a goal must never steer the robot into the thing it should be fleeing.
And it flees as soon as such a force arrives, not at the attraction's next message: while AVOID is in
control, RUNAWAY is silenced, and a goal that updates twice a second would leave the robot standing
for half a second with something coming at it. It flees as RUNAWAY does: along the force, or the
nearest clear way when that one is blocked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Force, Heading, Sonar
from .module import Module, Outputs, Ports, clear_way


class Avoid(Module):
    inputs = {"force": Force, "attract": Force, "sonar": Sonar}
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

    def step(self, ports: Ports, now: float) -> Outputs:
        att = ports.get("attract", Force)
        force = ports.fresh("force", Force, now, self.p.stale)
        in_control = ports.fresh("attract", Force, now, self.p.stale) is not None  # RUNAWAY is silenced
        danger = force is not None and math.hypot(force.x, force.y) > self.p.danger
        if force is not None and danger and (ports.new("attract") or (ports.new("force") and in_control)):
            self.state = "fleeing"
            angle = math.atan2(force.y, force.x)
            way = clear_way(ports.get("sonar", Sonar), angle, self.p.clearance, math.radians(self.p.widest))
            return {"heading": Heading(way, self.p.flee)}
        if att is None or not ports.new("attract"):
            return {}
        x, y = att.x, att.y
        if force is not None:
            x += self.p.repulsion * force.x
            y += self.p.repulsion * force.y
        if x == 0.0 and y == 0.0:
            return {}
        self.state = "steering"
        dist = min(self.p.distance, math.hypot(att.x, att.y))
        return {"heading": Heading(math.atan2(y, x), dist)}
