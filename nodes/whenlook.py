"""WHENLOOK: watches only the "busy" line; whenever the robot has been sitting idle for a few
seconds it inhibits WANDER, so the robot does not stray, and starts LOOK (Brooks 1986, level 2).

One look per idle spell: if LOOK finds nothing within ``patience``, WANDER is let go and WHENLOOK
waits for the robot to have moved before it looks again."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Busy, Signal
from .module import NIL, Module, Outputs, Ports


class Whenlook(Module):
    inputs = {"busy": Busy}
    outputs = {"inhibit": Signal, "look": Signal}
    period = 0.25

    @dataclass
    class Params:
        idle: float = 2.0  # seconds idle before looking
        patience: float = 4.0  # how long a look may take before WANDER is let go again

    def reset(self) -> None:
        super().reset()
        self.idle_since = math.inf
        self.look_at = -math.inf
        self.last_inhibit = -math.inf

    def step(self, ports: Ports, now: float) -> Outputs:
        b = ports.get("busy", Busy)
        if b is None:
            return {}
        if b.busy:
            self.idle_since = math.inf
            self.state = NIL
            return {}
        self.idle_since = min(self.idle_since, now)
        out: Outputs = {}
        if self.state == NIL and now - self.idle_since >= self.p.idle:
            self.state = "looking"
            self.look_at = now
            out["look"] = Signal(1.0)
        if self.state == "looking":
            if now - self.look_at > self.p.patience:
                # LOOK found nothing: let WANDER move the robot on; look again after it has moved
                self.state = "waiting"
            elif now - self.last_inhibit >= 0.5:
                self.last_inhibit = now
                out["inhibit"] = Signal(1.0)
        return out
