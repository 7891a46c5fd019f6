"""The ``sim`` backend: the pymunk simulation as a motor base, stepped inside the adapter process.

Running the simulator in the adapter's process saves a bus hop on every sensor frame and every motor
command (the modules cannot tell: they see the same keys as with a real base).
"""

from __future__ import annotations

from ..errors import ConfigError
from ..sim.readings import Readings
from ..sim.simulator import RobotSpec, Simulator
from ..sim.world import World
from .base import Limits, MotorBase


class SimBase(MotorBase):
    simulated = True

    def __init__(self, world: World, *, seed: int = 0, robot: RobotSpec | None = None, dt: float = 0.01) -> None:
        spec = robot or RobotSpec()
        super().__init__(Limits(spec.v_max, spec.w_max))
        self.sim = Simulator(world, robot=spec, dt=dt, seed=seed)

    def _drive(self, v: float, w: float) -> None:
        self.sim.command(v, w)

    def poll(self, dt: float) -> Readings:
        steps = max(1, round(dt / self.sim.dt))
        for _ in range(steps):
            self.sim.step()
        return self.sim.read()

    def health(self) -> dict[str, float]:
        h = super().health()
        h["collisions"] = self.sim.collisions
        return h


def sim_base(world: World, *, seed: int = 0, noise: bool = True) -> SimBase:
    """The sim backend as ``subsume sim run`` uses it: with noise, the seed makes each run differ.

    Noise: 2 cm of sonar range noise, 2 % of wheel slip, and a start pose jittered by up to 10 cm
    and 0.1 rad.
    """
    import dataclasses
    import random

    from ..sim.sonar import SonarRing

    if noise:
        rnd = random.Random(seed)
        x, y, th = world.start
        dx, dy, dth = rnd.uniform(-0.1, 0.1), rnd.uniform(-0.1, 0.1), rnd.uniform(-0.1, 0.1)
        spec = RobotSpec(slip=0.02)
        try:
            base = SimBase(dataclasses.replace(world, start=(x + dx, y + dy, th + dth)), seed=seed, robot=spec)
        except ConfigError:  # jittered into something: the start as written (which, if wrong, says so)
            base = SimBase(dataclasses.replace(world, start=(x, y, th + dth)), seed=seed, robot=spec)
        base.sim.ring = SonarRing(noise=0.02)
        return base
    return SimBase(world, seed=seed)
