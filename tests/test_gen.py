"""Generated worlds and the robustness bench: worlds nobody tuned a behaviour to must be valid,
repeatable and scored by who hit what."""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from pathlib import Path

import pytest
from conftest import Procs

from subsume import robustness
from subsume.sim import escape, gen, score, world
from subsume.sim.simulator import MOVER_INTO_FLEEING, MOVER_INTO_STILL, STATIC, Simulator


@pytest.mark.parametrize("kind", gen.KINDS)
def test_generated_worlds_are_valid_and_repeatable(kind: str) -> None:
    for seed in range(6):
        data = gen.generate(seed, kind)
        w = world.parse(tomllib.loads(gen.to_toml(data)), f"<{kind}-{seed}>")  # the file round-trips
        assert gen.check(w) == [], (kind, seed)
        assert w.rooms and w.walls
        for d in w.doors:
            assert 0.9 - 1e-6 <= math.dist(d.a, d.b) <= 1.5 + 1e-6, "doors are 0.9-1.5 m"
        for m in w.movers:
            assert m.speed <= gen.TOP_SPEED + 1e-9, "no mover is faster than the robot"
        assert gen.generate(seed, kind) == data, "the same seed gives the same world"
    if kind in ("clutter", "mixed"):
        assert any(world.parse(gen.generate(s, kind)).movers for s in range(6)), "movers come"
    if kind == "crowd":
        assert all(len(world.parse(gen.generate(s, kind)).movers) >= 4 for s in range(6)), "a crowd comes"


def test_the_four_sweep_kinds_draw_the_worlds_every_sweep_has_measured() -> None:
    """The README's sweep numbers are for these worlds: a change to the generator that redraws them
    (a new kind's counts drawn among the old ones once did) would leave every figure unreproducible."""
    h = hashlib.sha256()
    for kind in gen.SWEEP_KINDS:
        for seed in (1, 2, 3):
            h.update(gen.to_toml(gen.generate(seed, kind)).encode())
    assert h.hexdigest()[:16] == "27507f5a06178b20"


@pytest.mark.parametrize("mirror", [False, True])
def test_a_turned_world_is_the_same_world_to_the_robot(mirror: bool) -> None:
    """Turned (and mirrored) the robot's sonars read the same ranges at the start (mirrored: the ring
    read the other way round), and the world is as valid: a sweep of turned worlds tests the robots,
    not a different floor plan."""
    for kind, seed in (("rooms", 2), ("corridors", 5), ("crowd", 1)):
        data = gen.generate(seed, kind)
        turned = world.parse(tomllib.loads(gen.to_toml(gen.turned(data, 2.2, mirror))))
        assert gen.check(turned) == [] and turned.name == f"gen-{kind}-{seed}-turned" + "-mirrored" * mirror
        assert all(abs(a[0] - b[0]) > 0.01 and abs(a[1] - b[1]) > 0.01 for a, b in turned.walls), "no wall on an axis"
        still = dict(data, mover=[])  # movers keep their outlines square to the axes: turned, they differ
        same, other = Simulator(world.parse(still)), Simulator(world.parse(gen.turned(still, 2.2, mirror)))
        expect, ranges = same.read().sonar or [], other.read().sonar or []
        assert len(ranges) == 12 and ranges == pytest.approx(expect[::-1] if mirror else expect, abs=2e-3), (kind, seed)
        assert other.clearance() == pytest.approx(same.clearance(), abs=1e-3)


def test_a_turned_or_mirrored_bench_draws_each_world_so_and_names_it_so(tmp_path: Path) -> None:
    kinds = gen.SWEEP_KINDS
    for turned, mirrored, suffix in (
        (True, False, "-turned"),
        (False, True, "-mirrored"),
        (True, True, "-turned-mirrored"),
    ):
        made = robustness.make_worlds(tmp_path / suffix, 4, 1, kinds, turned, mirrored)
        assert [Path(p).name for p, _, _ in made] == [
            f"gen-{k}-{s}{suffix}.toml" for k, s in zip(kinds, (1, 2, 3, 4), strict=True)
        ]
        angles = set()
        for p, _, _ in made:
            w = world.load(p)
            assert w.name == Path(p).stem and gen.check(w) == []
            assert ("Turned by" in w.description) == turned and w.description.lower().endswith("mirrored.") == mirrored
            angles.add(w.description.split("urned by ")[-1][:5])
        assert not turned or len(angles) == 4, "each world its own angle"
        again = robustness.make_worlds(tmp_path / "again" / suffix, 4, 1, kinds, turned, mirrored)
        assert [Path(p).read_text() for p, _, _ in again] == [Path(p).read_text() for p, _, _ in made]


