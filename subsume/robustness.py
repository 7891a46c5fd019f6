"""The robustness benchmark: control systems run in generated worlds nobody tuned them to.

Each run is one system in one generated world (``sim.gen``) for a duration, scored from ground truth:
collisions by kind, the longest stall, rooms and doors reached, coverage. ``lockstep`` runs the same
modules, wiring and mediation in one process (fast, no latency: the wide sweep); ``processes`` runs
``subsume sim run``, every module its own process on Zenoh, one run at a time (latency is part of
why a robot gets hit). Results are appended to ``runs.jsonl`` as each run ends, so an interrupted
bench resumes where it stopped; the table (CSV and JSON), the summary (JSON and a Markdown table) and
a contact sheet of the worst runs are written from all runs kept.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import multiprocessing
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from .errors import ConfigError
from .signals import StopSignals
from .sim import gen
from .sim import world as worlds

MODES = ("lockstep", "processes")
TRACK_STEP = 0.25  # [s] between the points of a track kept for the contact sheet


@dataclass(frozen=True)
class Job:
    system: str
    world: str  # path of the generated world file
    kind: str
    seed: int
    duration: float
    mode: str = "lockstep"
    speed: float = 8.0
    latency: float = 0.0  # lock-step only: sim seconds every message takes

    @property
    def key(self) -> str:
        key = f"{self.mode}:{self.system}:{Path(self.world).stem}:{self.seed}:{self.duration:g}"
        return f"{key}:latency={self.latency:g}" if self.latency else key


def make_worlds(
    out: Path, count: int, seed: int, kinds: Iterable[str], turned: bool = False, mirrored: bool = False
) -> list[tuple[str, str, int]]:
    """Generate ``count`` worlds into ``out/worlds`` (kinds in turn), or keep the ones already there.
    ``turned``: each turned by an angle drawn from its seed; ``mirrored``: each mirrored left for
    right. A sweep of either tells whether the robots depend on walls running along x and y, or on
    which hand a corner is."""
    kinds = list(kinds)
    d = out / "worlds"
    d.mkdir(parents=True, exist_ok=True)
    made = []
    for i in range(count):
        kind, s = kinds[i % len(kinds)], seed + i
        path = d / f"gen-{kind}-{s}{gen.suffix(turned, mirrored)}.toml"  # the world's name
        if not path.is_file():
            data = gen.generate(s, kind)
            if turned or mirrored:
                angle = random.Random(f"turn:{s}").uniform(0.0, 2 * math.pi) if turned else 0.0
                data = gen.turned(data, angle, mirrored)
            path.write_text(gen.to_toml(data))
        made.append((str(path), kind, s))
    return made


def own_worlds(names: Iterable[str], seeds: int) -> list[tuple[str, str, int]]:
    """World files (or shipped names) of one's own, each run with seeds 1 to ``seeds``: checked as
    ``sim run`` checks them, so a bad one fails before anything runs."""
    from .sim.simulator import load_world

    made: list[tuple[str, str, int]] = []
    stems: dict[str, str] = {}
    for name in names:
        w = load_world(name)
        stem = Path(w.file).stem
        if stems.setdefault(stem, w.file) != w.file:
            raise ConfigError(
                f"two worlds named {stem!r} ({stems[stem]} and {w.file}): runs are kept by name", entry=name
            )
        made += [(w.file, "own", s) for s in range(1, seeds + 1)]
    return made


def run_lockstep(job: Job, record: str | None = None, noise: bool = True) -> tuple[dict[str, Any], dict[str, Any]]:
    """One run in the lock-step executor, scored; with ``record``, recorded into that MCAP file as
    the processes' bus would carry it (``record.LockstepRecorder``)."""
    from . import record as rec
    from . import wiring
    from .hardware.simbase import sim_base
    from .lockstep import Lockstep
    from .sim import score

    w = worlds.load(job.world)
    system = wiring.load(job.system)
    L = Lockstep(system, sim_base(w, seed=job.seed, noise=noise), latency=job.latency)
    if record is None:
        L.run(job.duration)
    else:
        meta = rec.metadata(system.robot, job.system, world=job.world, seed=job.seed, mode="lockstep")
        with open(record, "wb") as f:
            r = rec.LockstepRecorder(L, f, system.robot, meta)
            try:
                L.run(job.duration, r.frame)
            finally:
                r.close()  # what ran so far stays readable, even when a module raised
    sim = L.base.sim
    tr = sim.track
    track = {
        "t": tr.t,
        "x": tr.x,
        "y": tr.y,
        "theta": tr.theta,
        "clearance": tr.clearance,
        "collisions": sim.collisions,
        "collision_events": tr.collisions,
        "sim_time": sim.t,
    }
    return score.score(w, track), track


