"""The processes themselves — one module, the mediator, the hardware adapter, the embedded router, the
recorder —
without the CLI framework, so that each of the many module processes starts fast and stays small.

``subsume node|mediator|adapter|router`` (typer) and ``python -m subsume.procs ...`` (what the launcher
spawns, argparse) both end up here with the same arguments.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import threading
from dataclasses import dataclass, field

from . import realtime, wiring
from .bus import config as busconfig
from .errors import BusError, ConfigError, SubsumeError
from .signals import stop_event_on_signals

log = logging.getLogger("subsume")


@dataclass
class Common:
    system: str = "level0"
    robot: str = "robot"
    clock: str = "auto"
    zenoh_config: str | None = None
    mode: str | None = None
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)

    def settings(self) -> busconfig.BusSettings:
        return busconfig.resolve(
            config_file=self.zenoh_config, mode=self.mode, connect=self.connect, listen=self.listen
        )

    def check_clock(self) -> str:
        if self.clock not in ("auto", "sim", "wall"):
            raise ConfigError(f"--clock {self.clock!r}: expected auto, sim or wall", entry="--clock")
        return self.clock


def setup_logging() -> None:
    level = os.environ.get("SUBSUME_LOG", "INFO").upper()
    logging.basicConfig(
        level=getattr(logging, level, logging.INFO),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )


def parse_params(items: list[str] | None) -> dict[str, str]:
    out = {}
    for item in items or []:
        k, sep, v = item.partition("=")
        if not sep or not k:
            raise ConfigError(f"--param {item!r}: write NAME=VALUE", entry="--param")
        out[k] = v
    return out


def run_node(c: Common, module: str, params: list[str] | None = None) -> int:
    """Run one behaviour module of a system as this process."""
    from .bus.runner import ModuleRunner

    setup_logging()
    sysm = wiring.load(c.system, c.robot)
    spec = sysm.modules.get(module)
    if spec is None or module == wiring.ROBOT:
        names = ", ".join(m for m in sysm.modules if m != wiring.ROBOT)
        raise ConfigError(f"system {sysm.name!r} has no module {module!r}; it has {names}", entry=module)
    merged = {**spec.params, **parse_params(params)}
    spec.cls.make_params(merged, where="--param")
    if spec.priority == "realtime":
        realtime.enter(module)
    runner = ModuleRunner(
        c.settings(),
        c.robot,
        module,
        spec.cls(**merged),
        sysm.routes(module),
        sysm.reset_keys(module),
        clock_mode=c.check_clock(),
        node=spec.node,
        routes_for=lambda system: _routes(system, c.robot, module),
    )
    return runner.run()


def _routes(system: str, robot: str, module: str) -> tuple[dict[str, str], list[str]]:
    """A module's routes in another system (a layer attached or taken down); none if it left it."""
    s = wiring.load(system, robot)
    if module not in s.modules:
        return {}, []
    return s.routes(module), s.reset_keys(module)


def run_mediator(c: Common, host: str = "robot") -> int:
    """Run the mediator (suppressor and inhibitor nodes) for the sinks on one host."""
    from .bus.mediator import Mediator

    setup_logging()
    sysm = wiring.load(c.system, c.robot)
    clock = c.check_clock()
    realtime.enter("mediator")  # every suppressed wire, level 0's too, passes through it
    med = Mediator(
        c.settings(),
        c.robot,
        sysm.mediation_plan(host),
        host,
        clock,
        plan_for=lambda system: wiring.load(system, c.robot).mediation_plan(host),
    )
    return med.run()


@dataclass
class AdapterOptions:
    backend: str = "sim"
    world: str = "suite"
    seed: int = 0
    speed: float = 1.0
    duration: float | None = None
    watchdog: float = 0.3
    track: str | None = None
    noise: bool = True
    hw_config: str | None = None  # a TOML file with a table per backend ([create2], [odrive])
    hw: dict[str, object] = field(default_factory=dict)  # backend settings from the command line


def hw_settings(
    pairs: list[str], *, port: str | None = None, can_interface: str | None = None, channel: str | None = None
) -> dict[str, object]:
    """The device options and ``--hw KEY=VALUE`` pairs (over them) as a backend table; values are strings,
    the backend converts them."""
    named = {"port": port, "can_interface": can_interface, "channel": channel}
    out: dict[str, object] = {k: v for k, v in named.items() if v is not None}
    for pair in pairs:
        key, eq, value = pair.partition("=")
        if not eq or not key.strip():
            raise ConfigError(f"{pair!r}: expected KEY=VALUE, e.g. --hw port=/dev/ttyUSB0", entry="--hw")
        out[key.strip().replace("-", "_")] = value.strip()
    return out


