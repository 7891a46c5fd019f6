"""Looking at a running robot: ``ps``, ``wires``, ``echo``, and fault injection with ``kill``,
``pause`` and ``resume``."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Annotated, Any

import typer

from ..bus import keys
from ..bus.messages import Message, Status, Wires, decode
from ..bus.process import STALE_AFTER
from ..errors import BusError, ConfigError, MessageError
from .common import Connect, Listen, Mode, Robot, ZenohConfig, errors, settings


def _client(  # type: ignore[no-untyped-def]
    zenoh_config: str | None,
    mode: str | None,
    connect: list[str] | None,
    listen: list[str] | None,
    port: int | None = None,
):
    """A session for a command-line tool; ``port``: the embedded router to find when no bus is configured."""
    from ..bus.session import Bus

    s = settings(zenoh_config, mode, connect, listen)
    if port is not None and not (s.config_file or s.connect):
        s.connect = [f"tcp/127.0.0.1:{port}"]
    if s.mode is None and not s.config_file:
        s.mode = "client"  # a tool joins the bus without becoming part of the mesh
    return Bus.open(s)


@contextlib.contextmanager
def _until_stopped(
    zenoh_config: str | None, mode: str | None, connect: list[str] | None, listen: list[str] | None
) -> Iterator[tuple[Any, threading.Event]]:
    """A bus session for a tool that runs until Ctrl-C (or SIGTERM), and the event that says so."""
    from ..signals import stop_event_on_signals

    bus = _client(zenoh_config, mode, connect, listen)
    stop = threading.Event()
    restore = stop_event_on_signals(stop)
    try:
        yield bus, stop
    finally:
        restore.restore()
        bus.close()


@dataclass
class ProcInfo:
    name: str
    alive: bool
    status: Status | None
    seen: float  # monotonic time of the last heartbeat

    @property
    def stale(self) -> bool:
        return self.status is None or time.monotonic() - self.seen > STALE_AFTER


def snapshot(bus: object, robot: str, listen_for: float = 0.5) -> tuple[dict[str, ProcInfo], list[Wires]]:
    """Who is alive (liveliness) and what they last said (heartbeats) within ``listen_for`` seconds."""
    beats: dict[str, tuple[Status, float]] = {}
    wires: dict[str, Wires] = {}
    lock = threading.Lock()

    def on_status(key: str, payload: bytes) -> None:
        try:
            _, msg = decode(payload)
        except MessageError:
            return
        with lock:
            if isinstance(msg, Status):
                beats[keys.last_chunk(key)] = (msg, time.monotonic())
            elif isinstance(msg, Wires):
                wires[msg.host] = msg

    alive: set[str] = set()

    def on_alive(key: str, up: bool) -> None:
        if up:  # seen alive within the window counts (a frozen process's lease may run out meanwhile)
            with lock:
                alive.add(keys.last_chunk(key))

    # a liveliness subscriber with history hears the live tokens at once, from this side of any cut
    # link, where a liveliness query would wait out its timeout for a far router that is gone
    subs = [
        bus.subscribe(keys.status(robot), on_status),  # type: ignore[attr-defined]
        bus.watch_alive(keys.alive(robot), on_alive, history=True),  # type: ignore[attr-defined]
    ]
    time.sleep(listen_for)  # a window of heartbeats (every 0.2 s) to listen to: this is a sample, not a sync
    for sub in subs:
        bus.unsubscribe(sub)  # type: ignore[attr-defined]
    with lock:
        names = alive | set(beats)
        procs = {
            n: ProcInfo(n, n in alive, beats[n][0] if n in beats else None, beats[n][1] if n in beats else 0.0)
            for n in names
        }
        return procs, list(wires.values())


def _fmt_age(started: float) -> str:
    s = max(0, int(time.time() - started))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def expected(procs: dict[str, ProcInfo], robot: str) -> dict[str, str]:
    """Process -> host of every process a deployment should have, from the system and manifest its
    heard processes name in their heartbeats (none without a deployment, or if those files are not here)."""
    from .. import deployment, wiring

    said = {p.status.deployment for p in procs.values() if p.status is not None and p.status.deployment}
    for item in sorted(said):
        system, _, manifest = item.partition(" ")
        try:
            dep = deployment.load(manifest)
            s = dep.apply(wiring.load(system, robot), strict=False)
        except (ConfigError, OSError):
            continue  # another checkout, or files moved: list only what is heard
        out = {m: spec.host for m, spec in s.modules.items()}
        for h in {spec.host for spec in s.modules.values()}:
            out[f"mediator@{h}"] = h
        return out
    return {}


def render_ps(procs: dict[str, ProcInfo], should: dict[str, str] | None = None) -> str:
    """One row per process heard, and one per process the deployment should have but nobody heard:
    ``unreachable`` when nothing of its host is heard (a cut link), ``gone`` when its host is."""
    lines = [
        f"{'MODULE':<18} {'NODE':<10} {'HOST':<10} {'MACHINE':<12} {'PID':>7} {'PRIO':>5} {'UPTIME':>8} "
        f"{'IN':>7} {'OUT':>7} {'DROPS':>6}  STATE"
    ]
    should = should or {}
    heard_hosts = {p.status.host for p in procs.values() if p.status is not None and not p.stale}
    for name in sorted(set(procs) | set(should)):
        p = procs.get(name)
        st = p.status if p is not None else None
        if st is None:
            host = should.get(name, "?")
            if name in should and host not in heard_hosts:  # its token may outlive a cut by a lease
                state = f"unreachable (nothing on host {host} is heard)"
            elif p is not None and p.alive:
                state = "STALE (alive, no heartbeat)"  # frozen (SIGSTOP) or its loop is stuck
            else:
                state = "gone"
            lines.append(f"{name:<18} {'?':<10} {host[:10]:<10} {'?':<12} {'?':>7} {'?':>5} {'?':>8} {'':>22}  {state}")
            continue
        c = st.counters
        state = st.state
        if not p.alive:  # type: ignore[union-attr]
            state = "gone"
        elif p.stale:  # type: ignore[union-attr]
            state = f"STALE ({state})"
        lines.append(
            f"{name:<18} {st.node:<10} {st.host[:10]:<10} {st.machine[:12]:<12} {st.pid:>7} {st.sched or '-':>5} "
            f"{_fmt_age(st.started):>8} {int(c.get('in', 0)):>7} {int(c.get('out', 0)):>7} "
            f"{int(c.get('drops', 0)):>6}  {state}"
        )
    return "\n".join(lines)


def render_counters(name: str, p: ProcInfo | None) -> str:
    """All of one process's counters (a motor base's link faults, drops, battery ...), one per line."""
    if p is None or p.status is None:
        return f"{name}: no heartbeat heard"
    c = p.status.counters
    rows = [f"{name}  ({p.status.state})"]
    rows += [f"  {k:<20} {v:g}" for k, v in sorted(c.items())]
    return "\n".join(rows)


def render_wires(wires: list[Wires]) -> str:
    lines = [
        f"{'WIRE (SINK)':<22} {'HOST':<8} {'IN CONTROL':<20} {'LEFT':>6} "
        f"{'PASSED':>8} {'SUPPR':>7} {'INHIB':>7} {'DROPS':>6}"
    ]
    for w in sorted(wires, key=lambda w: w.host):
        for row in w.rows:
            sink, who, left, passed, sup, inh, drops = row
            lines.append(
                f"{sink!s:<22} {w.host:<8} {who or '-'!s:<20} {float(left):>6.2f} "
                f"{int(passed):>8} {int(sup):>7} {int(inh):>7} {int(drops):>6}"
            )
    return "\n".join(lines)


@errors
def ps(
    robot: Robot = "robot",
    watch: Annotated[bool, typer.Option("--watch", "-w", help="Refresh every second until Ctrl-C.")] = False,
    counters: Annotated[
        list[str] | None,
        typer.Option("--counters", "-c", help="Every counter of this process (repeatable), e.g. -c robot."),
    ] = None,
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """List the modules alive on the bus: host, pid, priority, uptime, messages in/out, drops, state; stale ones too."""
    bus = _client(zenoh_config, mode, connect, listen)
    try:
        while True:
            procs, wires = snapshot(bus, robot)
            out = render_ps(procs, expected(procs, robot))
            for name in counters or []:
                out += "\n\n" + render_counters(name, procs.get(name))
            if wires:
                out += "\n\n" + render_wires(wires)
            if watch:
                typer.echo("\x1b[2J\x1b[H" + out)
            else:
                typer.echo(out if procs else f"no subsume processes on robot {robot!r}")
                return
    except KeyboardInterrupt:
        pass
    finally:
        bus.close()


@errors
def wires(
    robot: Robot = "robot",
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """Per mediated wire: who is in control, how long their hold lasts, passed/suppressed/inhibited counts."""
    bus = _client(zenoh_config, mode, connect, listen)
    try:
        _, ws = snapshot(bus, robot)
        typer.echo(render_wires(ws) if ws else "no mediator is running")
    finally:
        bus.close()


def _echo_key(target: str, robot: str, system: str | None) -> str:
    if "/" in target:
        return target
    if target.count(".") != 1:
        raise ConfigError(f"{target!r}: give MODULE.PORT (an output, or an input with --system) or a key", entry=target)
    mod, port = target.split(".")
    if system:
        from .. import wiring

        sysm = wiring.load(system, robot)
        key = sysm.route(target)
        if key:
            return key
    return keys.out(robot, mod, port)


def _show(msg: Message) -> str:
    return ", ".join(f"{f}={_short(getattr(msg, f))}" for f in msg._fields)


def _short(v: object) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, tuple):
        return "[" + " ".join(_short(x) for x in v) + "]"
    return str(v)


@errors
def echo(
    target: Annotated[
        str, typer.Argument(help="MODULE.PORT (with --system, an input shows what the sink gets) or a key.")
    ],
    system: Annotated[
        str | None, typer.Option("--system", "-s", help="Resolve inputs through this system's wiring.")
    ] = None,
    count: Annotated[int, typer.Option("--count", "-n", help="Stop after this many messages (0: forever).")] = 0,
    robot: Robot = "robot",
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """Print the messages on a wire, decoded, with the module that sent each (who won it)."""
    key = _echo_key(target, robot, system)
    bus = _client(zenoh_config, mode, connect, listen)
    done = threading.Event()
    n = [0]

    def on_msg(k: str, payload: bytes) -> None:
        try:
            h, msg = decode(payload)
            line = f"{h.stamp:12.3f} {h.src:<12} #{h.seq:<6} {msg.kind}: {_show(msg)}"
        except MessageError as err:
            line = f"{'':12} {'?':<12} {'':7} MALFORMED ({err})"
        typer.echo(line if "*" not in key else f"{k}  {line}")
        n[0] += 1
        if count and n[0] >= count:
            done.set()

    bus.subscribe(key, on_msg)
    typer.echo(f"# {key}", err=True)
    try:
        while not done.wait(0.2):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        bus.close()


SIGNALS = {
    "TERM": signal.SIGTERM,
    "KILL": signal.SIGKILL,
    "INT": signal.SIGINT,
    "STOP": signal.SIGSTOP,
    "CONT": signal.SIGCONT,
}


def process_name(argv: list[str]) -> tuple[str, str] | None:
    """(robot, process name) of a ``python -m subsume[.procs] ...`` command line, or None."""
    at = next((i for i, a in enumerate(argv) if a in ("subsume", "subsume.procs") or a.endswith("/subsume")), None)
    if at is None:
        return None
    rest = argv[at + 1 :]
    if not rest:
        return None
    robot = rest[rest.index("--robot") + 1] if "--robot" in rest[:-1] else "robot"
    cmd = rest[0]
    if cmd == "node" and len(rest) > 1:
        return robot, rest[1]
    if cmd == "mediator":
        host = rest[rest.index("--host") + 1] if "--host" in rest[:-1] else "robot"
        return robot, f"mediator@{host}"
    if cmd == "adapter":
        return robot, "robot"
    if cmd == "router":  # serves every robot on its bus
        return robot, "router"
    return None


def find_local(robot: str, module: str) -> list[int]:
    """PIDs of local subsume processes running ``module`` for ``robot`` (found even when frozen)."""
    pids = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/cmdline", "rb") as f:
                argv = [a.decode(errors="replace") for a in f.read().split(b"\0") if a]
        except OSError:
            continue
        if process_name(argv) == (robot, module):
            pids.append(int(d))
    return pids


def _signal_local(robot: str, module: str, sig: signal.Signals) -> int:
    pids = find_local(robot, module)
    if not pids:
        raise ConfigError(
            f"no local process runs {module!r} for robot {robot!r} (`subsume ps` shows where it runs)",
            entry=module,
        )
    for pid in pids:
        os.kill(pid, sig)
    return pids[0]


#: How long a tool waits to learn that the process it addresses listens (a fresh session needs a moment).
LISTENING_WAIT = 3.0


def send_control(bus: object, robot: str, module: str, cmd: str) -> None:
    """A control message (kill, reset) to a module, wherever it runs: its own process honours it.
    Sent once the module is known to listen, so that "asked it" is never said of a message nobody heard."""
    from ..bus.messages import Header, Signal, encode

    key = keys.control(robot, module, cmd)
    if not bus.wait_subscribed(key, LISTENING_WAIT):  # type: ignore[attr-defined]
        raise BusError(f"no process {module!r} of robot {robot!r} listens on the bus; `subsume ps` lists those running")
    bus.put(key, encode(Signal(0.0), Header("cli", 0, time.time())))  # type: ignore[attr-defined]


def request_stop(bus: object, robot: str, module: str) -> None:
    """Ask a module to stop, wherever it runs."""
    send_control(bus, robot, module, "kill")


@errors
def kill(
    module: Annotated[str, typer.Argument(help="The module (process) to stop.")],
    sig: Annotated[
        str | None,
        typer.Option("--signal", help="Send a signal to the local process instead: KILL, TERM, INT, STOP, CONT."),
    ] = None,
    robot: Robot = "robot",
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """Stop a module wherever it runs (a control message it honours), or signal it with --signal."""

    if sig is not None and sig.upper().removeprefix("SIG") not in SIGNALS:
        raise ConfigError(f"--signal {sig!r}: expected one of {', '.join(SIGNALS)}", entry="--signal")
    bus = _client(zenoh_config, mode, connect, listen)
    try:
        if sig is None:
            request_stop(bus, robot, module)
            typer.echo(f"asked {module} to stop")
        else:
            s = SIGNALS[sig.upper().removeprefix("SIG")]
            pid = _signal_local(robot, module, s)
            typer.echo(f"sent SIG{s.name.removeprefix('SIG')} to {module} (pid {pid})")
    finally:
        bus.close()


@errors
def pause(
    module: Annotated[str, typer.Argument(help="The module to freeze (SIGSTOP): a hung process, not a dead one.")],
    robot: Robot = "robot",
) -> None:
    """Freeze a local module process (SIGSTOP)."""
    pid = _signal_local(robot, module, signal.SIGSTOP)
    typer.echo(f"paused {module} (pid {pid})")


@errors
def resume(
    module: Annotated[str, typer.Argument(help="The module to thaw (SIGCONT).")],
    robot: Robot = "robot",
) -> None:
    """Thaw a paused local module process (SIGCONT)."""
    pid = _signal_local(robot, module, signal.SIGCONT)
    typer.echo(f"resumed {module} (pid {pid})")


@errors
def reset(
    module: Annotated[str, typer.Argument(help="The module to reset; `robot` re-arms a motor base after a fault.")],
    robot: Robot = "robot",
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """Pulse a module's reset input: back to its initial state (the paper's reset)."""
    bus = _client(zenoh_config, mode, connect, listen)
    try:
        send_control(bus, robot, module, "reset")
        typer.echo(f"reset {module}")
    finally:
        bus.close()


@errors
def record(
    out: Annotated[str, typer.Option("--out", "-o", help="The MCAP file to write.")] = "run.mcap",
    keys_: Annotated[
        list[str] | None,
        typer.Option("--keys", help="Key expressions to record (repeatable; default: all of the robot)."),
    ] = None,
    duration: Annotated[float, typer.Option("--duration", "-d", help="Stop after this many seconds (0: Ctrl-C).")] = 0,
    system: Annotated[str | None, typer.Option("--system", "-s", help="Keep this system's wiring in the file.")] = None,
    world: Annotated[str | None, typer.Option("--world", "-w", help="Note the world in the file (for plot).")] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="Note the seed in the file.")] = None,
    robot: Robot = "robot",
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """Record every key of a robot into an MCAP file: the exact payloads, a schema per message kind,
    arrival and bus-clock times. A kill -9 leaves the file readable up to its last chunk."""
    from .. import record as rec

    meta = rec.metadata(robot, system, world=world, seed=seed)
    with _until_stopped(zenoh_config, mode, connect, listen) as (bus, stop):
        rec.run_recorder(bus, out, keys_ or rec.default_patterns(robot), meta, stop, duration)


@errors
def info(recording: Annotated[str, typer.Argument(help="An MCAP recording.")]) -> None:
    """Summarise a recording: duration, channels with their schema and message counts, and whether it
    is whole or was cut short (read up to its last complete chunk)."""
    from .. import record as rec

    _, s = rec.read(recording)
    typer.echo(
        f"{recording}: {s['messages']} messages, {s['duration_s']:.1f} s, {len(s['channels'])} channels"
        + ("" if s["complete"] else " (cut short: read up to its last complete chunk)")
    )
    for topic, c in sorted(s["channels"].items()):
        typer.echo(f"  {topic:<44} {c['schema'] or '-':<10} {c['messages']:>7}")


@errors
def replay(
    recording: Annotated[str, typer.Argument(help="An MCAP recording (subsume record).")],
    into: Annotated[
        str | None,
        typer.Option("--into", help="Run this module alone on the recorded inputs and compare its outputs."),
    ] = None,
    system: Annotated[
        str | None, typer.Option("--system", "-s", help="The wiring (default: the recording's system).")
    ] = None,
    params: Annotated[
        list[str] | None, typer.Option("--param", help="NAME=VALUE for the module under --into (repeatable).")
    ] = None,
    speed: Annotated[float, typer.Option("--speed", help="Bus seconds per wall second, onto the bus.")] = 1.0,
    keys_: Annotated[
        list[str] | None, typer.Option("--keys", help="Replay only keys matching these patterns (repeatable).")
    ] = None,
    exclude: Annotated[
        list[str] | None, typer.Option("--exclude", help="Leave out keys matching these patterns (repeatable).")
    ] = None,
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """Replay a recording onto the bus in bus-clock order at --speed (echo, wires, a plot or a live
    layer can run on it); or, with --into MODULE, run that module alone on its recorded inputs and
    compare its outputs with the recorded ones: exit 0 when every one matches, 1 at the first difference."""
    from .. import record as rec
    from .. import replay as rp
    from .. import wiring
    from ..procs import parse_params

    messages, s = rec.read(recording)
    if not s["complete"]:
        typer.echo(f"{recording}: cut short; replaying it up to its last complete chunk", err=True)
    if into is not None:
        name = system or s["metadata"].get("system")
        if not name:
            raise ConfigError(f"{recording} does not say which system it recorded: give --system", entry="--system")
        sysm = wiring.load(name, s["metadata"].get("robot", "robot"))
        r = rp.into(messages, sysm, into, parse_params(params))
        for port in sorted(r.recorded):
            typer.echo(
                f"  {into}.{port:<12} recorded {r.recorded[port]:>6}  replayed {r.replayed[port]:>6}  "
                f"matching {r.matched[port]:>6}"
            )
        how = "as its journal says" if r.journaled else "by their stamps (no journal in the recording)"
        typer.echo(f"{into}: {r.fed} inputs fed {how}, {r.steps} steps, {r.dropped} undecodable inputs dropped")
        if r.missing:
            typer.echo(f"{into}: {r.missing} journaled inputs are not in the recording (the recorder lost them)")
        if not r.same:
            typer.echo(f"first difference: {r.first}")
            raise typer.Exit(1)
        typer.echo(f"{into} reproduces its recorded outputs exactly")
        return
    chosen = rp.select(messages, keys_ or (), exclude or ())
    with _until_stopped(zenoh_config, mode, connect, listen) as (bus, stop):
        typer.echo(f"replaying {len(chosen)} messages of {recording} at {speed:g}x (Ctrl-C stops)", err=True)
        n = rp.republish(bus, chosen, speed, stop)
        typer.echo(f"replayed {n} messages", err=True)


@errors
def plot(
    recording: Annotated[str, typer.Argument(help="An MCAP recording (subsume record).")],
    out: Annotated[str, typer.Option("--out", "-o", help="The picture to write (PNG, SVG ...).")] = "run.png",
    world: Annotated[
        str | None, typer.Option("--world", "-w", help="Draw the path on this world (default: the recording's).")
    ] = None,
) -> None:
    """Plot a recording: the robot's path in the style of the paper's Figure 9 (ground truth from the
    simulator when recorded, else odometry), and who controlled each mediated wire over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .. import record as rec
    from .. import timeline as tl
    from ..sim import plot as simplot
    from ..sim import world as worlds

    messages, s = rec.read(recording)
    robot = s["metadata"].get("robot", "robot")
    source, track = rec.path_of(messages, robot)
    rows = rec.control_rows(messages, robot)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 5.2), gridspec_kw={"width_ratios": [1, 1.6]})
    name = world or s["metadata"].get("world")
    title = f"{s['metadata'].get('system', '')} path ({source or 'none recorded'})"
    if name:
        simplot.draw(ax, worlds.load(name), track, title)
    else:
        ax.plot(track["x"], track["y"], color="tab:blue", lw=0.9)
        ax.set_aspect("equal")
        ax.set_title(title, fontsize=10)
    if rows:
        t0, t1 = rows[0]["t"], rows[-1]["t"]
        tl.draw_control(bx, tl.control(rows, t0, t1), t1 - t0)
        bx.set_title("who controlled each mediated wire, second by second", fontsize=10)
    else:
        bx.text(0.5, 0.5, "no mediator was recorded", ha="center", va="center")
        bx.axis("off")
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    typer.echo(f"{out}: {len(track['x'])} poses ({source or 'no path'}), {len(rows)} mediator views")