def test_a_world_written_as_toml_keeps_any_description() -> None:
    """A description over lines, with quotes, a backslash and a degree sign is read back as written
    (a newline once made the file unreadable)."""
    data = gen.generate(1, "rooms")
    data["description"] = 'walls at 25°,\na "door" near a corner \\ and a tab\t'
    assert tomllib.loads(gen.to_toml(data))["description"] == data["description"]


def test_multi_room_kinds_have_rooms_joined_by_doors() -> None:
    for kind in ("rooms", "corridors"):
        counts = [len({r.name for r in world.parse(gen.generate(s, kind)).rooms}) for s in range(8)]
        assert min(counts) >= 2, (kind, counts)


def test_check_names_an_unreachable_room_and_a_start_in_a_wall() -> None:
    data = gen.generate(3, "rooms")
    sealed = dict(data, door=[], wall=data["wall"] + [{"points": d["points"]} for d in data["door"]])
    problems = gen.check(world.parse(sealed))
    assert any("cannot be reached" in p for p in problems), problems
    a = data["wall"][0]["points"][0]
    blocked = dict(data, start={"x": a[0], "y": a[1], "theta": 0.0})
    assert any("start" in p for p in gen.check(world.parse(blocked)))


def test_an_unknown_kind_is_a_config_error() -> None:
    from subsume.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown kind"):
        gen.generate(0, "maze")


def hall(mover_path: list[list[float]], speed: float = 0.3) -> world.World:
    return world.parse(
        {
            "start": {"x": 3.0, "y": 3.0, "theta": 0.0},
            "wall": [{"points": [[0, 0], [8, 0], [8, 6], [0, 6], [0, 0]]}],
            "mover": [{"size": [0.4, 0.4], "path": mover_path, "speed": speed}],
        }
    )


def run(sim: Simulator, seconds: float, v: float = 0.0) -> None:
    sim.command(v, 0.0)
    for i in range(round(seconds / sim.dt)):
        sim.step()
        if i % 5 == 4:
            sim.read()


def test_a_mover_hitting_a_robot_that_stands_still_is_its_own_kind_of_collision() -> None:
    sim = Simulator(hall([[6.0, 3.0], [1.0, 3.0]]))
    run(sim, 12.0)
    assert sim.collisions >= 1 and sim.track.collisions[0][3] == MOVER_INTO_STILL
    tr = sim.track
    rep = score.score(sim.world, {"t": tr.t, "x": tr.x, "y": tr.y, "collision_events": tr.collisions})
    assert rep["hits_standing"] == rep["collisions_by_kind"][MOVER_INTO_STILL] >= 1, "it stood: the issue's measure"


def test_a_hit_a_standing_robot_could_have_driven_out_of_has_ways_out() -> None:
    """A mover at 0.3 m/s down an empty hall at a robot standing: a second before, backing away at the
    base's 0.4 m/s, or turning off its lane, would have kept clear; the search finds such plans."""
    sim = Simulator(hall([[6.0, 3.0], [1.0, 3.0]]))
    run(sim, 12.0)
    tr = sim.track
    hit = tr.collisions[0][0]
    track = {"t": tr.t, "x": tr.x, "y": tr.y, "theta": tr.theta, "collision_events": tr.collisions}
    rep = score.score(sim.world, track)
    assert rep["hit_ways_out"] and rep["hit_ways_out"][0] > 0
    found = escape.search(sim.world, escape.state_at(track, hit - 1.0), hit + 1.0)  # type: ignore[arg-type]
    assert found.clearance > 0 and found.best[0] != 0.0  # it drives
    # without headings in the track (older runs) nothing is claimed
    assert score.score(sim.world, {**track, "theta": []})["hit_ways_out"] == [None]


