"""The robot as the control system sees it: the hardware adapter's ports.

Whatever the backend — the pymunk simulation, a Create 2 on a serial line, an ODrive on CAN — the
modules see these same ports on the same keys, so they cannot tell a simulated robot from a real one.
TURN and FORWARD each drive one input; the adapter adds them, as both of the paper's motor modules
feed the robot's motors.
"""

from __future__ import annotations

from ..bus.messages import Bump, Encoders, Odometry, Sonar, Velocity
from ..nodes.module import Module, Outputs, Ports


class Robot(Module):
    """The hardware adapter (not run by the module runner; see ``subsume.hardware.adapter``)."""

    inputs = {"turn": Velocity, "forward": Velocity}
    outputs = {
        "sonar": Sonar,
        "odometry": Odometry,
        "encoders": Encoders,
        "bump": Bump,
        "motors": Velocity,  # the command actually applied, after watchdog, clamping and e-stop
    }

    def step(self, ports: Ports, now: float) -> Outputs:
        raise NotImplementedError("the robot is the hardware adapter process")
