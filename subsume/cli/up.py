"""``subsume up`` and ``subsume sim run``: start a control system, each module its own process.

Start order, each step awaited on liveliness (never a sleep): the embedded router, the mediator of
each host, every module, and last the hardware adapter — so the robot only moves once the whole
system that drives it is listening. Stop order is the reverse: the modules first (the adapter's
watchdog then stops the motors), the adapter (which commands zero velocity as it closes), the
mediators, the router.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import typer

from .. import deployment, realtime, wiring
from ..bus import config as busconfig
from ..bus import keys
from ..bus.config import BusSettings
from ..bus.runner import JOURNAL_ENV
from ..errors import BusError, ConfigError
from ..launch import Launcher, Supervisor, wait_alive
from ..signals import stop_event_on_signals
from .common import (
    CanInterface,
    Channel,
    Connect,
    DevicePort,
    HwConfig,
    HwSetting,
    Listen,
    Mode,
    Realtime,
    RecordOpt,
    Robot,
    ZenohConfig,
    errors,
    hw_args,
    settings,
)

STOP_GRACE = 3.0  # [s] from SIGTERM to SIGKILL for a module, the adapter, a mediator, the router
RECORDER_GRACE = 10.0  # [s] the recorder's: it closes the file (its summary and index) as it stops


def _port_free(port: int, host: str = "127.0.0.1") -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_listening(at: tuple[str, int], timeout: float, launcher: Launcher) -> None:
    host, port = at
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if launcher.exited():
            raise BusError(f"the router exited at start (see its log); is port {port} on {host} free?")
        try:
            with socket.create_connection((host, port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.02)  # polling a TCP port: there is no event to await here
    raise BusError(f"the router did not listen on {host}:{port} within {timeout:.0f} s")


def _local_endpoint(client_config: str | None, manifest: str, host: str) -> tuple[str, int]:
    """Where a host's processes reach its own router: the first endpoint their config connects to."""
    eps = busconfig.connect_endpoints(client_config) if client_config else []
    try:
        return busconfig.endpoint_address(eps[0])
    except (IndexError, ValueError):
        raise ConfigError(
            f"the processes' config {client_config!r} does not say where they reach the host's router "
            "(connect.endpoints, as `subsume deploy secure` writes it)",
            file=manifest,
            entry=f"hosts.{host}.zenoh_config",
        ) from None


@dataclass
class Options:
    system: str
    robot: str = "robot"
    hosts: list[str] = field(default_factory=list)  # empty: all
    router: bool | None = None  # None: start one when no bus was configured
    port: int = busconfig.DEFAULT_PORT
    backend: str = "sim"
    world: str = "suite"
    seed: int = 0
    speed: float = 1.0
    duration: float | None = None
    track: str | None = None
    clock: str = "auto"
    noise: bool = True
    log_dir: str | None = None
    attach: bool = False
    hw_config: str | None = None
    hw_args: list[str] = field(default_factory=list)  # --hw KEY=VALUE for the adapter
    realtime: bool = True  # False: every process at normal priority (subsume.realtime)
    deployment: str | None = None  # a manifest (subsume.deployment): then hosts names its one host
    record: str | None = None  # an MCAP file: a recorder process keeps the whole run, from before the modules start
    record_config: str | None = None  # the Zenoh config the recorder joins with (secure: the observer's)


