"""TURN: rotates the robot until it faces the commanded heading, then passes control (the distance)
to FORWARD, and holds the heading while FORWARD drives (Brooks 1986, level 0).

The robot is round, with sonars all round, so its tail is as good a front as its nose: a heading
behind it is taken tail first and the distance handed over as a negative one (drive in reverse).
So every heading is within a quarter turn of one end, and TURN hands over at once, steering the
rest on the move: a robot standing still while it turns is a robot that something can run into
(in generated worlds with carts and people, turning in place first was how it got hit). A robot
that must not back up (``reverse = false``) turns first, then goes, as the paper's did.

An end that COLLIDE halts cannot be driven: FORWARD refuses the leg (or stops short of it). Steering
on the move turns nothing that cannot move, so TURN turns on towards the heading and offers FORWARD
the leg again as it turns: a robot boxed in fore and aft, the way out to one side, goes the moment its
end comes clear. Refused when facing the heading, that way is shut and TURN is done.

States: nil (idle) → turning → holding → nil when FORWARD reports it is done. A new heading close to
the current one while holding only updates the target, so a stream of headings steers smoothly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..bus.messages import Busy, Distance, Heading, Odometry, Velocity
from .module import NIL, Module, Outputs, Ports, wrap_angle


class Turn(Module):
    inputs = {"heading": Heading, "odometry": Odometry, "forward_busy": Busy}
    outputs = {"turn": Velocity, "forward": Distance, "busy": Busy}

    @dataclass
    class Params:
        gain: float = 3.0  # turn rate per radian of error
        w_max: float = 1.5  # [rad/s]
        w_min: float = 0.25  # slower turns stall in the wheels' deadband
        tolerance: float = 1.58  # hand over within this error [rad]: over a quarter turn, so with reverse always
        hold: float = 1.4  # a new heading this close keeps FORWARD driving, steering on the move [rad]
        hold_gain: float = 2.0
        w_hand: float = 2.0  # the hand-over's first correction may be this fast (the sim base's top) [rad/s]
        commit: float = 0.5  # once turning, keep the target this long before taking a new one [s]
        reverse: bool = True  # take a heading behind the robot tail first
        hysteresis: float = 0.35  # keep the current end in front until a heading is this far past abeam [rad]
        aligned: float = 0.25  # refused this close to the heading [rad], TURN is done
        reoffer: float = 0.1  # and offer it the leg again this often as the end turns [s]

    def reset(self) -> None:
        super().reset()
        self.target = 0.0
        self.distance = 0.0
        self.direction = 1.0  # +1 nose first, -1 tail first
        self.handed_at = -math.inf
        self.turn_since = -math.inf
        self.s_hand, self.s_hand_t = 0.0, -math.inf  # the odometer at the hand-over, and when
        self.refused = False  # FORWARD refused the leg: turn on, offering it again
        self.unheard = False  # a heading came before the first odometry: act on it when that comes

    def aim(self, theta: float, angle: float) -> None:
        """Face ``angle`` (robot frame) with the nose or, if it is behind, with the tail. Near abeam
        (within ``hysteresis`` of it) either end turns about as far; the current end is kept, unless
        the other keeps the target where it was: a heading that flips to the other side (a way out
        on each, the two ends of one line) reverses the drive instead of turning the robot round."""
        h = self.p.hysteresis
        if self.state != NIL and self.p.reverse and abs(abs(angle) - math.pi / 2) <= h:
            nose = abs(wrap_angle(theta + angle - self.target))
            tail = abs(wrap_angle(theta + angle + math.pi - self.target))
            if abs(nose - tail) > 2 * h:
                self.direction = -1.0 if tail < nose else 1.0
        else:
            self.direction = -1.0 if self.p.reverse and abs(angle) > math.pi / 2 else 1.0
        self.target = theta + angle + (math.pi if self.direction < 0 else 0.0)

    def steer(self, err: float, limit: float) -> Velocity:
        """The turn rate that steers towards the heading while FORWARD drives, never over ``limit``."""
        return Velocity(0.0, max(-limit, min(limit, self.p.hold_gain * err)))

    def step(self, ports: Ports, now: float) -> Outputs:
        odo = ports.get("odometry", Odometry)
        fresh_heading = ports.new("heading") or self.unheard
        if odo is None:
            self.unheard = fresh_heading
            return {}
        self.unheard = False
        out: Outputs = {}
        was = self.state
        head = ports.get("heading", Heading)
        committed = self.state == "turning" and now - self.turn_since < self.p.commit
        if fresh_heading and head is not None and not committed:
            # a stream of headings must not make the robot dither: a turn, once begun, is kept a while
            before = self.direction
            self.aim(odo.theta, head.angle)
            self.distance = head.distance
            err = abs(wrap_angle(self.target - odo.theta))
            if self.state == "holding" and err < self.p.hold and self.direction == before:
                out["forward"] = Distance(self.direction * self.distance)
                self.s_hand, self.s_hand_t = odo.s, now
            else:
                if self.state == "holding":
                    out["forward"] = Distance(0.0)
                if self.state != "turning":
                    self.turn_since = now
                self.state = "turning"
        fwd = ports.get("forward_busy", Busy)
        if (
            self.state == "holding"
            and ports.new("forward_busy")
            and fwd is not None
            and not fwd.busy
            and now - self.handed_at > 0.05
            and "forward" not in out
        ):
            short = odo.s - self.s_hand < abs(self.distance) / 2  # refused, or halted on the way
            if short and abs(wrap_angle(self.target - odo.theta)) > self.p.aligned:
                self.refused = True  # keep turning towards the heading, offering the leg again
            else:
                self.state, self.refused = NIL, False
        if fwd is not None and fwd.busy and ports.new("forward_busy"):
            self.refused = False
        err = wrap_angle(self.target - odo.theta)
        if self.state == "holding" and self.refused and "forward" not in out and now - self.s_hand_t >= self.p.reoffer:
            out["forward"] = Distance(self.direction * self.distance)
            self.s_hand, self.s_hand_t = odo.s, now
        if self.state == "turning":
            if abs(err) < self.p.tolerance:
                self.state = "holding"
                self.handed_at, self.s_hand, self.s_hand_t = now, odo.s, now
                out["forward"] = Distance(self.direction * self.distance)
                out["turn"] = self.steer(err, self.p.w_hand)
            else:
                w = max(self.p.w_min, min(self.p.w_max, self.p.gain * abs(err)))
                out["turn"] = Velocity(0.0, math.copysign(w, err))
        elif self.state == "holding":
            if ports.new("odometry"):
                out["turn"] = self.steer(err, self.p.w_max)
        elif was != NIL:
            out["turn"] = Velocity(0.0, 0.0)
        if (self.state == NIL) != (was == NIL):
            out["busy"] = Busy(self.state != NIL)
        return out
