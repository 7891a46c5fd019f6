"""LOOK: when WHENLOOK says so, waits for a candidate freeway from FREESPACE, checks it, and passes
it on as a goal, initialising INTEGRATE (Brooks 1986, level 2)."""

from __future__ import annotations

from dataclasses import dataclass

from ..bus.messages import Goal, Signal
from .module import NIL, Module, Outputs, Ports


class Look(Module):
    inputs = {"look": Signal, "freeway": Goal}
    outputs = {"goal": Goal}
    period = 0.25

    @dataclass
    class Params:
        wait: float = 2.0  # how long to wait for a candidate [s]
        min_distance: float = 3.0  # a candidate must be at least this long [m]
        margin: float = 1.0  # stop this short of the far end [m]

    def reset(self) -> None:
        super().reset()
        self.since = 0.0

    def step(self, ports: Ports, now: float) -> Outputs:
        if ports.new("look"):
            self.state, self.since = "looking", now
        if self.state != "looking":
            return {}
        cand = ports.fresh("freeway", Goal, now, 0.2)
        if cand is not None and cand.distance >= self.p.min_distance:
            self.state = NIL
            return {"goal": Goal(cand.angle, cand.distance - self.p.margin)}
        if now - self.since > self.p.wait:
            self.state = NIL
        return {}