class Stack:
    """A running system: the launcher, its bus client, and what it started."""

    def __init__(self, opts: Options, bus_settings: BusSettings) -> None:
        self.opts = opts
        dep = deployment.load(opts.deployment) if opts.deployment else None
        if dep is not None and len(opts.hosts) != 1:
            raise ConfigError(
                f"with --deployment, say which of its hosts this machine is: --host {' | --host '.join(dep.hosts)}",
                entry="--host",
            )
        for h in opts.hosts:
            deployment.host_or_error(dep, h)
        self.deployment = dep
        self.system = wiring.load(opts.system, opts.robot, opts.deployment)
        self.file = self.system.files[-1]
        self.settings = bus_settings
        hosts = opts.hosts or self.system.hosts()
        self.router_listen = [f"tcp/127.0.0.1:{opts.port}"]
        self.router_connect: list[str] = []
        self.router_args: list[str] = []  # a router from its own config file
        self.router_at = ("127.0.0.1", opts.port)  # where it is awaited
        configured = bool(bus_settings.config_file or bus_settings.connect or bus_settings.mode)
        if dep is not None and not configured:
            me = dep.hosts[hosts[0]]
            if me.router_config:  # a secure router of its own; its processes its clients
                if opts.record and not opts.record_config:
                    raise ConfigError(
                        "in a secure deployment a host's processes hear only what they read; the recorder "
                        "hears every key as the observer: pass --record-config with the observer's config "
                        "(`subsume deploy secure` writes observer.json5)",
                        entry="--record-config",
                    )
                self.router_args = ["--zenoh-config", me.router_config]
                self.settings = dep.settings(me.name)
                self.router_at = _local_endpoint(self.settings.config_file, dep.file, me.name)
            elif me.router:  # this host's router links to the other hosts'; its processes are peers on it
                self.router_listen += me.listen
                self.router_connect = me.connect
            else:
                self.settings = dep.settings(me.name)
            if me.router and opts.router is None:
                opts.router = True
        self.modules = [m for m, spec in self.system.modules.items() if m != wiring.ROBOT and spec.host in hosts]
        # a mediator on every host that runs modules, even with nothing to mediate yet: a layer attached
        # later may suppress a wire into one of them
        self.mediator_hosts = [h for h in hosts if any(s.host == h for s in self.system.modules.values())]
        self.run_adapter = self.system.modules[wiring.ROBOT].host in hosts
        start_router = opts.router
        if start_router is None:
            start_router = not (self.settings.config_file or self.settings.connect or opts.attach)
        self.start_router = start_router
        if opts.attach and not (self.settings.config_file or self.settings.connect):
            self.settings.connect = [f"tcp/127.0.0.1:{opts.port}"]  # the bus of the `subsume up` below
        if start_router:
            host, port = self.router_at
            if not _port_free(port, host):
                if self.router_args:  # a secure router: its file says where
                    why, file, entry = "", dep.file if dep else None, f"hosts.{hosts[0]}.router_config"
                else:
                    why = ": pass --router-port, or --no-router to join the bus that is already there"
                    file, entry = None, "--router-port"
                raise ConfigError(
                    f"port {port} on {host} is taken (another `subsume up`?){why}", file=file, entry=entry
                )
            if not self.router_args:
                self.settings.connect = [f"tcp/127.0.0.1:{port}"]
        env = {"SUBSUME_CLOCK": opts.clock}
        if dep is not None:
            env[deployment.ENV] = str(Path(dep.file).resolve())
            env[deployment.ENV_HOST] = hosts[0]
            env[busconfig.ENV_SYSTEM] = str(Path(self.file).resolve())
        if not opts.realtime:
            env[realtime.ENV] = "off"
        if opts.record:
            env[JOURNAL_ENV] = "1"  # each module journals its steps: replay --into is exact
        realtime.wanted({**os.environ, **env})  # a bad SUBSUME_REALTIME fails here, not in every process
        self.launcher = Launcher(self.settings, opts.robot, log_dir=opts.log_dir, env=env)
        self.bus: Any = None
        self.stopping = threading.Event()
        self.beats: dict[str, float] = {}  # process -> monotonic time of its last heartbeat

    def _on_beat(self, key: str, _payload: bytes) -> None:
        self.beats[keys.last_chunk(key)] = time.monotonic()

    def common(self) -> list[str]:
        return ["--system", self.file, "--robot", self.opts.robot]

    def start(self, echo: bool = True) -> None:
        from ..bus.session import Bus

        t0 = time.monotonic()
        L = self.launcher
        if self.start_router:
            args = [a for e in self.router_listen for a in ("--listen", e)]
            args += [a for e in self.router_connect for a in ("--connect", e)]
            L.spawn("router", ["router", *(self.router_args or args)])
            _wait_listening(self.router_at, 10.0, L)
        # a peer like the children, so that it hears their heartbeats over direct links even while the
        # router restarts (a client would go deaf, and the supervisor could not tell hung from unheard)
        self.bus = Bus.open(BusSettings(self.settings.config_file, None, list(self.settings.connect)))
        self.bus.subscribe(keys.status(self.opts.robot), self._on_beat)
        if self.opts.record and not self.opts.attach:
            self._start_recorder(self.opts.record)
        first = [f"mediator@{h}" for h in self.mediator_hosts]
        modules = self.modules
        if self.opts.attach:
            # a layer on a running robot: start only what is not running yet, after telling every
            # process (mediator and sinks) to re-route to the system with the new layer
            from .inspect import snapshot

            alive = {n for n, p in snapshot(self.bus, self.opts.robot, 0.3)[0].items() if p.alive}
            first = [m for m in first if m not in alive]
            modules = [m for m in modules if m not in alive]
            self.modules = modules
            announce_system(self.bus, self.opts.robot, self.file)
        for m in first:
            L.spawn(m, ["mediator", *self.common(), "--host", m.split("@", 1)[1]])
        for m in modules:
            L.spawn(m, ["node", m, *self.common()])
        want = first + modules
        self._await(want, 30.0)
        if self.run_adapter and not self.opts.attach:
            args = [
                "adapter",
                *self.common(),
                "--backend",
                self.opts.backend,
                "--world",
                self.opts.world,
                "--seed",
                str(self.opts.seed),
                "--speed",
                str(self.opts.speed),
            ]
            if not self.opts.noise:
                args.append("--no-noise")
            if self.opts.hw_config:
                args += ["--hw-config", self.opts.hw_config]
            args += self.opts.hw_args
            if self.opts.duration is not None:
                args += ["--duration", str(self.opts.duration)]
            if self.opts.track:
                args += ["--track", self.opts.track]
            L.spawn("robot", args)
            self._await(["robot"], 30.0)
        if echo:
            n = len(want) + int(self.run_adapter)
            typer.echo(f"{self.system.name}: {n} processes alive in {time.monotonic() - t0:.2f} s", err=True)

    def _start_recorder(self, out: str, timeout: float = 15.0) -> None:
        """The recorder first, subscribed before anything else starts: its file holds every message of
        the run, so that ``replay --into`` starts each module where the run did. It is not restarted
        (a new one would start the file again)."""
        from .. import record

        child = self.launcher.spawn(
            "recorder",
            [
                "record",
                "--out",
                out,
                *self.common(),
                "--world",
                self.opts.world,
                "--seed",
                str(self.opts.seed),
                *(["--zenoh-config", self.opts.record_config] if self.opts.record_config else self._recorder_mode()),
            ],
        )
        deadline = time.monotonic() + timeout
        while not any(ln.startswith(record.READY) for ln in child.tail):
            if child.proc.poll() is not None or time.monotonic() > deadline:
                self.stop()
                raise BusError(f"the recorder did not start:\n{child.last_words()}")
            time.sleep(0.02)  # its output is read by the launcher's thread: no event to await
        typer.echo(f"recording the run into {out}", err=True)

    def _recorder_mode(self) -> list[str]:
        """On the embedded bus the recorder is a client of the router: every publisher learns of its
        subscription from the router as it connects, before its first message (a peer's is spread
        by gossip, and a process's first messages could miss it)."""
        return ["--mode", "client"] if self.start_router and not self.settings.config_file else []

    def supervisor(self, override: str | None, log: Callable[[str], None]) -> Supervisor:
        """Modules restart per their system file (or ``override``); infrastructure on failure."""
        policies = {m: override or self.system.modules[m].restart for m in self.modules}
        policies.update({n: "on-failure" for n in self.launcher.children if n.startswith("mediator@")})
        policies.update({"robot": "on-failure", "router": "on-failure"})
        return Supervisor(self.launcher, policies, log=log, last_beat=self.beats.get)

    def _await(self, names: list[str], timeout: float) -> None:
        seen = wait_alive(self.bus, self.opts.robot, names, timeout, stop=lambda: bool(self.launcher.exited()))
        missing = [n for n in names if n not in seen]
        dead = self.launcher.exited()
        if dead or missing:
            self.stop()
            what = ", ".join(f"{n} (exit {rc})" for n, rc in dead) or ", ".join(missing)
            hint = f" (logs in {self.opts.log_dir})" if self.opts.log_dir else " (rerun with --logs DIR for all of it)"
            said = [self.launcher.children[n].last_words() for n, _ in dead if n in self.launcher.children]
            why = "".join(f"\n{w}" for w in said if w)
            raise BusError(f"did not come up: {what}{hint}{why}")

    def stop(self) -> dict[str, int | None]:
        self.stopping.set()
        L = self.launcher
        codes: dict[str, int | None] = {}
        # modules first, then the adapter (zero velocity as it closes), mediators, the recorder (it keeps
        # everyone's last words), the router last
        mods = [n for n in L.children if n not in ("robot", "router", "recorder") and not n.startswith("mediator@")]
        mediators = [n for n in L.children if n.startswith("mediator@")]
        for group in (mods, ["robot"], mediators, ["recorder"], ["router"]):
            grace = RECORDER_GRACE if group == ["recorder"] else STOP_GRACE
            stopped = L.stop_many(group, grace)
            for name in [n for n, rc in stopped.items() if rc == -signal.SIGKILL]:
                typer.echo(f"{name} did not stop within {grace:g} s of SIGTERM: killed", err=True)
            codes.update(stopped)
        if self.bus is not None:
            self.bus.close()
            self.bus = None
        return codes


