"""A relay module for benchmarks: passes its sonar input straight to its output (no paper module)."""

from __future__ import annotations

from subsume.bus.messages import Sonar
from subsume.nodes.module import Module, Outputs, Ports


class Relay(Module):
    inputs = {"sonar": Sonar}
    outputs = {"sonar": Sonar}

    def step(self, ports: Ports, now: float) -> Outputs:
        msg = ports.get("sonar", Sonar)
        return {"sonar": msg} if msg is not None and ports.new("sonar") else {}