def run_processes(job: Job) -> tuple[dict[str, Any], dict[str, Any]]:
    """``subsume sim run`` in a child process (its own router on a free port), scored the same way."""
    with tempfile.TemporaryDirectory(prefix="subsume-bench-") as d:
        rep_path, track_path = Path(d) / "report.json", Path(d) / "track.json"
        cmd = [
            sys.executable,
            "-m",
            "subsume",
            "sim",
            "run",
            "--system",
            job.system,
            "--world",
            job.world,
            "--duration",
            str(job.duration),
            "--seed",
            str(job.seed),
            "--speed",
            str(job.speed),
            "--report",
            str(rep_path),
            "--plot",
            "",
            "--track",
            str(track_path),
        ]
        env = {k: v for k, v in os.environ.items() if not k.startswith("SUBSUME_ZENOH")}
        p = subprocess.Popen(
            cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True
        )
        _running.add(p)
        limit = job.duration / job.speed * 3 + 120  # [s] of wall time
        try:
            _, err = p.communicate(timeout=limit)
        except subprocess.TimeoutExpired:
            _stop(p)
            raise RuntimeError(f"sim run took over {limit:.0f} s: stopped") from None
        finally:
            _running.discard(p)
        if p.returncode != 0 or not rep_path.is_file():
            raise RuntimeError(f"sim run failed (exit {p.returncode}): {err.strip()[-600:]}")
        return json.loads(rep_path.read_text()), json.loads(track_path.read_text())


_running: set[subprocess.Popen[str]] = set()  # the process runs under way (one, as the bench runs them)
_stopping = threading.Event()  # a stop signal came: no run is kept or started after it


def _stop(p: subprocess.Popen[str], grace: float = 30.0) -> None:
    """SIGINT first (``sim run`` takes its processes down in order), then SIGKILL."""
    for sig in (signal.SIGINT, signal.SIGKILL):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, sig)
        try:
            p.wait(grace)
            return
        except subprocess.TimeoutExpired:
            continue


def _stop_all() -> None:
    _stopping.set()
    for p in list(_running):
        _stop(p)