def run_adapter(c: Common, a: AdapterOptions) -> int:
    """Run the hardware adapter: the only process that touches the (simulated or real) base."""
    from .hardware import backend_class
    from .hardware.adapter import Adapter
    from .hardware.base import MotorBase
    from .sim import world as worlds

    setup_logging()
    if not 0 < a.speed < 1e4:
        raise ConfigError(f"--speed {a.speed}: must be > 0", entry="--speed")
    if not a.watchdog > 0:
        raise ConfigError(f"--watchdog {a.watchdog}: must be > 0", entry="--watchdog")
    if a.duration is not None and not a.duration > 0:
        raise ConfigError(f"--duration {a.duration}: must be > 0", entry="--duration")
    sysm = wiring.load(c.system, c.robot)
    cls = backend_class(a.backend)  # an unknown backend, or one whose package is missing, fails here
    base: MotorBase
    if a.backend == "sim":
        from .hardware.simbase import sim_base

        base = sim_base(worlds.load(a.world), seed=a.seed, noise=a.noise)
    else:
        from .hardware.options import backend_table

        table, source = backend_table(a.hw_config, a.backend, a.hw)
        base = cls.from_config(table, source)
    realtime.enter("adapter")  # the motor commands' last hop and the watchdog that stops them
    ad = Adapter(
        c.settings(),
        c.robot,
        base,
        sysm.routes(wiring.ROBOT),
        watchdog=a.watchdog,
        speed=a.speed,
        duration=a.duration,
        track=a.track,
        meta={"system": sysm.name, "seed": a.seed},
        routes_for=lambda system: wiring.load(system, c.robot).routes(wiring.ROBOT),
    )
    if base.simulated:
        realtime.leave()  # the physics loop: its bus threads, started above, hear the commands at real-time
    return ad.run()


def run_router(listen: list[str] | None, zenoh_config: str | None = None, connect: list[str] | None = None) -> int:
    """Run a Zenoh router (the embedded default bus: loopback only, no scouting) until SIGTERM;
    ``connect``: other hosts' routers to link to (and to re-link to whenever a link comes back)."""
    from .bus.session import Bus

    setup_logging()
    endpoints = listen or ([] if zenoh_config else [busconfig.DEFAULT_ROUTER])  # a file says where itself
    bus = Bus.open_router(endpoints, zenoh_config, connect or [])
    log.info("router %s listening on %s", bus.zid, ", ".join(endpoints) or f"the endpoints of {zenoh_config}")
    done = threading.Event()
    stop_event_on_signals(done)
    done.wait()
    bus.close()
    return 0


def run_record(c: Common, out: str, world: str | None = None, seed: int | None = None) -> int:
    """Record the robot's whole bus into ``out`` (MCAP) until SIGTERM: ``up``/``sim run --record``."""
    from . import record
    from .bus.session import Bus

    setup_logging()
    bus = Bus.open(c.settings())
    stop = threading.Event()
    stop_event_on_signals(stop)
    try:
        record.run_recorder(
            bus, out, record.default_patterns(c.robot), record.metadata(c.robot, c.system, world=world, seed=seed), stop
        )
    finally:
        bus.close()
    return 0


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m subsume.procs", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("--system", "-s", default=os.environ.get("SUBSUME_SYSTEM", "level0"))
        p.add_argument("--robot", "-r", default=os.environ.get("SUBSUME_ROBOT", "robot"))
        p.add_argument("--clock", default=os.environ.get("SUBSUME_CLOCK", "auto"))
        p.add_argument("--zenoh-config", default=os.environ.get(busconfig.ENV_CONFIG))
        p.add_argument("--mode")
        p.add_argument("--connect", "-e", action="append", default=[])
        p.add_argument("--listen", "-l", action="append", default=[])

    n = sub.add_parser("node")
    n.add_argument("module")
    n.add_argument("--param", "-p", action="append", default=[])
    common(n)
    m = sub.add_parser("mediator")
    m.add_argument("--host", default="robot")
    common(m)
    a = sub.add_parser("adapter")
    a.add_argument("--backend", "-b", default="sim")
    a.add_argument("--world", "-w", default="suite")
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--speed", type=float, default=1.0)
    a.add_argument("--duration", type=float)
    a.add_argument("--watchdog", type=float, default=0.3)
    a.add_argument("--track")
    a.add_argument("--no-noise", dest="noise", action="store_false")
    a.add_argument("--hw-config")
    a.add_argument("--hw", action="append", default=[], help="a backend setting, KEY=VALUE")
    for opt in ("--port", "--can-interface", "--channel"):  # the same as --hw port=..., as `subsume adapter` has
        a.add_argument(opt)
    common(a)
    rec = sub.add_parser("record")
    rec.add_argument("--out", "-o", required=True)
    rec.add_argument("--world", "-w")
    rec.add_argument("--seed", type=int)
    common(rec)
    r = sub.add_parser("router")
    r.add_argument("--listen", "-l", action="append", default=[])
    r.add_argument("--connect", "-e", action="append", default=[])
    r.add_argument("--zenoh-config", default=os.environ.get(busconfig.ENV_CONFIG))
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.cmd == "router":
            return run_router(args.listen, args.zenoh_config, args.connect)
        c = Common(args.system, args.robot, args.clock, args.zenoh_config, args.mode, args.connect, args.listen)
        if args.cmd == "node":
            return run_node(c, args.module, args.param)
        if args.cmd == "mediator":
            return run_mediator(c, args.host)
        if args.cmd == "record":
            return run_record(c, args.out, args.world, args.seed)
        opts = AdapterOptions(
            args.backend,
            args.world,
            args.seed,
            args.speed,
            args.duration,
            args.watchdog,
            args.track,
            args.noise,
            args.hw_config,
            hw_settings(args.hw, port=args.port, can_interface=args.can_interface, channel=args.channel),
        )
        return run_adapter(c, opts)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except (BusError, SubsumeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