def test_a_hit_in_a_pocket_just_wider_than_the_robot_has_no_way_out() -> None:
    """Walled in on three sides 5 cm off, a mover filling the open side: nothing the base could do a
    second before keeps it clear; the search says 0, so the hit is the world's, not the behaviour's."""
    w = world.parse(
        {
            "start": {"x": 3.0, "y": 3.0, "theta": 0.0},
            "wall": [
                {"points": [[0, 0], [8, 0], [8, 6], [0, 6], [0, 0]]},
                {"points": [[3.6, 2.7], [2.7, 2.7], [2.7, 3.3], [3.6, 3.3]]},
            ],
            "mover": [{"size": [0.4, 0.4], "path": [[6.0, 3.0], [2.0, 3.0]], "speed": 0.3}],
        }
    )
    sim = Simulator(w)
    run(sim, 12.0)
    tr = sim.track
    assert tr.collisions and tr.collisions[0][3] == MOVER_INTO_STILL
    hit = tr.collisions[0][0]
    track = {"t": tr.t, "x": tr.x, "y": tr.y, "theta": tr.theta}
    found = escape.search(w, escape.state_at(track, hit - 1.0), hit + 1.0)  # type: ignore[arg-type]
    assert found.ways_out == 0 and found.plans == 2500 and found.clearance <= 0


def test_the_bench_counts_the_hits_that_had_a_way_out_and_claims_nothing_for_older_rows() -> None:
    def row(hits: int, **extra: object) -> dict[str, object]:
        kinds = {"static": 0, "robot_into_mover": 0, "mover_fled": 0, "mover_hit": hits}
        return {"system": "explore", "collisions_by_kind": kinds, "longest_stall_s": 1.0, "rooms_visited": ["a"]} | {
            "coverage": 0.5,
            **extra,
        }

    s = robustness.summarise([row(2, hit_ways_out=[3, 0], hits_standing=1), row(0, hit_ways_out=[], hits_standing=0)])[
        "explore"
    ]
    assert s["hit_while_not_fleeing"] == 2 and s["hit_with_a_way_out"] == 1
    assert "(1 standing, 1 with a way out 1 s before)" in robustness.format_summary({"explore": s})
    older = robustness.summarise([row(2, hit_ways_out=[3, 0]), row(1)])["explore"]  # a row from before the search
    assert older["hit_with_a_way_out"] is None
    assert "with a way out" not in robustness.format_summary({"explore": older})


DASH = """
start = { x = 3.0, y = 3.0, theta = 0.0 }
[[wall]]
points = [[0, 0], [8, 0], [8, 6], [0, 6], [0, 0]]
[[mover]]
size = [0.4, 0.4]
path = [[3.0, 0.5], [3.0, 5.5]]
speed = 3.5
start = 2.0
"""


def test_sim_run_draws_the_ways_out_of_each_hit_beside_its_plot(procs: Procs, tmp_path: Path) -> None:
    """Level 0 standing where something dashes across at ten times its speed: hit before it could
    get away. The report counts the ways out of that hit a second before, and ``sim run`` draws the
    search beside the run's plot."""
    (tmp_path / "dash.toml").write_text(DASH)
    plot, rep = tmp_path / "run.png", tmp_path / "r.json"
    args = ("-s", "level0", "-w", str(tmp_path / "dash.toml"), "-d", "6", "--plot", str(plot), "--report", str(rep))
    done = procs.run("sim", "run", "--lockstep", *args)
    assert done.returncode == 0, done.stderr
    got = json.loads(rep.read_text())
    assert got["collisions_by_kind"]["mover_hit"] == got["hits_standing"] == 1
    assert len(got["hit_ways_out"]) == 1 and got["hit_ways_out"][0] > 0  # standing still was the mistake
    hits = tmp_path / "run-hits.png"
    assert hits.stat().st_size > 10_000 and f"hits:      {hits}" in done.stdout
    # a run with no such hit draws none
    quiet = tmp_path / "quiet.png"
    done = procs.run("sim", "run", "--lockstep", "-s", "level0", "-w", "suite", "-d", "2", "--plot", str(quiet))
    assert done.returncode == 0 and quiet.exists(), done.stderr
    assert "hits:" not in done.stdout and not (tmp_path / "quiet-hits.png").exists()


def test_a_robot_backing_away_from_a_faster_mover_was_fleeing() -> None:
    sim = Simulator(hall([[6.0, 3.0], [0.5, 3.0]], speed=0.35))
    run(sim, 4.0)
    run(sim, 10.0, v=-0.15)  # getting away, too slowly
    assert sim.collisions >= 1 and sim.track.collisions[0][3] == MOVER_INTO_FLEEING
    assert sim.track.collisions[0][4] == pytest.approx(0.15, abs=0.03)  # its speed at the hit: not standing