def announce_system(bus: object, robot: str, system_file: str) -> None:
    """Tell every process on the bus to re-route to ``system_file`` (none listening: none to tell)."""
    from ..bus.messages import Header, Rewire, encode
    from .inspect import LISTENING_WAIT

    if bus.wait_subscribed(keys.system(robot), LISTENING_WAIT):  # type: ignore[attr-defined]
        bus.put(keys.system(robot), encode(Rewire(system_file), Header("cli", 0, time.time())))  # type: ignore[attr-defined]


def _progress(bus: object, robot: str, duration: float, stop: threading.Event) -> None:
    """A progress bar on stderr, driven by the simulator's clock."""
    from ..bus.clock import BusClock

    clock = BusClock("sim")
    bus.subscribe(keys.clock(robot), clock.on_payload)  # type: ignore[attr-defined]
    t0 = time.monotonic()
    tty = sys.stderr.isatty()
    last = -1
    while not stop.wait(0.5 if tty else 5.0):
        t = clock.now() if clock.simulated else 0.0
        frac = min(1.0, t / duration) if duration else 0.0
        pct = int(frac * 100)
        if tty:
            bar = "#" * int(frac * 30)
            sys.stderr.write(
                f"\r  sim {t:7.1f}/{duration:.0f} s [{bar:<30}] {pct:3d}%  wall {time.monotonic() - t0:5.1f} s"
            )
            sys.stderr.flush()
        elif pct // 10 != last:
            last = pct // 10
            sys.stderr.write(f"  sim {t:7.1f}/{duration:.0f} s ({pct}%), wall {time.monotonic() - t0:.1f} s\n")
    if tty:
        sys.stderr.write("\n")