def _worker_signals() -> None:
    """A pool worker leaves Ctrl-C and SIGTERM to the bench, which terminates it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def run_job(job: Job) -> dict[str, Any]:
    """One run, as the row the table keeps (with a thinned track for the contact sheet)."""
    try:
        rep, track = (run_lockstep if job.mode == "lockstep" else run_processes)(job)
    except Exception as err:  # a failed run is a row that says why, not the end of the bench
        return {**asdict(job), "key": job.key, "error": f"{type(err).__name__}: {err}"}
    step = max(1, round(TRACK_STEP / 0.05))
    return {
        **asdict(job),
        "key": job.key,
        "rooms_in_world": len({r.name for r in worlds.load(job.world).rooms}),
        **{k: rep[k] for k in ROW_FIELDS if k in rep},
        "track": {
            "x": [round(v, 3) for v in track["x"][::step]],
            "y": [round(v, 3) for v in track["y"][::step]],
            "collision_events": track.get("collision_events", []),
        },
    }


ROW_FIELDS = (
    "collisions",
    "collisions_by_kind",
    "hits_standing",
    "hit_ways_out",
    "longest_stall_s",
    "longest_confined_s",
    "rooms_visited",
    "door_passages",
    "coverage",
    "path_length_m",
    "min_clearance_m",
    "watchdog_stops",  # with processes: the adapter's, a command heard too late to trust (lock-step has none)
    "late_frames",
    "wall_time_s",
)


def load_done(path: Path) -> dict[str, dict[str, Any]]:
    done: dict[str, dict[str, Any]] = {}
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut short by a kill: that run is done again
            if "error" not in row:
                done[row["key"]] = row
    return done


def bench(
    jobs: list[Job], out: Path, workers: int, on_done: Callable[[dict[str, Any]], None] | None = None
) -> list[dict[str, Any]]:
    """Run every job not already in ``out/runs.jsonl``; return all rows for these jobs."""
    log = out / "runs.jsonl"
    done = load_done(log)
    todo = [j for j in jobs if j.key not in done]
    rows = {k: v for k, v in done.items() if k in {j.key for j in jobs}}
    for row in rows.values():
        if on_done:
            on_done(row)
    with log.open("a") as f:

        def keep(row: dict[str, Any]) -> None:
            f.write(json.dumps(row) + "\n")
            f.flush()
            rows[row["key"]] = row
            if on_done:
                on_done(row)

        _stopping.clear()
        signals = StopSignals(_stop_all)
        try:
            if workers <= 1 or len(todo) <= 1:
                for j in todo:
                    row = run_job(j)
                    if _stopping.is_set():
                        break  # the run was cut short by the stop: not kept, done again on resume
                    keep(row)
            else:
                # a Pool, not an executor: on a stop its workers are terminated mid-run (an executor
                # can only cancel runs not yet started, and the queued ones ran on for minutes)
                pool = multiprocessing.get_context("spawn").Pool(workers, initializer=_worker_signals)
                try:
                    rows_in = pool.imap_unordered(run_job, todo)
                    left = len(todo)
                    while left and not _stopping.is_set():
                        try:
                            row = rows_in.next(timeout=0.2)  # a stop is seen within 0.2 s, not at a run's end
                        except multiprocessing.TimeoutError:
                            continue
                        keep(row)
                        left -= 1
                finally:
                    pool.terminate()
                    pool.join()
        finally:
            signals.restore()
    if _stopping.is_set():
        raise Stopped(len(rows), len(jobs))
    return [rows[j.key] for j in jobs if j.key in rows]


class Stopped(Exception):
    """The bench was told to stop; what was kept stays in runs.jsonl and the same command resumes."""

    def __init__(self, kept: int, total: int) -> None:
        super().__init__(f"stopped: {kept} of {total} runs kept; the same command resumes")


def kinds_of(row: dict[str, Any]) -> dict[str, int]:
    return dict(row.get("collisions_by_kind") or {})


def summarise(rows: list[dict[str, Any]], stall_limit: float = 60.0) -> dict[str, dict[str, Any]]:
    """Per system: the issue's targets, as counts over its runs."""
    out: dict[str, dict[str, Any]] = {}
    for system in sorted({r["system"] for r in rows}):
        mine = [r for r in rows if r["system"] == system and "error" not in r]
        failed = [r for r in rows if r["system"] == system and "error" in r]
        multi = [r for r in mine if r.get("rooms_in_world", 1) >= 2]
        stalls = [float(r["longest_stall_s"]) for r in mine]
        confined = [float(r["longest_confined_s"]) for r in mine if "longest_confined_s" in r]  # older rows lack it
        out[system] = {
            "runs": len(mine),
            "failed_runs": len(failed),
            "static_collisions": sum(kinds_of(r).get("static", 0) for r in mine),
            "hit_while_not_fleeing": sum(kinds_of(r).get("mover_hit", 0) for r in mine),
            # of those, on a robot standing (None: rows of a bench from before it was counted)
            "hit_while_standing": (
                sum(int(r["hits_standing"]) for r in mine) if all("hits_standing" in r for r in mine) else None
            ),
            # and of those, how many a plan of the base begun a second before would have got away from
            "hit_with_a_way_out": _with_a_way_out(mine),
            "hit_while_fleeing": sum(kinds_of(r).get("mover_fled", 0) for r in mine),
            "runs_robot_into_mover": sum(1 for r in mine if kinds_of(r).get("robot_into_mover", 0)),
            "longest_stall_s": max(stalls, default=0.0),
            "runs_stalled_over_limit": sum(1 for s in stalls if s > stall_limit),
            "longest_confined_s": max(confined, default=math.nan),
            "multi_room_worlds": len(multi),
            "reached_2_rooms": sum(1 for r in multi if len(r["rooms_visited"]) >= 2),
            "mean_coverage": round(sum(r["coverage"] for r in mine) / len(mine), 3) if mine else 0.0,
            "mean_rooms": round(sum(len(r["rooms_visited"]) for r in mine) / len(mine), 2) if mine else 0.0,
            "watchdog_stops": sum(int(r.get("watchdog_stops", 0)) for r in mine),
        }
    return out


