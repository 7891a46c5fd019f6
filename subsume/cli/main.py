"""The ``subsume`` command: start, inspect, break and measure a subsumption robot."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Annotated, Any

import typer

from ..errors import ConfigError
from . import chaos, deploy, emulate, inspect, processes, systems, up
from .common import Connect, Listen, Mode, Realtime, RecordOpt, Robot, ZenohConfig, errors, settings

app = typer.Typer(
    name="subsume",
    help="Brooks & Connell's subsumption architecture: every module its own process on Eclipse Zenoh.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

app.command(rich_help_panel="Run")(up.up)
app.command(rich_help_panel="Run")(up.down)
app.command(rich_help_panel="Processes")(processes.node)
app.command(rich_help_panel="Processes")(processes.mediator)
app.command(rich_help_panel="Processes")(processes.adapter)
app.command(rich_help_panel="Processes")(processes.router)
app.command(rich_help_panel="Inspect")(inspect.ps)
app.command(rich_help_panel="Inspect")(inspect.wires)
app.command(rich_help_panel="Inspect")(inspect.echo)
app.command(rich_help_panel="Record")(inspect.record)
app.command(rich_help_panel="Record")(inspect.info)
app.command(rich_help_panel="Record")(inspect.replay)
app.command(rich_help_panel="Record")(inspect.plot)
app.command(rich_help_panel="Record")(inspect.export)
app.command(rich_help_panel="Inspect")(inspect.view)
app.command(rich_help_panel="Faults")(inspect.kill)
app.command(rich_help_panel="Faults")(inspect.pause)
app.command(rich_help_panel="Faults")(inspect.resume)
app.command(rich_help_panel="Faults")(inspect.reset)
app.command(rich_help_panel="Faults")(chaos.chaos)
app.command(rich_help_panel="Systems")(systems.check)
app.command(rich_help_panel="Systems")(systems.graph)
app.command(rich_help_panel="Systems")(systems.systems)

app.add_typer(emulate.app, name="emulate", rich_help_panel="Hardware")
app.add_typer(deploy.app, name="deploy", rich_help_panel="Run")

sim_app = typer.Typer(help="Run control systems in the simulator, score and plot the runs.", no_args_is_help=True)
app.add_typer(sim_app, name="sim", rich_help_panel="Run")


@sim_app.command("run")
@errors
def sim_run(
    system: Annotated[str, typer.Option("--system", "-s", help="System name or wiring file.")] = "explore",
    world: Annotated[str, typer.Option("--world", "-w", help="World name or file.")] = "suite",
    duration: Annotated[float, typer.Option("--duration", "-d", help="Sim seconds to run.")] = 300.0,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    speed: Annotated[float, typer.Option("--speed", help="Sim seconds per wall second.")] = 1.0,
    report: Annotated[str | None, typer.Option("--report", help="Write the JSON report here.")] = "report.json",
    plot: Annotated[
        str | None,
        typer.Option(
            "--plot",
            help="Write the Figure-9-style plot here (PNG); a hit on a robot not getting away also draws "
            "its ways out beside it (run-hits.png).",
        ),
    ] = "run.png",
    noise: Annotated[bool, typer.Option("--noise/--no-noise", help="Seeded sonar and odometry noise.")] = True,
    track: Annotated[str | None, typer.Option("--track", help="Keep the ground-truth track (JSON) here.")] = None,
    lockstep: Annotated[
        bool,
        typer.Option(
            "--lockstep",
            help="Run the same modules and wiring in one process, in lock step with the simulator "
            "(deterministic: a bench run again; --speed, --router-port, --logs, --realtime, --robot and "
            "the bus options do not apply).",
        ),
    ] = False,
    latency: Annotated[
        float, typer.Option("--latency", help="With --lockstep: sim seconds every message takes (e.g. 0.02).")
    ] = 0.0,
    port: Annotated[int, typer.Option("--router-port", help="Port of the embedded router; 0 picks a free one.")] = 0,
    logs: Annotated[str | None, typer.Option("--logs", help="Write each process's log to DIR/<name>.log.")] = None,
    realtime: Realtime = True,
    record: RecordOpt = None,
    robot: Robot = "robot",
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """Start the bus, the simulated robot, the mediator and every module; run headless; report and plot."""
    if not duration > 0:
        raise typer.BadParameter("must be > 0", param_hint="--duration")
    if not 0 < speed < 1e4:
        raise typer.BadParameter("must be > 0", param_hint="--speed")
    if latency and not lockstep:
        raise typer.BadParameter("--latency is for --lockstep: with processes the bus has its own")
    if not 0 <= latency < 1.0:
        raise typer.BadParameter("must be in [0, 1) s", param_hint="--latency")
    if lockstep:
        rep = _run_lockstep(system, world, seed, duration, latency, noise, report, plot, track, record)
    else:
        rep = up.run_sim(
            up.Options(
                system,
                robot,
                [],
                None,
                port or up.free_port(),
                "sim",
                world,
                seed,
                speed,
                duration,
                track=track,
                noise=noise,
                log_dir=logs,
                realtime=realtime,
                record=record,
            ),
            settings(zenoh_config, mode, connect, listen),
            report,
            plot,
        )
    keys = (
        "collisions",
        "min_clearance_m",
        "path_length_m",
        "rooms_visited",
        "door_passages",
        "coverage",
        "sim_time_s",
        "wall_time_s",
    )
    for k in keys:
        typer.echo(f"  {k:<18} {rep[k]}")
    for what, path in (("report", report), ("plot", plot), ("hits", rep.get("hits_plot")), ("recording", record)):
        if path:
            typer.echo(f"{what + ':':<10} {path}")


def _run_lockstep(
    system: str,
    world: str,
    seed: int,
    duration: float,
    latency: float,
    noise: bool,
    report: str | None,
    plot: str | None,
    track: str | None,
    record: str | None,
) -> dict[str, Any]:
    """``sim run --lockstep``: the bench's lock-step run (the same seed is the same run), reported,
    plotted and recorded as a run of the processes is."""
    from .. import robustness
    from ..sim import plot as simplot
    from ..sim import world as worlds

    w = worlds.load(world)
    for option, path in (("--report", report), ("--plot", plot), ("--track", track), ("--record", record)):
        if path and not Path(path).resolve().parent.is_dir():
            raise ConfigError(f"no folder {str(Path(path).parent)!r} to write {path!r} into", entry=option)
    job = robustness.Job(system, world, "", seed, duration, latency=latency)
    started = time.monotonic()
    rep, tr = robustness.run_lockstep(job, record=record, noise=noise)
    rep["wall_time_s"] = round(time.monotonic() - started, 3)
    rep["system"], rep["seed"], rep["mode"] = system, seed, "lockstep"
    if report:
        Path(report).write_text(json.dumps(rep, indent=2))
    if track:
        Path(track).write_text(json.dumps(tr))
    if plot:
        simplot.save(plot, [(w, tr, f"{system} in {w.name}, seed {seed}, {rep['sim_time_s']:.0f} s (lock-step)")])
        if simplot.save_hits(hits := simplot.hits_path(plot), [(w, tr)]):
            rep["hits_plot"] = hits
    return rep


@sim_app.command("gen")
@errors
def sim_gen(
    seed: Annotated[int, typer.Option("--seed", help="The same seed gives the same world.")] = 0,
    kind: Annotated[str, typer.Option("--kind", help="rooms, clutter, corridors, mixed or crowd.")] = "mixed",
    out: Annotated[str, typer.Option("--out", "-o", help="Write the world file here (TOML).")] = "world.toml",
    plot: Annotated[str | None, typer.Option("--plot", help="Also draw it here (PNG).")] = None,
    turn: Annotated[float, typer.Option("--turn", help="Turn the whole world by this many degrees.")] = 0.0,
    mirror: Annotated[bool, typer.Option("--mirror", help="Mirror it left for right (before turning).")] = False,
) -> None:
    """Generate a valid floor plan: rooms, doors anywhere along walls, corridors with bends, crates,
    pillars and movers; every room reachable, the start free. Its walls run along x and y unless
    turned (--turn)."""
    from pathlib import Path

    from ..sim import gen
    from ..sim import world as worlds

    data = gen.generate(seed, kind)
    if turn or mirror:
        data = gen.turned(data, math.radians(turn), mirror)
    Path(out).write_text(gen.to_toml(data))
    w = worlds.load(out)
    typer.echo(f"{out}: {w.description}")
    if plot:
        from ..sim import plot as simplot

        simplot.save(plot, [(w, {}, w.name)])
        typer.echo(f"plot: {plot}")


@sim_app.command("bench")
@errors
def sim_bench(
    systems_: Annotated[str, typer.Option("--systems", help="Comma-separated systems.")] = "explore,doors",
    n_worlds: Annotated[int, typer.Option("--worlds", help="How many generated worlds.")] = 100,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the first world.")] = 1,
    kinds: Annotated[str, typer.Option("--kinds", help="World kinds, in turn.")] = "rooms,clutter,corridors,mixed",
    own: Annotated[
        list[str] | None,
        typer.Option(
            "--world", "-w", help="A world file (or shipped name) of your own, instead of generated ones; repeatable."
        ),
    ] = None,
    seeds: Annotated[int, typer.Option("--seeds", help="With --world: runs of each, seeds 1 to N.")] = 3,
    duration: Annotated[float, typer.Option("--duration", "-d", help="Sim seconds per run.")] = 600.0,
    lockstep: Annotated[
        bool, typer.Option("--lockstep/--processes", help="One process, no latency; or every module a process.")
    ] = False,
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="Runs at once (default: cores; 1 with --processes).")] = 0,
    speed: Annotated[float, typer.Option("--speed", help="With --processes: sim seconds per wall second.")] = 8.0,
    latency: Annotated[
        float, typer.Option("--latency", help="With --lockstep: sim seconds every message takes (e.g. 0.02).")
    ] = 0.0,
    sample: Annotated[
        int,
        typer.Option("--sample", help="Another sample of the same worlds: each run's seed is its world's + 1000 x N."),
    ] = 0,
    out: Annotated[str, typer.Option("--out", "-o", help="Results folder (resumed if it holds runs).")] = "bench-out",
    worst: Annotated[int, typer.Option("--worst", help="Runs on the contact sheet.")] = 8,
    check: Annotated[
        bool, typer.Option("--check", help="Exit 1 unless 0 static collisions and no stall over 60 s.")
    ] = False,
    turned: Annotated[
        bool, typer.Option("--turned", help="Turn each generated world by an angle drawn from its seed.")
    ] = False,
    mirrored: Annotated[bool, typer.Option("--mirrored", help="Mirror each generated world left for right.")] = False,
) -> None:
    """Run control systems in generated worlds nobody tuned them to (or in your own, --world):
    collisions by kind, stalls, rooms reached, coverage; a table, a summary and a contact sheet of
    the worst runs."""
    import os
    from pathlib import Path

    from .. import robustness, wiring
    from ..sim import gen

    names = [s for s in systems_.split(",") if s]
    for name in names:
        wiring.load(name)  # a wrong system fails before anything runs
    kind_list = [k for k in kinds.split(",") if k]
    for k in kind_list:
        if k not in gen.KINDS:
            raise typer.BadParameter(f"unknown kind {k!r}; expected {', '.join(gen.KINDS)}", param_hint="--kinds")
    if n_worlds < 1 or not duration > 0 or seeds < 1:
        raise typer.BadParameter("--worlds, --seeds and --duration must be > 0")
    if not 0 <= latency <= 1:
        raise typer.BadParameter(f"--latency must be within 0-1 s, not {latency:g}")
    if sample < 0:
        raise typer.BadParameter(f"--sample must be >= 0, not {sample}")
    if latency and not lockstep:
        raise typer.BadParameter("--latency is for --lockstep: with --processes the bus has its own")
    mode = "lockstep" if lockstep else "processes"
    workers = jobs or ((os.cpu_count() or 1) if lockstep else 1)
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    made = (
        robustness.own_worlds(own, seeds)
        if own
        else robustness.make_worlds(root, n_worlds, seed, kind_list, turned, mirrored)
    )
    todo = [
        robustness.Job(s, path, kind, wseed + 1000 * sample, duration, mode, speed, latency)
        for path, kind, wseed in made
        for s in names
    ]
    typer.echo(f"{len(todo)} runs ({mode}, {workers} at once, {duration:g} sim-s each) into {root}/")
    try:
        with typer.progressbar(length=len(todo), label="runs") as bar:
            rows = robustness.bench(todo, root, workers, on_done=lambda _row: bar.update(1))
    except robustness.Stopped as stop:
        typer.echo(str(stop), err=True)
        raise typer.Exit(130) from None
    summary = robustness.write(rows, root, worst)
    typer.echo(robustness.format_summary(summary))
    typer.echo(f"table: {root}/runs.csv  summary: {root}/summary.json  worst runs: {root}/worst.png")
    scored = [r for r in rows if "error" not in r]
    if scored and lockstep:
        w = max(scored, key=robustness.badness)
        typer.echo(
            f"the worst, again and recorded: subsume sim run --lockstep -s {w['system']} -w {w['world']} "
            f"--seed {w['seed']} -d {w['duration']:g}"
            + (f" --latency {w['latency']:g}" if w.get("latency") else "")
            + " --record worst.mcap"
        )
    for row in rows:
        if "error" in row:
            typer.echo(f"failed: {row['key']}: {row['error']}", err=True)
    if check:
        bad = [
            s for s, v in summary.items() if v["static_collisions"] or v["runs_stalled_over_limit"] or v["failed_runs"]
        ]
        if bad:
            typer.echo(f"check failed for {', '.join(bad)}", err=True)
            raise typer.Exit(1)


@sim_app.command("compare")
@errors
def sim_compare(
    groups: Annotated[
        list[str],
        typer.Argument(help="LABEL=DIR+DIR+...: bench folders pooled as samples of one robot (DIR alone is one)."),
    ],
    plot: Annotated[str, typer.Option("--plot", help="Write a plot of rooms, coverage and hits per group (PNG).")] = "",
) -> None:
    """Set bench results side by side: each group's targets pooled over its samples (``sim bench
    --sample N``), and each sample's own, so a difference can be told from chance."""
    from pathlib import Path

    from .. import robustness

    table = robustness.compare([robustness.Group.parse(g) for g in groups])
    typer.echo(robustness.markdown_comparison(table))
    if plot:
        robustness.plot_comparison(table, Path(plot))
        typer.echo(f"plot: {plot}")


@sim_app.command("view")
@errors
def sim_view(
    world: Annotated[str, typer.Option("--world", "-w", help="The world the simulator runs.")] = "suite",
    port: Annotated[int, typer.Option("--port", help="HTTP port on 127.0.0.1.")] = 8765,
    robot: Robot = "robot",
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """Watch a running simulation live in a browser (http://127.0.0.1:PORT/) until Ctrl-C."""
    from ..sim import world as worlds
    from ..view import Viewer

    w = worlds.load(world)
    bus = inspect._client(zenoh_config, mode, connect, listen)
    try:
        server = Viewer(bus, robot, w).serve(port)
    except OSError as err:
        bus.close()
        raise typer.BadParameter(f"cannot serve on 127.0.0.1:{port}: {err.strerror}", param_hint="--port") from None
    typer.echo(f"watching {robot} in {w.name}: open http://127.0.0.1:{port}/ (Ctrl-C to stop)")
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
        bus.close()