def test_driving_into_a_wall_is_static_and_a_stall_is_measured() -> None:
    w = world.parse(
        {"start": {"x": 1.0, "y": 1.0, "theta": 0.0}, "wall": [{"points": [[0, 0], [3, 0], [3, 2], [0, 2], [0, 0]]}]}
    )
    sim = Simulator(w)
    run(sim, 10.0, v=0.3)  # 1.6 m to the wall at 0.3 m/s: stuck against it for the rest
    assert sim.track.collisions[0][3] == STATIC
    tr = sim.track
    rep = score.score(
        w, {"t": tr.t, "x": tr.x, "y": tr.y, "clearance": tr.clearance, "collision_events": tr.collisions}
    )
    assert rep["collisions_by_kind"][STATIC] == 1
    assert 3.0 < rep["longest_stall_s"] < 5.0


def test_circling_on_one_spot_is_no_stall_but_is_confinement() -> None:
    """Progress by the stall's measure (0.1 m), none by the confinement's (1 m): a robot circling a
    0.4 m circle for 100 s, then leaving."""
    w = world.parse({"start": {"x": 1.0, "y": 1.0, "theta": 0.0}, "wall": [{"points": [[0, 0], [9, 0]]}]})
    ts = [0.05 * k for k in range(2400)]
    xs = [1.0 + 0.4 * math.sin(0.75 * min(t, 100)) + 0.3 * max(0.0, t - 100) for t in ts]
    ys = [1.4 - 0.4 * math.cos(0.75 * min(t, 100)) for t in ts]
    rep = score.score(w, {"t": ts, "x": xs, "y": ys})
    assert rep["longest_stall_s"] < 2.0
    assert 99.0 < rep["longest_confined_s"] < 105.0


def test_sim_gen_writes_a_world_sim_run_can_read(procs: Procs, tmp_path: Path) -> None:
    out = tmp_path / "w.toml"
    r = procs.run("sim", "gen", "--seed", "7", "--kind", "corridors", "-o", str(out), "--plot", str(tmp_path / "w.png"))
    assert r.returncode == 0, r.stderr
    assert world.load(str(out)).name == "gen-corridors-7" and (tmp_path / "w.png").stat().st_size > 5000
    r = procs.run("sim", "gen", "--seed", "7", "--kind", "corridors", "--turn", "30", "--mirror", "-o", str(out))
    assert r.returncode == 0 and "Turned by 0.524 rad, mirrored." in r.stdout, r.stdout + r.stderr
    assert world.load(str(out)).name == "gen-corridors-7-turned-mirrored"
    r = procs.run("sim", "gen", "--kind", "maze", "-o", str(out))
    assert r.returncode == 2 and "unknown kind" in r.stderr


def test_a_lockstep_bench_with_latency_or_another_sample_keeps_its_runs_apart(procs: Procs, tmp_path: Path) -> None:
    args = ["sim", "bench", "--systems", "level0", "--worlds", "1", "--duration", "5", "-o", str(tmp_path)]
    r = procs.run(*args, "--latency", "0.02")
    assert r.returncode == 2 and "--latency is for --lockstep" in r.stderr
    assert procs.run(*args, "--lockstep", "--latency", "2").returncode == 2
    assert procs.run(*args, "--lockstep").returncode == 0
    assert procs.run(*args, "--lockstep", "--latency", "0.02").returncode == 0
    assert procs.run(*args, "--lockstep", "--sample", "2").returncode == 0
    keys = [json.loads(line)["key"] for line in (tmp_path / "runs.jsonl").read_text().splitlines()]
    assert keys == [
        "lockstep:level0:gen-rooms-1:1:5",
        "lockstep:level0:gen-rooms-1:1:5:latency=0.02",
        "lockstep:level0:gen-rooms-1:2001:5",  # the same world, another seed
    ]


