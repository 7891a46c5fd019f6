"""GIVE-UP: sometimes the robot cannot reach its goal; if an attempt has not succeeded within a time
limit (2 minutes on the wandering robot), this stops it (Brooks 1986, levels 2)."""

from __future__ import annotations

from dataclasses import dataclass

from ..bus.messages import Goal, Signal
from .module import NIL, Module, Outputs, Ports


class Giveup(Module):
    inputs = {"integral": Goal}
    outputs = {"stop": Signal}
    period = 1.0

    @dataclass
    class Params:
        limit: float = 120.0  # [s]
        quiet: float = 5.0  # no integral for this long: the attempt ended by itself [s]

    def reset(self) -> None:
        super().reset()
        self.since = 0.0

    def step(self, ports: Ports, now: float) -> Outputs:
        active = ports.age("integral", now) < self.p.quiet
        if not active:
            self.state = NIL
            return {}
        if self.state == NIL:
            self.state, self.since = "timing", now
        if now - self.since > self.p.limit:
            self.state = NIL
            self.since = now
            return {"stop": Signal(1.0)}
        return {}
