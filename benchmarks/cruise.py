"""A cruise module for benchmarks: a constant forward speed, every ``period`` bus seconds (no paper module)."""

from __future__ import annotations

from dataclasses import dataclass

from subsume.bus.messages import Velocity
from subsume.nodes.module import Module, Outputs, Ports


class Cruise(Module):
    inputs = {}
    outputs = {"cmd": Velocity}

    @dataclass
    class Params:
        v: float = 0.1
        period: float = 0.02

    def __init__(self, **params: object) -> None:
        super().__init__(**params)
        self.period = self.p.period

    def step(self, ports: Ports, now: float) -> Outputs:
        return {"cmd": Velocity(self.p.v, 0.0)}