def test_bench_results_compared_pool_their_samples_and_show_each(procs: Procs, tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    for out, sample in ((a, "0"), (b, "1")):
        args = ["sim", "bench", "--systems", "level0", "--worlds", "2", "--duration", "5", "--lockstep"]
        done = procs.run(*args, "--sample", sample, "-o", str(out))
        assert done.returncode == 0
    # the bench names its worst run as a command that runs it again: the same run, recorded
    again = next(line for line in done.stdout.splitlines() if line.startswith("the worst, again and recorded: "))
    cmd = again.split("subsume ", 1)[1].split()
    assert cmd[:3] == ["sim", "run", "--lockstep"] and cmd[-2:] == ["--record", "worst.mcap"]
    rep, mcap = tmp_path / "again.json", tmp_path / "worst.mcap"
    r = procs.run(*cmd[:-1], str(mcap), "--report", str(rep), "--plot", "")
    assert r.returncode == 0, r.stderr
    world = cmd[cmd.index("-w") + 1]
    row = next(json.loads(x) for x in (b / "runs.jsonl").read_text().splitlines() if json.loads(x)["world"] == world)
    got = json.loads(rep.read_text())
    assert (got["path_length_m"], got["collisions"]) == (row["path_length_m"], row["collisions"])
    assert mcap.stat().st_size > 10_000
    png = tmp_path / "cmp.png"
    r = procs.run("sim", "compare", f"both={a}+{b}", str(a), "--plot", str(png))
    assert r.returncode == 0, r.stderr
    both = next(line for line in r.stdout.splitlines() if line.startswith("| both |"))
    cells = [c.strip() for c in both.strip("|").split("|")]
    assert cells[1:4] == ["`level0`", "2", "0/2 (0 %): 0, 0"]  # one multi-room world in each sample, pooled
    pooled, each = cells[4].split(" %: ")  # coverage: pooled, then each sample's
    assert float(pooled) >= 0 and len(each.split(", ")) == 2
    assert any(line.startswith(f"| {a} | `level0` | 1 |") for line in r.stdout.splitlines())
    assert png.stat().st_size > 10_000
    r = procs.run("sim", "compare", f"x={a}+{tmp_path / 'none'}")
    assert r.returncode == 2 and f"{tmp_path / 'none'}: not a bench folder" in r.stderr


def test_a_comparison_of_halls_of_one_room_shows_no_rooms_figure() -> None:
    """Crowds are halls of one room: '0/0 (0 %)' of a second room there, or a rooms panel of zeros,
    would read as a robot that never left its room."""
    hall = {
        "group": "crowd", "system": "doors", "samples": 2, "runs": 200, "reached_2_rooms": 0,
        "multi_room_worlds": 0, "rooms_per_sample": [0, 0], "multi_per_sample": [0, 0],
        "runs_per_sample": [100, 100], "hit_while_not_fleeing": 3, "hits_per_sample": [1, 2],
        "hit_while_fleeing": 0, "static_collisions": 0, "longest_stall_s": 12.0, "mean_coverage": 0.5,
        "coverage_per_sample": [0.5, 0.5],
    }  # fmt: skip
    rooms = dict(hall, group="sweep", reached_2_rooms=70, multi_room_worlds=74, rooms_per_sample=[70], samples=1)
    rooms.update(multi_per_sample=[74], runs_per_sample=[100], hits_per_sample=[1], coverage_per_sample=[0.5])
    lines = robustness.markdown_comparison([hall, rooms]).splitlines()
    assert "| crowd | `doors` | 2 | no multi-room world | 50 %: 50, 50 | 3 (1, 2) |" in lines[2]
    assert "| sweep | `doors` | 1 | 70/74 (95 %) |" in lines[3]
    assert "% of multi-room worlds: a 2nd room" not in robustness.panels([hall])
    assert robustness.panels([hall, rooms])[0] == "% of multi-room worlds: a 2nd room"


@pytest.mark.timeout(600)
def test_a_small_robustness_bench_has_no_static_collision_and_no_long_stall(procs: Procs, tmp_path: Path) -> None:
    """6 generated worlds x 2 systems x 2 sim-minutes in lock step; then resumed, it runs nothing again."""
    args = ["sim", "bench", "--lockstep", "--worlds", "6", "--duration", "120", "-o", str(tmp_path), "--check"]
    r = procs.run(*args, timeout=580)
    assert r.returncode == 0, r.stdout + r.stderr
    rows = json.loads((tmp_path / "runs.json").read_text())
    assert len(rows) == 12 and not any("error" in row for row in rows)
    assert all(row["collisions_static"] == 0 and row["longest_stall_s"] <= 60 for row in rows)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary) == {"explore", "doors"} and (tmp_path / "worst.png").stat().st_size > 10_000
    assert "runs.csv" in {p.name for p in tmp_path.iterdir()}
    before = (tmp_path / "runs.jsonl").read_text()
    r = procs.run(*args, timeout=120)
    assert r.returncode == 0 and (tmp_path / "runs.jsonl").read_text() == before, "resumed: nothing ran twice"


