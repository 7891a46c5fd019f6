"""FORWARD: makes the robot travel the distance TURN handed over, nose first or, for a negative
distance, tail first. While COLLIDE's halt for that end is present there is no motion that way
(turning is still allowed): a halt stops the motion in progress (Brooks 1986, level 0).

COLLIDE speaks for each end on every sonar frame; once it has spoken, ``guard`` seconds without a
word from it count as a halt: a COLLIDE killed or frozen in front of a wall must not leave FORWARD
driving into it. An end nothing ever spoke for (a system without COLLIDE) is not held."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Busy, Distance, Halt, Odometry, Velocity
from .module import NIL, Module, Outputs, Ports


class Forward(Module):
    inputs = {"distance": Distance, "halt": Halt, "back": Halt, "odometry": Odometry}
    outputs = {"forward": Velocity, "busy": Busy}

    @dataclass
    class Params:
        v_max: float = 0.35  # [m/s]
        v_min: float = 0.05
        gain: float = 1.0  # slow down over the last metre
        guard: float = 0.5  # COLLIDE's silence this long [s] halts its end (0.17 m at v_max)

    def reset(self) -> None:
        super().reset()
        self.s0 = 0.0
        self.goal = 0.0
        self.sign = 1.0
        self.unheard = False  # a distance came before the first odometry: act on it when that comes

    def halted(self, ports: Ports, now: float, sign: float) -> bool:
        end = "halt" if sign > 0 else "back"
        h = ports.get(end, Halt)
        return h is not None and (h.active or ports.age(end, now) > self.p.guard)

    def step(self, ports: Ports, now: float) -> Outputs:
        odo = ports.get("odometry", Odometry)
        fresh_cmd = ports.new("distance") or self.unheard
        if odo is None:
            self.unheard = fresh_cmd
            return {}
        self.unheard = False
        was = self.state
        out: Outputs = {}
        cmd = ports.get("distance", Distance)
        if fresh_cmd and cmd is not None:
            sign = math.copysign(1.0, cmd.d)
            if cmd.d == 0 or self.halted(ports, now, sign):
                self.state = NIL
                out["busy"] = Busy(False)  # refused or stopped: TURN must know
            else:
                self.state = "driving" if sign > 0 else "reversing"
                self.s0, self.goal, self.sign = odo.s, abs(cmd.d), sign
        if self.state != NIL and self.halted(ports, now, self.sign):
            self.state = NIL
        if self.state != NIL and (fresh_cmd or ports.new("odometry")):  # not again on each of COLLIDE's words
            remaining = self.goal - (odo.s - self.s0)
            if remaining <= 0.01:
                self.state = NIL
            else:
                v = max(self.p.v_min, min(self.p.v_max, self.p.gain * remaining))
                out["forward"] = Velocity(self.sign * v, 0.0)
        if self.state == NIL and was != NIL:
            out["forward"] = Velocity(0.0, 0.0)
        if (self.state == NIL) != (was == NIL):
            out["busy"] = Busy(self.state != NIL)
        return out