def badness(row: dict[str, Any], stall_limit: float = 60.0) -> float:
    """How bad a run is, for picking the worst: static and unfled hits first, then stalls."""
    if "error" in row:
        return math.inf
    k = kinds_of(row)
    return (
        1000 * (k.get("static", 0) + k.get("mover_hit", 0))
        + 100 * k.get("robot_into_mover", 0)
        + 10 * k.get("mover_fled", 0)
        + max(0.0, float(row["longest_stall_s"]) - stall_limit / 2) / 10
        + (2 - min(2, len(row["rooms_visited"]))) * (row.get("rooms_in_world", 1) >= 2)
    )


def write(rows: list[dict[str, Any]], out: Path, worst: int = 8) -> dict[str, dict[str, Any]]:
    """The table (CSV, JSON), the summary, and the contact sheet of the worst runs."""
    flat = []
    for r in rows:
        row = {k: v for k, v in r.items() if k != "track"}
        for kind, n in kinds_of(r).items():
            row[f"collisions_{kind}"] = n
        row.pop("collisions_by_kind", None)
        if "rooms_visited" in row:
            row["rooms_reached"] = len(row["rooms_visited"])
            row["rooms_visited"] = " ".join(row["rooms_visited"])
        if "hit_ways_out" in row:  # one count per hit while not fleeing
            row["hit_ways_out"] = " ".join("-" if n is None else str(n) for n in row["hit_ways_out"])
        flat.append(row)
    (out / "runs.json").write_text(json.dumps(flat, indent=1))
    if flat:
        fields = sorted({k for row in flat for k in row}, key=lambda k: (k not in Job.__dataclass_fields__, k))
        with (out / "runs.csv").open("w", newline="") as f:
            wr = csv.DictWriter(f, fieldnames=fields)
            wr.writeheader()
            wr.writerows(flat)
    summary = summarise(rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    (out / "summary.md").write_text(markdown_summary(summary) + "\n")
    bad = sorted((r for r in rows if "error" not in r), key=badness, reverse=True)[:worst]
    if bad:
        contact_sheet(bad, out / "worst.png")
    return summary


def contact_sheet(rows: list[dict[str, Any]], path: Path, cols: int = 4) -> None:
    """The runs' Figure-9 plots on one page, red crosses at collisions."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .sim import plot

    n = len(rows)
    ncols = min(cols, n)
    nrows = math.ceil(n / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 4.2 * nrows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    for ax, r in zip(axes.ravel(), rows, strict=False):
        k = kinds_of(r)
        hits = ", ".join(f"{v} {kind}" for kind, v in k.items() if v) or "no collision"
        title = (
            f"{r['system']} · {Path(r['world']).stem}\n{hits} · stall {r['longest_stall_s']:.0f} s · "
            f"{len(r['rooms_visited'])}/{r.get('rooms_in_world', '?')} rooms"
        )
        plot.draw(ax, worlds.load(r["world"]), r["track"], title)
        ax.title.set_fontsize(8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def markdown_summary(summary: dict[str, dict[str, Any]]) -> str:
    """The summary as the README's table: one row per system, the issue's targets as columns."""
    head = (
        "| system | runs | static collisions | hit while not fleeing | hit while fleeing | runs into a mover "
        "| longest stall | stalls > 60 s | longest within 1 m | >= 2 rooms (multi-room worlds) | mean coverage |"
    )
    lines = [head, "|" + " --- |" * 11]
    for system, s in summary.items():
        multi = s["multi_room_worlds"]
        into = s["runs_robot_into_mover"]
        lines.append(
            f"| `{system}` | {s['runs']} | {s['static_collisions']} | {s['hit_while_not_fleeing']} | "
            f"{s['hit_while_fleeing']} | {into} ({100.0 * into / (s['runs'] or 1):.1f} %) | "
            f"{s['longest_stall_s']:.0f} s | {s['runs_stalled_over_limit']} | {s['longest_confined_s']:.0f} s | "
            f"{s['reached_2_rooms']}/{multi} ({100.0 * s['reached_2_rooms'] / max(1, multi):.0f} %) | "
            f"{100 * s['mean_coverage']:.0f} % |"
        )
    return "\n".join(lines)


def _with_a_way_out(rows: list[dict[str, Any]]) -> int | None:
    """The hits while not fleeing with a way out a second before (None: a row lacks the search)."""
    found = [n for r in rows for n in r.get("hit_ways_out", [None] * kinds_of(r).get("mover_hit", 0))]
    return None if any(n is None for n in found) else sum(1 for n in found if n > 0)


def _of_the_hits(s: dict[str, Any]) -> str:
    """What is known of the hits while not fleeing, for the summary line: " (2 standing, 1 with a way out 1 s
    before)"."""
    from .sim.score import ESCAPE_LEAD

    parts = []
    if s.get("hit_while_standing") is not None:
        parts.append(f"{s['hit_while_standing']} standing")
    if s.get("hit_with_a_way_out") is not None:
        parts.append(f"{s['hit_with_a_way_out']} with a way out {ESCAPE_LEAD:g} s before")
    return f" ({', '.join(parts)})" if parts else ""


