"""The process commands: one module, the mediator, the hardware adapter, the embedded router.
``subsume up`` starts these (through the lean ``subsume.procs``); a deployment can start them one by
one on any host."""

from __future__ import annotations

from typing import Annotated

import typer

from .. import procs
from .common import (
    CanInterface,
    Channel,
    Connect,
    DevicePort,
    HwConfig,
    HwSetting,
    Listen,
    Mode,
    Robot,
    ZenohConfig,
    errors,
)

Clock = Annotated[
    str,
    typer.Option(
        "--clock", envvar="SUBSUME_CLOCK", help="auto: sim time once a simulator publishes it; sim: wait for it; wall."
    ),
]
SystemOpt = Annotated[
    str, typer.Option("--system", "-s", envvar="SUBSUME_SYSTEM", help="System (wiring) name or file.")
]


def _common(
    system: str,
    robot: str,
    clock: str,
    zenoh_config: str | None,
    mode: str | None,
    connect: list[str] | None,
    listen: list[str] | None,
) -> procs.Common:
    return procs.Common(system, robot, clock, zenoh_config, mode, connect or [], listen or [])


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
    c = _common(system, robot, clock, zenoh_config, mode, connect, listen)
    raise typer.Exit(procs.run_node(c, module, param))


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
    c = _common(system, robot, clock, zenoh_config, mode, connect, listen)
    raise typer.Exit(procs.run_mediator(c, host))


@errors
def adapter(
    system: SystemOpt = "level0",
    backend: Annotated[str, typer.Option("--backend", "-b", help="sim, create2 or odrive.")] = "sim",
    world: Annotated[str, typer.Option("--world", "-w", help="World name or file (sim backend).")] = "suite",
    seed: Annotated[int, typer.Option("--seed", help="Seed of the simulation's noise.")] = 0,
    speed: Annotated[float, typer.Option("--speed", help="Sim seconds per wall second.")] = 1.0,
    duration: Annotated[float | None, typer.Option("--duration", help="Stop after this many sim seconds.")] = None,
    watchdog: Annotated[
        float, typer.Option("--watchdog", help="Motors stop after this long without a command [s].")
    ] = 0.3,
    track: Annotated[str | None, typer.Option("--track", help="Write the ground-truth track (JSON) here.")] = None,
    noise: Annotated[bool, typer.Option("--noise/--no-noise", help="Seeded sonar and odometry noise.")] = True,
    port: DevicePort = None,
    can_interface: CanInterface = None,
    channel: Channel = None,
    hw_config: HwConfig = None,
    hw: HwSetting = None,
    robot: Robot = "robot",
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """Run the hardware adapter: the only process that touches the (simulated or real) base."""
    c = _common(system, robot, "auto", zenoh_config, mode, connect, listen)
    table = procs.hw_settings(hw or [], port=port, can_interface=can_interface, channel=channel)
    a = procs.AdapterOptions(backend, world, seed, speed, duration, watchdog, track, noise, hw_config, table)
    raise typer.Exit(procs.run_adapter(c, a))


@errors
def router(
    listen: Annotated[
        list[str] | None, typer.Option("--listen", "-l", help="Endpoint to listen on (repeatable).")
    ] = None,
    connect: Annotated[
        list[str] | None,
        typer.Option("--connect", "-e", help="Another host's router to link to, and re-link after a cut (repeatable)."),
    ] = None,
    zenoh_config: ZenohConfig = None,
) -> None:
    """Run a Zenoh router (the embedded default bus: loopback only, no scouting)."""
    raise typer.Exit(procs.run_router(listen, zenoh_config, connect))
