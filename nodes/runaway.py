"""RUNAWAY: watches the magnitude of the composite force; if something has got too close, commands
a run away along the force: a heading and a distance (Brooks 1986, level 0).

Along the force, unless that way is blocked: caught between a wall in front and something coming
from behind, the force points at the wall, COLLIDE halts the run, and the robot stands still while it
is run into. Then it runs the nearest way that is clear (``nearest_clear``): sideways, out of the line;
and boxed in all round for a second, towards the longest return (``Flight``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Force, Heading, Sonar
from .module import NIL, Flight, Module, Outputs, Ports


class Runaway(Module):
    inputs = {"force": Force, "sonar": Sonar}
    outputs = {"heading": Heading}

    @dataclass
    class Params:
        threshold: float = 1.2  # |force| above which the robot flees
        distance: float = 0.5  # how far to run [m]
        clearance: float = 0.6  # a way is clear when nothing is nearer along it [m]
        widest: float = 120.0  # the farthest it turns off the force for a clear way [degrees]
        patience: float = 1.0  # no way all round clear this long [s]: the longest single return (``Flight``)

    def reset(self) -> None:
        super().reset()
        self.flight = Flight(self.p.patience, self.p.clearance, math.radians(self.p.widest))

    def step(self, ports: Ports, now: float) -> Outputs:
        ring = ports.get("sonar", Sonar)
        if ring is not None and ports.new("sonar"):
            self.flight.see(ring, now)
        f = ports.get("force", Force)
        if f is None or not ports.new("force"):
            return {}
        if math.hypot(f.x, f.y) <= self.p.threshold:
            self.state = NIL
            return {}
        self.state = "fleeing"
        way = self.flight.way(ring, math.atan2(f.y, f.x), now)
        return {"heading": Heading(way, self.p.distance)}