def format_summary(summary: dict[str, dict[str, Any]]) -> str:
    lines = []
    for system, s in summary.items():
        multi = s["multi_room_worlds"]
        pct = 100.0 * s["reached_2_rooms"] / multi if multi else math.nan
        runs = s["runs"] or 1
        lines.append(
            f"{system:<10} {s['runs']} runs ({s['failed_runs']} failed): static collisions {s['static_collisions']}, "
            f"hit while not fleeing {s['hit_while_not_fleeing']}"
            + _of_the_hits(s)
            + f", hit while fleeing {s['hit_while_fleeing']}, "
            f"into a mover in {s['runs_robot_into_mover']} runs ({100.0 * s['runs_robot_into_mover'] / runs:.1f} %); "
            f"longest stall {s['longest_stall_s']:.0f} s ({s['runs_stalled_over_limit']} runs over 60 s), "
            f"within 1 m of a spot {s['longest_confined_s']:.0f} s; "
            f">=2 rooms in {s['reached_2_rooms']}/{multi} multi-room worlds ({pct:.0f} %); "
            f"coverage {s['mean_coverage']:.2f}"
            + (f"; watchdog stops {s['watchdog_stops']}" if s.get("watchdog_stops") else "")
        )
    return "\n".join(lines)


@dataclass
class Group:
    """Bench folders taken as samples of one robot (the same worlds with other noise, ``--sample N``)."""

    label: str
    folders: list[Path]

    @classmethod
    def parse(cls, text: str) -> Group:
        """``LABEL=DIR+DIR+...`` or ``DIR+DIR+...`` (then the folders are the label)."""
        label, _, dirs = text.rpartition("=")
        folders = [Path(d) for d in dirs.split("+") if d]
        if not folders:
            raise ConfigError("no bench folder given", entry=text)
        return cls(label or dirs, folders)

    def samples(self) -> list[list[dict[str, Any]]]:
        """Each folder's runs; a folder without a bench's ``runs.jsonl`` is a config error."""
        out = []
        for folder in self.folders:
            runs = folder / "runs.jsonl"
            if not runs.is_file():
                raise ConfigError("not a bench folder: it holds no runs.jsonl", file=str(folder))
            out.append(list(load_done(runs).values()))
        return out


def compare(groups: list[Group]) -> list[dict[str, Any]]:
    """Per group and system: the targets pooled over its samples, and each sample's own figures, so
    that a difference between groups can be set against the spread within one."""
    table = []
    for g in groups:
        per = [summarise(rows) for rows in g.samples()]
        for system in sorted({s for p in per for s in p}):
            mine = [p[system] for p in per if system in p]
            multi = sum(s["multi_room_worlds"] for s in mine)
            runs = sum(s["runs"] for s in mine)
            table.append(
                {
                    "group": g.label,
                    "system": system,
                    "samples": len(mine),
                    "runs": runs,
                    "reached_2_rooms": sum(s["reached_2_rooms"] for s in mine),
                    "multi_room_worlds": multi,
                    "rooms_per_sample": [s["reached_2_rooms"] for s in mine],
                    "multi_per_sample": [s["multi_room_worlds"] for s in mine],
                    "runs_per_sample": [s["runs"] for s in mine],
                    "hit_while_not_fleeing": sum(s["hit_while_not_fleeing"] for s in mine),
                    "hits_per_sample": [s["hit_while_not_fleeing"] for s in mine],
                    "hit_while_fleeing": sum(s["hit_while_fleeing"] for s in mine),
                    "static_collisions": sum(s["static_collisions"] for s in mine),
                    "longest_stall_s": max(s["longest_stall_s"] for s in mine),
                    "mean_coverage": round(sum(s["mean_coverage"] * s["runs"] for s in mine) / max(1, runs), 3),
                    "coverage_per_sample": [s["mean_coverage"] for s in mine],
                }
            )
    return table


