"""The entry points of the processes themselves: one module, the mediator, the hardware adapter, the
embedded router. ``subsume up`` starts these; a deployment can start them one by one on any host."""

from __future__ import annotations

import logging
import signal
import threading
from typing import Annotated

import typer

from .. import wiring
from ..bus import config as busconfig
from ..errors import ConfigError
from .common import Connect, Listen, Mode, Robot, ZenohConfig, errors, parse_params, settings, setup_logging

log = logging.getLogger("subsume")

Clock = Annotated[
    str,
    typer.Option(
        "--clock",
        envvar="SUBSUME_CLOCK",
        help="auto: sim time once a simulator publishes it; sim: wait for it; wall.",
    ),
]
SystemOpt = Annotated[
    str, typer.Option("--system", "-s", envvar="SUBSUME_SYSTEM", help="System (wiring) name or file.")
]


def _check_clock(clock: str) -> str:
    if clock not in ("auto", "sim", "wall"):
        raise ConfigError(f"--clock {clock!r}: expected auto, sim or wall", entry="--clock")
    return clock


@errors
def node(
    module: Annotated[str, typer.Argument(help="Module instance name in the system (e.g. feelforce).")],
    system: SystemOpt = "level0",
    param: Annotated[list[str] | None, typer.Option("--param", "-p", help="Override a parameter: NAME=VALUE.")] = None,
    robot: Robot = "robot",
    clock: Clock = "auto",
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """Run one behaviour module of a system as this process."""
    from ..bus.runner import ModuleRunner

    setup_logging()
    sysm = wiring.load(system, robot)
    spec = sysm.modules.get(module)
    if spec is None or module == wiring.ROBOT:
        names = ", ".join(m for m in sysm.modules if m != wiring.ROBOT)
        raise ConfigError(f"system {sysm.name!r} has no module {module!r}; it has {names}", entry=module)
    params = {**spec.params, **parse_params(param)}
    spec.cls.make_params(params, where="--param")
    runner = ModuleRunner(
        settings(zenoh_config, mode, connect, listen),
        robot,
        module,
        spec.cls(**params),
        sysm.routes(module),
        sysm.reset_keys(module),
        clock_mode=_check_clock(clock),
        node=spec.node,
    )
    raise typer.Exit(runner.run())


@errors
def mediator(
    system: SystemOpt = "level0",
    host: Annotated[str, typer.Option("--host", help="Mediate the wires whose sinks run on this host.")] = "robot",
    robot: Robot = "robot",
    clock: Clock = "auto",
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """Run the mediator (suppressor and inhibitor nodes) for one host."""
    from ..bus.mediator import Mediator

    setup_logging()
    sysm = wiring.load(system, robot)
    med = Mediator(
        settings(zenoh_config, mode, connect, listen),
        robot,
        sysm.mediation_plan(host),
        host,
        _check_clock(clock),
    )
    raise typer.Exit(med.run())


@errors
def adapter(
    system: SystemOpt = "level0",
    backend: Annotated[str, typer.Option("--backend", "-b", help="sim (more in hardware/).")] = "sim",
    world: Annotated[str, typer.Option("--world", "-w", help="World name or file (sim backend).")] = "suite",
    seed: Annotated[int, typer.Option("--seed", help="Seed of the simulation's noise.")] = 0,
    speed: Annotated[float, typer.Option("--speed", help="Sim seconds per wall second.")] = 1.0,
    duration: Annotated[float | None, typer.Option("--duration", help="Stop after this many sim seconds.")] = None,
    watchdog: Annotated[
        float, typer.Option("--watchdog", help="Motors stop after this long without a command [s].")
    ] = 0.3,
    track: Annotated[str | None, typer.Option("--track", help="Write the ground-truth track (JSON) here.")] = None,
    noise: Annotated[bool, typer.Option("--noise/--no-noise", help="Seeded sonar and odometry noise.")] = True,
    robot: Robot = "robot",
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """Run the hardware adapter: the only process that touches the (simulated or real) base."""
    from ..hardware import backend_class
    from ..hardware.adapter import Adapter
    from ..hardware.base import MotorBase
    from ..sim import world as worlds

    setup_logging()
    if not (speed > 0 and speed < 1e4):
        raise ConfigError(f"--speed {speed}: must be > 0", entry="--speed")
    if not watchdog > 0:
        raise ConfigError(f"--watchdog {watchdog}: must be > 0", entry="--watchdog")
    sysm = wiring.load(system, robot)
    backend_class(backend)  # an unknown backend, or one whose package is missing, fails here
    base: MotorBase
    if backend == "sim":
        from ..hardware.simbase import sim_base

        base = sim_base(worlds.load(world), seed=seed, noise=noise)
    else:
        raise ConfigError(f"backend {backend!r} cannot be configured from the command line yet", entry="--backend")
    ad = Adapter(
        settings(zenoh_config, mode, connect, listen),
        robot,
        base,
        sysm.routes(wiring.ROBOT),
        watchdog=watchdog,
        speed=speed,
        duration=duration,
        track=track,
        meta={"system": sysm.name, "seed": seed},
    )
    raise typer.Exit(ad.run())


@errors
def router(
    listen: Annotated[
        list[str] | None, typer.Option("--listen", "-l", help="Endpoint to listen on (repeatable).")
    ] = None,
    zenoh_config: ZenohConfig = None,
) -> None:
    """Run a Zenoh router (the embedded default bus: loopback only, no scouting)."""
    from ..bus.session import Bus

    setup_logging()
    endpoints = listen or [busconfig.DEFAULT_ROUTER]
    bus = Bus.open_router(endpoints, zenoh_config)
    log.info("router %s listening on %s", bus.zid, ", ".join(endpoints))
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    signal.signal(signal.SIGINT, lambda *_: done.set())
    done.wait()
    bus.close()