def run_sim(
    opts: Options, bus_settings: BusSettings, report: str | None, plot: str | None, progress: bool = True
) -> dict[str, object]:
    """Start everything, run for ``opts.duration`` sim seconds, stop everything, score the run."""
    from ..sim import plot as simplot
    from ..sim import score
    from ..sim.simulator import load_world

    w = load_world(opts.world)  # fail on a bad world before starting anything
    tmpdir = None
    if not opts.track:
        tmpdir = tempfile.mkdtemp(prefix="subsume-")
        opts.track = os.path.join(tmpdir, "track.json")
    opts.clock = "sim"
    stack = Stack(opts, bus_settings)
    stop = threading.Event()
    signals = stop_event_on_signals(stop)
    alive_at_end: list[str] = []
    try:
        stack.start()
        pt = None
        if progress and opts.duration:
            pt = threading.Thread(target=_progress, args=(stack.bus, opts.robot, opts.duration, stop), daemon=True)
            pt.start()
        while not stop.is_set():
            robot = stack.launcher.children.get("robot")
            if robot is None or robot.proc.poll() is not None:
                break
            stop.wait(0.2)
        alive_at_end = sorted(
            n for n, c in stack.launcher.children.items() if c.proc.poll() is None and n not in ("router", "recorder")
        )
        stop.set()
        if pt is not None:
            pt.join(2.0)
    finally:
        codes = stack.stop()
        signals.restore()
    track_path = Path(opts.track)
    if not track_path.is_file():
        raise BusError("the simulation left no track (the adapter failed; rerun with --logs DIR)")
    track = json.loads(track_path.read_text())
    if tmpdir is not None:
        shutil.rmtree(tmpdir, ignore_errors=True)
    rep = score.score(w, track)
    rep["system"] = stack.system.name
    rep["seed"] = opts.seed
    rep["modules_alive_at_end"] = alive_at_end
    rep["exit_codes"] = codes
    if report:
        Path(report).write_text(json.dumps(rep, indent=2))
    if plot:
        title = f"{stack.system.name} in {w.name}, seed {opts.seed}, {rep['sim_time_s']:.0f} s"
        simplot.save(plot, [(w, track, title)])
        if simplot.save_hits(hits := simplot.hits_path(plot), [(w, track)]):
            rep["hits_plot"] = hits
    return rep