def test_a_bench_of_ones_own_worlds_runs_each_with_every_seed_and_refuses_a_bad_one(
    procs: Procs, tmp_path: Path
) -> None:
    """`--world` twice, `--seeds 2`: four runs of each system, named by the world; a world whose start
    is in a crate exits 2 naming it, before anything runs."""
    room = tmp_path / "room.toml"
    room.write_text("start = { x = 1, y = 1 }\n[[wall]]\npoints = [[0, 0], [4, 0], [4, 3], [0, 3], [0, 0]]\n")
    out = tmp_path / "out"
    r = procs.run(
        "sim", "bench", "--lockstep", "--systems", "wander", "-w", str(room), "-w", "hexagons",
        "--seeds", "2", "--duration", "20", "-o", str(out), timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    rows = json.loads((out / "runs.json").read_text())
    assert sorted((Path(row["world"]).stem, row["seed"]) for row in rows) == [
        ("hexagons", 1), ("hexagons", 2), ("room", 1), ("room", 2),
    ]  # fmt: skip
    assert all(row["kind"] == "own" and row["coverage"] > 0 for row in rows), "no rooms named: the reachable floor"
    crate = tmp_path / "crate.toml"
    crate.write_text(room.read_text() + "[[box]]\ncenter = [1.2, 1]\nsize = [0.5, 0.5]\n")
    r = procs.run("sim", "bench", "--lockstep", "-w", str(crate), "-o", str(tmp_path / "bad"), timeout=60)
    assert r.returncode == 2 and str(crate) in r.stderr and "box[0]" in r.stderr, r.stderr
    assert not (tmp_path / "bad" / "runs.jsonl").exists()
    for mode in (["--lockstep"], []):  # `sim run` too, with processes before starting any
        r = procs.run(
            "sim", "run", *mode, "-w", str(crate), "-d", "5", "--report", str(tmp_path / "r.json"), timeout=60
        )
        assert r.returncode == 2 and f"{crate}: start:" in r.stderr, r.stderr


def test_a_process_bench_told_to_stop_takes_its_run_down_and_keeps_nothing_half_done(
    procs: Procs, tmp_path: Path
) -> None:
    """SIGTERM to `sim bench` while a run's processes are up: every one of them goes (the leak check
    of every test sees to it), no row is kept for the cut run, and the exit says how to resume."""
    import signal
    import time

    from conftest import tagged_pids

    p = procs.start(
        "sim", "bench", "--systems", "wander", "--worlds", "1", "--duration", "300", "-o", str(tmp_path), capture=True
    )

    def modules_up() -> bool:
        for pid in tagged_pids():
            try:
                if b"node" in Path(f"/proc/{pid}/cmdline").read_bytes():
                    return True
            except OSError:
                continue  # gone meanwhile
        return False

    deadline = time.monotonic() + 60
    while not modules_up():
        assert time.monotonic() < deadline and p.poll() is None, "the bench's run never started its modules"
        time.sleep(0.1)  # polling /proc for the run's processes: nothing to await
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and b"0 of 1 runs kept" in err and b"resumes" in err, err
    log = tmp_path / "runs.jsonl"
    assert not log.exists() or log.read_text() == ""


def test_a_parallel_bench_told_to_stop_ends_its_workers_at_once(procs: Procs, tmp_path: Path) -> None:
    """SIGTERM to a lock-step bench running two runs at once: the workers are ended mid-run (they
    used to run on through the queued runs), the exit says how to resume, and nothing is left running."""
    import signal
    import time

    from conftest import tagged_pids

    args = ("sim", "bench", "--systems", "wander", "--worlds", "6", "--duration", "600", "--lockstep")
    p = procs.start(*args, "--jobs", "2", "-o", str(tmp_path), capture=True)

    def workers() -> int:  # the bench's helpers, whatever they are: every tagged process but the bench
        return len([pid for pid in tagged_pids() if pid != p.pid])

    deadline = time.monotonic() + 60
    while workers() < 2:
        assert time.monotonic() < deadline and p.poll() is None, "the bench never started its workers"
        time.sleep(0.1)  # polling /proc for the workers: nothing to await
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=20)  # six runs of ~8 s each on two workers: the old pool ran them all
    assert p.returncode == 130 and b"runs kept" in err and b"resumes" in err, err
    assert workers() == 0
