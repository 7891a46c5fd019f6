"""``subsume deploy``: a control system over several hosts, from a deployment manifest."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from .. import deployment, wiring
from ..bus import config as busconfig
from ..deployment import Deployment
from ..errors import ConfigError
from ..wiring import System
from .common import Connect, Listen, Mode, Robot, ZenohConfig, errors

app = typer.Typer(help="Run a control system over several hosts (deployment manifests).", no_args_is_help=True)

ManifestArg = Annotated[str, typer.Argument(help="A deployment manifest, e.g. deploy/explore-two-hosts.toml.")]
SystemOpt = Annotated[
    str | None, typer.Option("--system", "-s", help="The system to place (default: the manifest's `system`).")
]


def placed(manifest: str, system: str | None) -> tuple[Deployment, System]:
    """The manifest and the system it places, checked against each other (ConfigError: exit 2)."""
    dep = deployment.load(manifest)
    name = system or dep.system
    if name is None:
        raise ConfigError("the manifest names no system: pass --system", file=manifest, entry="system")
    return dep, wiring.load(name, deployment=manifest)


def render_plan(dep: Deployment, s: System, system_arg: str) -> str:
    """Per host: how it joins the bus, what it starts, what its mediator mediates; then what crosses."""
    lines = [f"{dep.file}: {s.name} on {len(dep.hosts)} hosts; the adapter and all not assigned on {dep.robot!r}"]
    for h in dep.hosts.values():
        mods = [m for m, spec in s.modules.items() if spec.host == h.name and m != wiring.ROBOT]
        if h.router_config:
            how = f"its secure router runs from {h.router_config}; its processes are its clients ({h.zenoh_config})"
        elif h.router:
            how = f"its router listens on {', '.join(h.listen)}"
            how += f" and links to {', '.join(h.connect)}" if h.connect else ""
            how += "; its processes are peers on it"
        elif h.zenoh_config:
            how = f"its processes join as {h.zenoh_config} says" + (f" ({h.mode})" if h.mode else "")
        else:
            how = f"its processes are {h.mode or 'peer'}s of {', '.join(h.connect) or 'the default bus'}"
        lines += ["", f"host {h.name}: {how}"]
        starts = (["router"] if h.router else []) + ([f"mediator@{h.name}"] if mods or h.name == dep.robot else [])
        starts += mods + (["robot (the hardware adapter)"] if h.name == dep.robot else [])
        lines.append(f"  starts   {', '.join(starts)}")
        for inp in s.mediated_inputs(h.name):
            sup = ", ".join(f"{x.by} (T {x.T:g} s)" for x in inp.suppressors)
            lines.append(f"  mediates {inp.sink} ← {inp.original or '-'}" + (f", suppressed by {sup}" if sup else ""))
        lines.append(f"  type     subsume up {system_arg} --deployment {dep.file} --host {h.name}")
    cross = deployment.crossings(s)
    lines += ["", f"crossing hosts: {len(cross)}"]
    for c in cross:
        via = f" via {c.via}" if c.via else ""
        lines.append(f"  {c.source:<20} → {c.sink:<22} {c.how:<8} {c.source_host} → {c.sink_host}{via}")
    return "\n".join(lines)


@app.command("plan")
@errors
def plan(manifest: ManifestArg, system: SystemOpt = None) -> None:
    """Print, per host, the processes it starts, the wires that cross hosts and which mediator
    mediates each mediated input — nothing is started."""
    dep, s = placed(manifest, system)
    typer.echo(render_plan(dep, s, system or s.name))


@app.command("watch")
@errors
def watch(
    out: Annotated[str, typer.Option("--out", "-o", help="Write the events here (JSON lines).")] = "timeline.jsonl",
    duration: Annotated[float, typer.Option("--duration", "-d", help="Stop after this many seconds (0: Ctrl-C).")] = 0,
    wait: Annotated[float, typer.Option("--wait", help="Keep trying this long to reach a bus not up yet [s].")] = 30,
    robot: Robot = "robot",
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """Record, from this host's side, who controls each mediated wire (every message the mediators
    pass), the heartbeats heard and liveliness: `subsume deploy timeline` plots it."""
    import threading
    import time

    from ..errors import BusError
    from ..signals import stop_event_on_signals
    from ..timeline import Recorder
    from .inspect import _client

    stop = threading.Event()
    restore = stop_event_on_signals(stop)
    deadline = time.monotonic() + wait
    while True:
        try:
            bus = _client(zenoh_config, mode, connect, listen)
            break
        except BusError:
            if time.monotonic() > deadline or stop.wait(0.2):  # the router is not up yet: try again
                raise
    try:
        with open(out, "a") as f:
            rec = Recorder(bus, robot, f)
            typer.echo(f"recording {robot}'s wires into {out} (Ctrl-C stops)", err=True)
            stop.wait(duration or None)
            typer.echo(f"{dict(rec.counts)}", err=True)
    finally:
        restore.restore()
        bus.close()


@app.command("timeline")
@errors
def timeline_plot(
    recording: Annotated[str, typer.Argument(help="A recording of `subsume deploy watch`.")],
    out: Annotated[str, typer.Option("--out", "-o", help="The plot (PNG).")] = "timeline.png",
) -> None:
    """Plot who controlled each mediated wire, second by second."""
    from .. import timeline

    rows = timeline.load(recording)
    if not rows:
        raise ConfigError("no events recorded", file=recording)
    timeline.plot(rows, out, rows[0]["t"], rows[-1]["t"])
    typer.echo(f"plot: {out}")


@app.command("try")
@errors
def try_two_hosts(
    system: Annotated[
        str, typer.Option("--system", "-s", help="The system; its top layer runs off board.")
    ] = "explore",
    outage: Annotated[float, typer.Option("--outage", help="How long the link stays cut [s].")] = 10.0,
    out: Annotated[str, typer.Option("--out", "-o", help="Logs, the recording and the plot go here.")] = "two-hosts",
    secure: Annotated[
        bool, typer.Option("--secure", help="Secured: certificates, a secure router per host, the compiled rules.")
    ] = False,
) -> None:
    """Two hosts in network namespaces on this machine (root): the robot runs the adapter and the lower
    layers, a workstation the top layer; the link is cut and healed. Prints what the robot's side sees
    and plots who controlled each wire."""
    import time

    from .. import partition, timeline
    from ..netns import NetnsUnavailable, TwoHosts

    try:
        net = TwoHosts()
    except NetnsUnavailable as err:
        typer.echo(f"cannot make two hosts here: {err}", err=True)
        raise typer.Exit(1) from None
    d = partition.Deployed(net, Path(out), system, secure=secure)

    def on_robot(*args: str) -> str:
        return net.subsume(net.robot, *args, env=d.watch_env).stdout  # secure: as the observer

    try:
        typer.echo(f"hosts: {net.robot.ns} ({net.robot.ip}), {net.offboard.ns} ({net.offboard.ip}); logs in {out}/")
        d.start()
        typer.echo(f"both hosts up: robot {', '.join(d.robot_procs)}; offboard {', '.join(d.off_procs)}")
        time.sleep(10.0)  # let the robot drive a while under both hosts' layers: a demonstration, not a sync
        typer.echo(on_robot("ps"))
        cut = d.mark("cut")
        net.cut()
        typer.echo("link cut; `subsume ps` on the robot half a second later:")
        time.sleep(0.5)
        typer.echo(on_robot("ps"))
        time.sleep(max(0.0, outage - (time.monotonic() - cut)))
        typer.echo(on_robot("wires"))
        heal = d.mark("heal")
        net.heal()
        typer.echo("link healed")
        time.sleep(10.0)
        end = d.mark("end")
        rows = d.rows()
        o = partition.outage(d, rows, cut, heal, end)
        typer.echo(
            f"cut: off-board last heard {o.far_silent_s}s after; the robot's layers held every wire "
            f"{o.released_s}s after (T = {d.T:g} s)\nheal: off-board heard {o.rejoined_s}s after, level 2 "
            f"in control {o.level2_back_s}s after\ncollisions {o.collisions}; robot processes restarted: "
            f"{', '.join(o.restarted) or 'none'}"
        )
        png = Path(out) / "timeline.png"
        timeline.plot(rows, png, cut - 10.0, end, d.marks, f"{system} over two hosts: the link cut and healed")
        typer.echo(f"timeline: {png}")
    finally:
        net.close()


@app.command("acl")
@errors
def acl_cmd(
    manifest: ManifestArg,
    system: SystemOpt = None,
    robot: Robot = "robot",
    host: Annotated[
        str | None, typer.Option("--host", help="The rules of this host's own router (its clients and links).")
    ] = None,
    out: Annotated[str | None, typer.Option("--out", "-o", help="Write it here (JSON) instead of printing.")] = None,
) -> None:
    """The router's access rules compiled from the wiring and the manifest: deny by default; each host
    may say what its processes say and hear what they hear; the operator controls; the observer hears."""
    import json

    from .. import acl

    dep, s = placed(manifest, system)
    gs = acl.grants(s, robot)
    if host is not None:
        deployment.host_or_error(dep, host)
    rules = acl.router_rules(gs, host, robot) if host else acl.access_control(gs, robot)
    text = json.dumps(rules, indent=2) + "\n"
    if out:
        Path(out).write_text(text)
        typer.echo(f"wrote {out}")
    else:
        typer.echo(text, nl=False)


@app.command("certs")
@errors
def certs_cmd(
    folder: Annotated[str, typer.Argument(help="Where the CA, keys, certificates and users.txt go.")],
    manifest: Annotated[
        str | None,
        typer.Option("--deployment", help="A router per host of this manifest; roles: its hosts, operator, observer."),
    ] = None,
    roles: Annotated[
        str | None,
        typer.Option("--roles", help="Comma-separated roles (default: the manifest's hosts, operator, observer)."),
    ] = None,
    router_host: Annotated[
        list[str] | None,
        typer.Option("--router-host", help="Another name or address every router is reached at (repeatable)."),
    ] = None,
) -> None:
    """A CA, a key and certificate per role (common name = role) and per host's router (router-<host>,
    valid for the addresses the manifest has it listen on, and loopback), and a users file with
    generated passwords; every file readable by its owner only."""
    from .. import acl, certs

    extra = router_host or []
    routers: dict[str, list[str]] = {}
    hosts: list[str] = []
    if manifest:
        dep = deployment.load(manifest)
        hosts = list(dep.hosts)
        for h in dep.hosts.values():
            addrs = []
            for i, e in enumerate(h.listen):
                try:
                    addrs.append(busconfig.endpoint_address(e)[0])
                except ValueError as err:
                    raise ConfigError(str(err), file=manifest, entry=f"hosts.{h.name}.listen[{i}]") from None
            routers[h.name] = sorted(
                {*(a for a in addrs if a not in ("0.0.0.0", "::")), "127.0.0.1", "localhost", *extra}
            )
    default = [*(hosts or ["robot", "offboard"]), acl.OPERATOR, acl.OBSERVER]
    names = [r for r in roles.split(",") if r] if roles else default
    m = certs.make(Path(folder), names, extra or ["localhost", "127.0.0.1"], routers)
    made = ["ca.pem", *(f"{acl.router_name(h)}-key.pem/-cert.pem" for h in routers), "router-key.pem/-cert.pem"]
    typer.echo(f"{folder}: {', '.join(made)}, {', '.join(f'{r}-key.pem/-cert.pem' for r in names)}")
    typer.echo(f"users: {m['users']} ({len(m['passwords'])} users, passwords generated)")


@app.command("secure")
@errors
def secure_cmd(
    manifest: ManifestArg,
    certs_dir: Annotated[str, typer.Option("--certs", help="The folder `subsume deploy certs` made.")],
    out: Annotated[str, typer.Option("--out", "-o", help="Where the configs go.")] = "secure",
    port: Annotated[
        int, typer.Option("--port", help="Where each host's processes reach its router (loopback).")
    ] = 7447,
    system: SystemOpt = None,
    robot: Robot = "robot",
    example: Annotated[
        bool, typer.Option("--example", help="Placeholder passwords; the certificate folder need not exist yet.")
    ] = False,
) -> None:
    """A secure router's config per host of the manifest (mTLS, users, the access rules compiled for
    it; linked to the other hosts' routers as the manifest links them) and one client config per role:
    every process of a secure deployment is a client of its own host's router."""
    from .. import acl, secure

    dep, s = placed(manifest, system)
    gs = acl.grants(s, robot)
    c = Path(certs_dir)
    users = [*gs, *(acl.router_name(h) for h in dep.hosts)]
    passwords = {r: "CHANGE-ME" for r in users} if example else _passwords(c / "users.txt")
    files = secure.configs(dep, gs, c, passwords, robot, port)
    for name, cfg in files.items():
        secure.write(Path(out) / name, cfg)
    typer.echo(f"{out}/: {', '.join(files)}")
    typer.echo(
        "on each host: subsume up SYSTEM --deployment M --host H, where M gives each host "
        f'router_config = "{out}/router-H.json5" and zenoh_config = "{out}/H.json5"'
    )


def _passwords(users: Path) -> dict[str, str]:
    try:
        lines = users.read_text().splitlines()
    except OSError as err:
        raise ConfigError(
            f"cannot read: {err.strerror} (make it with `subsume deploy certs`)", file=str(users)
        ) from None
    return dict(line.split(":", 1) for line in lines if ":" in line)