SystemArg = Annotated[str, typer.Argument(help="System name (see `subsume systems`) or wiring file.")]
Host = Annotated[
    list[str] | None,
    typer.Option("--host", help="Start only this host's share of the system (with --deployment: one)."),
]
DeploymentOpt = Annotated[
    str | None,
    typer.Option(
        "--deployment",
        "-D",
        help="A deployment manifest (deploy/*.toml): which hosts run which layers; see `subsume deploy plan`.",
    ),
]
RouterOpt = Annotated[
    bool | None,
    typer.Option("--router/--no-router", help="Start the embedded router (default: unless a bus is configured)."),
]
Port = Annotated[int, typer.Option("--router-port", help="Port of the embedded router on 127.0.0.1.")]
Logs = Annotated[str | None, typer.Option("--logs", help="Write each process's log to DIR/<name>.log.")]


@errors
def up(
    system: SystemArg = "explore",
    world: Annotated[str, typer.Option("--world", "-w", help="World of the sim backend.")] = "suite",
    backend: Annotated[str, typer.Option("--backend", "-b", help="Hardware backend: sim, create2, odrive.")] = "sim",
    port_: DevicePort = None,
    can_interface: CanInterface = None,
    channel: Channel = None,
    hw_config: HwConfig = None,
    hw: HwSetting = None,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    speed: Annotated[float, typer.Option("--speed", help="Sim seconds per wall second.")] = 1.0,
    host: Host = None,
    deployment_: DeploymentOpt = None,
    router: RouterOpt = None,
    port: Port = busconfig.DEFAULT_PORT,
    logs: Logs = None,
    attach: Annotated[
        bool, typer.Option("--attach", help="Add this layer to a robot already running: start only its modules.")
    ] = False,
    restart: Annotated[
        str | None,
        typer.Option(
            "--restart", help="Restart policy for every module: never, on-failure, always (default: the system file's)."
        ),
    ] = None,
    realtime_: Realtime = True,
    record: RecordOpt = None,
    record_config: Annotated[
        str | None,
        typer.Option(
            "--record-config",
            help="The Zenoh config the recorder joins with (secure: the observer's, which hears every key).",
        ),
    ] = None,
    robot: Robot = "robot",
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """Start a control system — router, mediator, every module, the adapter — until Ctrl-C.

    With --attach, SYSTEM is a layer file to add to the robot running below it, live: its modules
    start, the wires it suppresses are re-routed through the mediator, and on Ctrl-C it is taken
    down again and control reverts to the layers below.
    """
    from .inspect import render_ps, render_wires, snapshot

    if restart is not None and restart not in wiring.RESTART_POLICIES:
        raise typer.BadParameter(f"expected one of {', '.join(wiring.RESTART_POLICIES)}", param_hint="--restart")
    opts = Options(system, robot, host or [], router, port, backend, world, seed, speed, log_dir=logs, attach=attach)
    opts.hw_config, opts.hw_args = hw_config, hw_args(port_, can_interface, channel, hw)
    opts.realtime = realtime_
    opts.deployment = deployment_
    opts.record, opts.record_config = record, record_config
    below = wiring.below_file(system) if attach else None
    stack = Stack(opts, settings(zenoh_config, mode, connect, listen))
    stop = threading.Event()
    stop_event_on_signals(stop)
    sup = None
    try:
        stack.start()
        typer.echo("Ctrl-C stops everything; `subsume ps`, `subsume kill MODULE` from another terminal.", err=True)
        sup = stack.supervisor(restart, lambda m: typer.echo(m, err=True))
        while not stop.wait(0.1):
            sup.poll()
            if sup.all_done():
                typer.echo("every process it started has exited", err=True)
                break
            if sys.stderr.isatty() and stack.bus is not None:
                procs, ws = snapshot(stack.bus, robot, 0.3)
                sys.stderr.write("\x1b[2J\x1b[H" + render_ps(procs) + "\n\n" + render_wires(ws) + "\n")
    finally:
        if below is not None and stack.bus is not None:
            bus = stack.bus
            stack.bus = None  # keep the session until the layer's modules are gone
            stack.stop()
            announce_system(bus, robot, below)  # the layers below get their wires back
            bus.close()
        else:
            stack.stop()
    failed = sorted(sup.failed) if sup is not None else []
    if failed:
        typer.echo(f"failed: {', '.join(failed)}", err=True)
        raise typer.Exit(1)


@errors
def down(
    layer: Annotated[str, typer.Argument(help="The layer (name or file) to take off the running robot.")],
    port: Port = busconfig.DEFAULT_PORT,
    robot: Robot = "robot",
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """Take a layer off a running robot: stop its modules, then give the layers below their wires back."""
    from .inspect import _client, request_stop

    below = wiring.below_file(layer)
    mods = wiring.layer_modules(layer)
    bus = _client(zenoh_config, mode, connect, listen, port)
    try:
        gone = threading.Event()
        left = set(mods)

        def on(key: str, alive: bool) -> None:
            if not alive:
                left.discard(keys.last_chunk(key))
                if not left:
                    gone.set()

        bus.watch_alive(keys.alive(robot), on, history=False)
        alive = {keys.last_chunk(k) for k in bus.alive(keys.alive(robot))}
        left &= alive
        for m in sorted(left):
            try:
                request_stop(bus, robot, m)
            except BusError:  # it went on its own meanwhile
                left.discard(m)
        if left and not gone.wait(10.0):
            typer.echo(f"still alive after 10 s: {', '.join(sorted(left))}", err=True)
        announce_system(bus, robot, below)
        typer.echo(f"took down {layer}: stopped {', '.join(sorted(set(mods) & alive)) or 'nothing running'}")
    finally:
        bus.close()