@errors
def view(
    foxglove: Annotated[bool, typer.Option("--foxglove/--no-foxglove", help="A Foxglove WebSocket server.")] = True,
    host: Annotated[str, typer.Option("--host", help="Address the server listens on.")] = "127.0.0.1",
    port: Annotated[int, typer.Option("--port", help="Its port (Foxglove's default).")] = 8765,
    robot: Robot = "robot",
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """Look at a running robot in Foxglove: the sonar ring as a laser scan, its pose and path, who
    controls each mediated wire and every module's state; connect Foxglove to ws://HOST:PORT."""
    from .. import foxglove_bridge

    if not foxglove:
        raise ConfigError(
            "the only viewer is Foxglove (subsume sim view draws a simulated run in a browser)", entry="--no-foxglove"
        )
    with _until_stopped(zenoh_config, mode, connect, listen) as (bus, stop):
        typer.echo(f"Foxglove: open a connection to ws://{host}:{port} (Ctrl-C stops)", err=True)
        counts = foxglove_bridge.serve(bus, robot, host, port, stop)
        typer.echo(f"translated {counts['translated']} messages, dropped {counts['dropped']} undecodable", err=True)


@errors
def export(
    recording: Annotated[str, typer.Argument(help="An MCAP recording (subsume record).")],
    out: Annotated[str, typer.Option("--out", "-o", help="The MCAP file for Foxglove to write.")] = "foxglove.mcap",
) -> None:
    """Rewrite a recording with Foxglove's schemas (laser scan, poses, transforms, JSON states) so that
    Foxglove opens it: subsume's own msgpack is not an encoding Foxglove decodes."""
    from .. import foxglove_bridge
    from .. import record as rec

    messages, s = rec.read(recording)
    counts = foxglove_bridge.export(messages, s["metadata"].get("robot", "robot"), out)
    typer.echo(f"{out}: {counts['translated']} messages for Foxglove ({counts['dropped']} undecodable left out)")