def _percent(n: float, of: float) -> float:
    return 100.0 * n / max(1, of)


def markdown_comparison(table: list[dict[str, Any]]) -> str:
    lines = [
        "| group | system | samples | >= 2 rooms (multi-room worlds) | coverage | hit while not fleeing "
        "| hit while fleeing | static collisions | longest stall |",
        "|" + " --- |" * 9,
    ]
    for r in table:
        multi = r["multi_room_worlds"]
        if not multi:
            rooms = "no multi-room world"  # a hall of crates: a 0 % there would read as a failure
        else:
            rooms = f"{r['reached_2_rooms']}/{multi} ({_percent(r['reached_2_rooms'], multi):.0f} %)"
            if r["samples"] > 1:
                rooms += ": " + ", ".join(map(str, r["rooms_per_sample"]))
        hits = f"{r['hit_while_not_fleeing']}"
        coverage = f"{100 * r['mean_coverage']:.0f} %"
        if r["samples"] > 1:
            hits += " (" + ", ".join(map(str, r["hits_per_sample"])) + ")"
            coverage += ": " + ", ".join(f"{100 * c:.0f}" for c in r["coverage_per_sample"])
        lines.append(
            f"| {r['group']} | `{r['system']}` | {r['samples']} | {rooms} | {coverage} | {hits} "
            f"| {r['hit_while_fleeing']} | {r['static_collisions']} | {r['longest_stall_s']:.0f} s |"
        )
    return "\n".join(lines)


Row = dict[str, Any]

#: a row of ``plot_comparison``: label, the pooled figure, each sample's, and whether a group's row
#: has the figure at all
Panel = tuple[str, Callable[[Row], float], Callable[[Row], list[float]], Callable[[Row], bool]]

#: what ``plot_comparison`` draws
_COMPARED: list[Panel] = [
    (
        "% of multi-room worlds: a 2nd room",
        lambda r: _percent(r["reached_2_rooms"], r["multi_room_worlds"]),
        lambda r: [_percent(n, m) for n, m in zip(r["rooms_per_sample"], r["multi_per_sample"], strict=True) if m],
        lambda r: r["multi_room_worlds"] > 0,
    ),
    (
        "mean coverage, %",
        lambda r: 100.0 * r["mean_coverage"],
        lambda r: [100.0 * c for c in r["coverage_per_sample"]],
        lambda r: True,
    ),
    (
        "hits while not fleeing per 100 runs",
        lambda r: _percent(r["hit_while_not_fleeing"], r["runs"]),
        lambda r: [_percent(n, m) for n, m in zip(r["hits_per_sample"], r["runs_per_sample"], strict=True)],
        lambda r: True,
    ),
]


def _drawn(table: list[Row]) -> list[Panel]:
    """The rows of ``_COMPARED`` some group has (no rooms row for halls of one room)."""
    return [c for c in _COMPARED if any(c[3](r) for r in table)]


def panels(table: list[Row]) -> list[str]:
    """The rows ``plot_comparison`` draws, by label."""
    return [c[0] for c in _drawn(table)]


def plot_comparison(table: list[dict[str, Any]], path: Path) -> None:
    """Rooms, coverage and hits per group, pooled (bars) and per sample (dots): is a difference more
    than the spread between samples of one robot?"""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    systems = sorted({r["system"] for r in table})
    drawn = _drawn(table)
    fig, axes = plt.subplots(len(drawn), len(systems), figsize=(4.5 * len(systems), 3.0 * len(drawn)), squeeze=False)
    for col, system in enumerate(systems):
        rows = [r for r in table if r["system"] == system]
        for (label, pooled, dots, has), ax in zip(drawn, axes[:, col], strict=True):
            for i, r in enumerate(rows):
                if not has(r):
                    continue
                ax.bar(i, pooled(r), color="#88aacc")
                ds = dots(r)
                ax.plot([i] * len(ds), ds, "o", color="#224466", ms=4)
            ax.set_xticks(list(range(len(rows))))
            ax.set_xticklabels([r["group"] for r in rows], rotation=30, ha="right", fontsize=8)
            ax.set_ylabel(label, fontsize=8)
        axes[0][col].set_title(f"{system}", fontsize=10)
    fig.suptitle("bars: all samples pooled; dots: each sample", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
