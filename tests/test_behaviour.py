"""The paper's robots, measured in the simulator.

Most runs use the lock-step executor (the same modules, wiring and mediation logic in one process,
no latency) so that sim-minutes and several seeds fit in a test run; the last tests run the real
thing — every module its own process on Zenoh — for shorter runs.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import ROOT, Inbox, Procs, wait_listening
from test_runtime import wait_alive

from subsume import wiring
from subsume.bus import keys
from subsume.hardware.simbase import sim_base
from subsume.lockstep import Lockstep
from subsume.sim import score, world


def run(system: str, world_name: str, seconds: float, seed: int, **params: dict[str, object]) -> tuple[Lockstep, dict]:
    s = wiring.load(system)
    for mod, p in params.items():
        s.modules[mod].params.update(p)
    if "wander" in s.modules:
        s.modules["wander"].params.setdefault("seed", seed)
    w = world.load(world_name)
    L = Lockstep(s, sim_base(w, seed=seed))
    L.run(seconds)
    return L, report(L)


def report(L: Lockstep) -> dict:
    sim = L.base.sim
    tr = sim.track
    return score.score(sim.world, {"x": tr.x, "y": tr.y, "clearance": tr.clearance, "collisions": sim.collisions})


@pytest.mark.parametrize("seed", range(3))
def test_level0_flees_an_obstacle_coming_at_it_and_never_collides(seed: int) -> None:
    L, rep = run("level0", "flee", 60.0, seed)
    assert rep["collisions"] == 0
    assert rep["path_length_m"] > 0.5, "it fled"
    # the box ends 3.5 m from the west wall along y = 0.9: the robot is not in its way
    x, y, _ = L.base.sim.pose
    assert not (x > 3.2 and y < 1.5)


def test_lockstep_latency_delays_every_message_by_that_much_and_level0_still_flees() -> None:
    """With latency, each message lands that long after it was sent (sensor frames, the modules'
    outputs, motor commands alike); level 0 keeps its promise with 40 ms per hop."""
    sent: list[float] = []
    landed: list[float] = []
    L = Lockstep(wiring.load("level0"), sim_base(world.load("flee"), seed=0), latency=0.04)
    L.taps.append(lambda t, src, _msg, _h: sent.append(t) if src == "runaway.heading" else None)

    def watch(L: Lockstep) -> None:
        at = L.t - L.insts["turn"].ports.age("heading", L.t)  # when TURN's heading register was last filled
        if math.isfinite(at) and (not landed or at != landed[-1]):
            landed.append(at)

    L.run(60.0, watch)
    assert sent, "RUNAWAY fled"
    lags = [at - max(t for t in sent if t <= at + 1e-9 - 0.04) for at in landed]
    assert all(lag == pytest.approx(0.04, abs=1e-6) for lag in lags), lags[:5]
    assert report(L)["collisions"] == 0
    plain = Lockstep(wiring.load("level0"), sim_base(world.load("flee"), seed=0))
    plain.run(60.0)
    assert L.base.sim.pose != plain.base.sim.pose  # the latency changed the run


@pytest.mark.parametrize("seed", range(3))
def test_an_obstacle_jumping_into_the_path_halts_forward_motion_then_the_robot_turns_away(seed: int) -> None:
    s = wiring.load("wander")
    s.modules["wander"].params.update(spread=0.0, period=30.0)  # drive straight east
    L = Lockstep(s, sim_base(world.load("jump"), seed=seed))
    halts: list[tuple[float, float]] = []
    L.taps.append(
        lambda t, src, m, _h: (
            halts.append((t, L.base.sim.track.clearance[-1])) if src == "collide.halt" and m.active else None
        )
    )  # type: ignore[attr-defined]
    L.run(15.0)
    rep = report(L)
    assert rep["collisions"] == 0
    sim = L.base.sim
    if halts:  # when the box lands in front: stopped short of it
        assert halts[0][1] > 0.1
    # and then it got away from the box: turned round or backed off, tail first
    assert sim.pose[0] < 3.0


@pytest.mark.timeout(600)
def test_wander_explores_the_suite_for_10_minutes_without_collision() -> None:
    """Level 1 has no goal: getting up the corridor is a random walk, each of WANDER's headings
    held for its leg and steered round the walls by AVOID. 0 collisions in every seed, out of the
    corridor in nearly all (8 of these 8 do in 10 sim-minutes, and 16 of seeds 0-15; 6 of 8 did when
    AVOID steered only where each leg began, and then only with the help of the sonar's noise)."""
    left = 0
    for seed in range(8):
        _, rep = run("wander", "suite", 600.0, seed)
        assert rep["collisions"] == 0, seed
        assert rep["rooms_visited"][0] == "corridor"
        left += len(rep["rooms_visited"]) >= 2
    assert left >= 7, "it leaves its start room"


@pytest.mark.timeout(300)
def test_level2_finds_freeways_and_travels_them() -> None:
    s = wiring.load("explore")
    s.modules["wander"].params["seed"] = 1
    L = Lockstep(s, sim_base(world.load("suite"), seed=1))
    seen: dict[str, int] = {}
    L.taps.append(lambda t, src, m, _h: seen.__setitem__(src, seen.get(src, 0) + 1))
    L.run(600.0)
    rep = report(L)
    assert rep["collisions"] == 0
    assert seen.get("look.goal", 0) >= 3, "LOOK found freeways"
    assert seen.get("pathplan.attract", 0) >= 20, "PATHPLAN drove to them"
    assert seen.get("pathplan.done", 0) >= 1, "and reached at least one"
    assert "large" in rep["rooms_visited"]


def test_degradation_kill_and_revive_layers_mid_run() -> None:
    s = wiring.load("explore")
    s.modules["wander"].params["seed"] = 2
    L = Lockstep(s, sim_base(world.load("suite"), seed=2))
    heard: list[tuple[float, str]] = []
    L.taps.append(lambda t, src, m, _h: heard.append((t, src)))
    L.run(120.0)
    level2 = [m for m, spec in s.modules.items() if spec.layer == "explore"]
    for m in level2:
        L.kill(m)
    L.run(240.0)  # level 2 gone: wandering resumes
    assert any(src == "avoid.heading" and 120 < t < 240 for t, src in heard)
    for m in ("wander", "avoid"):
        L.kill(m)
    L.run(360.0)  # only level 0: RUNAWAY alone keeps it safe
    assert not any(src in ("avoid.heading", "wander.attract") and 241 < t < 360 for t, src in heard)
    for m in ["wander", "avoid", *level2]:
        L.revive(m)
    L.run(480.0)  # restarted, they take over again
    assert any(src == "avoid.heading" and t > 360 for t, src in heard)
    assert any(src == "look.goal" and t > 360 for t, src in heard) or any(
        src == "whenlook.look" and t > 360 for t, src in heard
    )
    assert report(L)["collisions"] == 0


def test_a_robot_whose_collide_is_gone_drives_no_further_until_it_is_back() -> None:
    """COLLIDE is what guards FORWARD's motion: with it killed (or frozen) the robot may turn but not
    travel, from half a second after its last word until it speaks again; then it goes on."""
    s = wiring.load("explore")
    s.modules["wander"].params["seed"] = 1
    L = Lockstep(s, sim_base(world.load("suite"), seed=1))
    tr = L.base.sim.track
    L.run(30.0)
    L.kill("collide")
    L.run(31.0)
    k = len(tr.x)
    L.run(90.0)
    assert max(math.dist((tr.x[k], tr.y[k]), p) for p in zip(tr.x[k:], tr.y[k:], strict=True)) < 0.02
    L.revive("collide")
    L.run(150.0)
    assert math.dist((tr.x[k], tr.y[k]), (tr.x[-1], tr.y[-1])) > 0.5
    assert report(L)["collisions"] == 0


def test_wall_following_settles_at_a_distance_set_by_walls_strength() -> None:
    """The normal components cancel at one distance: it settles, and a stronger WALL holds it closer."""
    sys.path.insert(0, str(ROOT))
    from benchmarks.wall_study import settle

    near_mean, near_std = settle(strength=2.0, distance=0.3)
    far_mean, far_std = settle(strength=0.6, distance=0.3)
    farther_mean, _ = settle(strength=1.0, distance=0.6)
    nearer_mean, _ = settle(strength=1.0, distance=0.2)
    assert near_std < 0.08 and far_std < 0.08  # it holds the wall: a few cm of sway at 0.6-0.8 m
    assert 0.3 < near_mean < far_mean - 0.1 < 2.0
    assert nearer_mean < farther_mean - 0.1  # and WALL's own distance moves it too


@pytest.mark.timeout(600)
def test_the_wall_hugging_robot_goes_through_doors_into_most_rooms() -> None:
    """Over 20 sim-minutes in the suite: at least 3 of its 4 rooms in at least 4 of 5 seeds, no collision."""
    good = 0
    for seed in range(5):
        _, rep = run("doors", "suite", 1200.0, seed)
        assert rep["collisions"] == 0, seed
        rooms = set(rep["rooms_visited"]) - {"corridor"}
        good += len(rooms) >= 3
        assert rep["door_passages"] >= 2, seed
    assert good >= 4


@pytest.mark.timeout(600)
def test_the_floor_plans_issue_13_complained_of() -> None:
    """The issue's three complaints, as read here (``sim/worlds``), 10 sim-minutes as the bench runs
    them: the wanderer stood still while a cart ran into it, the wall-hugger stayed in its second room,
    the wall-hugger shuttled in the first arm of an L-shaped hall. Three seeds each."""
    from subsume import robustness

    def runs(system: str, name: str) -> list[dict]:
        rows = [robustness.run_job(robustness.Job(system, name, "shipped", seed, 600.0)) for seed in range(3)]
        for r in rows:
            assert "error" not in r, r.get("error")
            assert r["collisions_by_kind"]["static"] == 0 and r["longest_stall_s"] <= 60.0, r["key"]
        return rows

    for r in runs("wander", "storeroom"):
        assert r["collisions"] == 0, (r["key"], r["collisions_by_kind"])  # not even while fleeing
    row = runs("doors", "rooms-in-a-row")
    assert all(len(r["rooms_visited"]) >= 2 for r in row) and sum("third" in r["rooms_visited"] for r in row) >= 2
    hall = runs("doors", "l-hall")
    assert all(len(r["rooms_visited"]) >= 2 for r in hall)  # out of the hall, through a door
    assert sum("room-b" in r["rooms_visited"] for r in hall) >= 2, "seldom followed the wall round the bend"


@pytest.mark.timeout(300)
@pytest.mark.parametrize("system", ["doors", "explore"])
def test_a_floor_plan_unlike_the_generators_hexagons(system: str) -> None:
    """Two hexagonal rooms (120° corners, a door in a side at 60° to the axes, a pillar at 45°): no
    wall or corner is square (every one of the generator's is). Both robots, as benchmarks/probes.py
    runs them (seeds 1-3): never into anything, never stalled, and through the door every time."""
    from subsume import robustness

    for seed in (1, 2, 3):
        r = robustness.run_job(robustness.Job(system, "hexagons", "probe", seed, 600.0))
        assert "error" not in r, r.get("error")
        assert r["collisions"] == 0 and r["longest_stall_s"] <= 60.0, (r["key"], r["collisions_by_kind"])
        assert set(r["rooms_visited"]) == {"a", "b"}, r["key"]


@pytest.mark.parametrize("system", ["level0", "wander"])
def test_a_robot_started_in_a_nook_a_little_wider_than_itself_gets_out(system: str) -> None:
    """nook: 0.75 m wide, the robot facing its end. Turned across it, every end was halted and only
    one sonar saw out of the mouth: fleeing along the force, it stood there for the whole run. (Not a
    shipped world: its start is nearer the walls than a fair world's, ``sim.gen.check``.)"""
    from subsume import robustness

    nook = str(Path(__file__).parent / "data" / "nook.toml")
    for seed in (1, 2, 3):
        r = robustness.run_job(robustness.Job(system, nook, "own", seed, 60.0))
        assert "error" not in r, r.get("error")
        assert r["collisions"] == 0 and "west" in r["rooms_visited"], (r["key"], r["rooms_visited"])


@pytest.mark.timeout(300)
def test_the_wall_hugger_goes_down_a_corridor_1_2_m_wide() -> None:
    """zigzag's corridor is 1.2 m wide (the generator's narrowest) with two 45° bends. At its mouth the
    walls 0.4 m either side summed to RUNAWAY's threshold, pointing out, and the wall-hugger fled back
    from it in every run; AVOID now lets still walls beside an open way only steer it (seeds 1-3, as
    benchmarks/probes.py runs them)."""
    from subsume import robustness

    runs = [robustness.run_job(robustness.Job("doors", "zigzag", "probe", seed, 600.0)) for seed in (1, 2, 3)]
    for r in runs:
        assert "error" not in r, r.get("error")
        assert r["collisions"] == 0 and r["longest_stall_s"] <= 60.0, (r["key"], r["collisions_by_kind"])
        assert "corridor" in r["rooms_visited"], r["key"]
    assert sum("b" in r["rooms_visited"] for r in runs) >= 2, "seldom through to the far room"


def test_wall_robot_degrades_kill_doors_then_wall() -> None:
    """Kill level 2 (DOOR, SEEK, ...): plain wall following resumes. Kill WALL: level 0 keeps it safe."""
    s = wiring.load("doors")
    L = Lockstep(s, sim_base(world.load("suite"), seed=1))
    heard: list[tuple[float, str]] = []
    L.taps.append(lambda t, src, m, _h: heard.append((t, src)))
    L.run(200.0)
    assert any(src == "seek.attract" for _, src in heard)
    for m in ("door", "integrate", "seek", "giveup"):
        L.kill(m)
    L.run(400.0)
    late = [src for t, src in heard if 201 < t < 400]
    assert "wall.attract" in late and "avoid.heading" in late and "seek.attract" not in late
    x0 = L.base.sim.track.x[-1]
    L.kill("wall")
    L.run(600.0)
    last = [src for t, src in heard if t > 401]
    assert "avoid.heading" not in last  # nothing attracts AVOID any more: only level 0 acts
    assert report(L)["collisions"] == 0
    assert abs(L.base.sim.track.x[-1] - x0) < 2.0  # level 0 alone does not wander off


# -- the real thing: every module its own process ---------------------------------------------------


def sim_run(procs: Procs, tmp: Path, *args: str) -> dict:
    # the launcher brings its own embedded router, on the port this test owns
    r = procs.run(
        "sim",
        "run",
        "--report",
        str(tmp / "r.json"),
        "--plot",
        str(tmp / "r.png"),
        "--router-port",
        str(procs.port),
        *args,
        timeout=240,
        env={"SUBSUME_ZENOH_CONNECT": ""},
    )
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads((tmp / "r.json").read_text())


def test_sim_run_with_every_module_a_process_recorded(procs: Procs, tmp_path: Path) -> None:
    # at speed 2 the adapter's 0.3 s watchdog (bus time) is 150 ms of wall time: at 4 it was 75 ms, and a
    # process delayed that long on 2 busy cores, while TURN steers the whole way, counted as a fault
    run = tmp_path / "run.mcap"
    logs = tmp_path / "logs"
    args = ("--system", "explore", "--duration", "60", "--speed", "2", "--seed", "1", "--record", str(run))
    rep = sim_run(procs, tmp_path, *args, "--logs", str(logs))
    assert rep["collisions"] == 0
    assert rep["sim_time_s"] >= 59.9
    assert len(rep["modules_alive_at_end"]) == 15  # 14 modules and the mediator (the adapter ended the run)
    assert rep["path_length_m"] > 1.0
    assert (tmp_path / "r.png").stat().st_size > 10_000
    assert rep["watchdog_stops"] == 0 and rep["quiet_ends"] > 0, "TURN and FORWARD end quietly: no fault"
    for field in ("min_clearance_m", "rooms_visited", "door_passages", "coverage", "wall_time_s", "commands_clamped"):
        assert field in rep
    # --record: a recorder started before the modules kept the run, and says which system and world
    said = (logs / "recorder.log").read_text()[-2000:]
    assert rep["exit_codes"]["recorder"] == 0, f"the recorder ended {rep['exit_codes']['recorder']}:\n{said}"
    info = procs.run("info", str(run))
    head = info.stdout.split("\n", 1)[0]
    assert info.returncode == 0 and "cut short" not in head, f"{head}\nthe recorder said:\n{said}"
    # each module's runner journaled its steps: every one, run alone on what it had, says what it said
    r = procs.run("replay", str(run), "--into", "turn")
    assert r.returncode == 0 and "as its journal says" in r.stdout and "exactly" in r.stdout, r.stdout
    from subsume import record, replay, wiring

    messages, _ = record.read(run)
    system = wiring.load("explore")
    spoke = set()
    for module in system.modules:
        if module != wiring.ROBOT:
            rep = replay.into(messages, system, module)
            assert rep.journaled and rep.same and rep.missing == 0, (module, rep)
            if sum(rep.matched.values()) > 0:
                spoke.add(module)
    # the ones that act all the time had outputs to compare (COLLIDE, GIVE-UP ... may have had none, and
    # PATHPLAN speaks only once INTEGRATE has a goal, which a minute at 2x did not always bring)
    assert {"feelforce", "turn", "forward", "wander", "avoid", "freespace", "status"} <= spoke, spoke
    r = procs.run("plot", str(run), "-o", str(tmp_path / "run.png"))  # the world from the recording
    assert r.returncode == 0 and "(ground truth)" in r.stdout, r.stdout + r.stderr


def test_killing_layers_of_a_running_robot_degrades_gracefully(procs: Procs, tmp_path: Path) -> None:
    """SIGKILL WANDER and AVOID mid-run: level 0 keeps the robot safe; the run completes."""
    cmd = [
        sys.executable,
        "-m",
        "subsume",
        "sim",
        "run",
        "--system",
        "explore",
        "--duration",
        "90",
        "--speed",
        "3",
        "--seed",
        "3",
        "--report",
        str(tmp_path / "r.json"),
        "--plot",
        "",
        "--router-port",
        str(procs.port),
    ]
    runner = subprocess.Popen(
        cmd,
        env={**procs.env, "SUBSUME_ZENOH_CONNECT": ""},
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    procs.procs.append(runner)
    from subsume.bus.config import BusSettings
    from subsume.bus.session import Bus

    wait_listening(procs.port, 30.0)  # the launcher's router comes up first
    bus = Bus.open(BusSettings(mode="client", connect=[procs.endpoint]))
    try:
        assert wait_alive(bus, "robot", 60)
        turns = Inbox()
        bus.subscribe(keys.mediated("robot", "turn", "heading"), turns)
        assert turns.wait(lambda items: any(h.src == "avoid" for _, h, _ in items), 60)  # type: ignore[attr-defined]
        for m in ("avoid", "wander"):
            r = procs.run("kill", m, "--signal", "KILL")
            assert r.returncode == 0, r.stderr
        n = len(turns.items)
        # after the kill only RUNAWAY's headings reach TURN (if anything comes too close)
        turns.wait(lambda items: len(items) > n + 3, 10)
        later = [h.src for _, h, _ in turns.items[n + 1 :]]  # type: ignore[attr-defined]
        assert "avoid" not in later
    finally:
        bus.close()
    assert runner.wait(200) == 0, runner.stderr.read().decode()[-2000:] if runner.stderr else ""
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["collisions"] == 0
    assert "avoid" not in rep["modules_alive_at_end"] and "wander" not in rep["modules_alive_at_end"]
    assert "turn" in rep["modules_alive_at_end"]


def start_launcher(procs: Procs, *args: str) -> tuple[subprocess.Popen[bytes], object]:
    """Start ``subsume ARGS`` (which brings its own router on procs.port) and join its bus."""
    from subsume.bus.config import BusSettings
    from subsume.bus.session import Bus

    p = subprocess.Popen(
        [sys.executable, "-m", "subsume", *args, "--router-port", str(procs.port)],
        env={**procs.env, "SUBSUME_ZENOH_CONNECT": ""},
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    procs.procs.append(p)
    wait_listening(procs.port, 30.0)
    return p, Bus.open(BusSettings(mode="client", connect=[procs.endpoint]))


def test_a_layer_attached_to_a_running_robot_and_taken_down_again(procs: Procs, tmp_path: Path) -> None:
    """The paper's incremental construction, live: level 0 runs; the wander layer is added without
    restarting anything below; taken down, the wires it suppressed revert to level 0."""
    env = {**procs.env, "SUBSUME_ZENOH_CONNECT": ""}
    base, bus = start_launcher(procs, "up", "level0", "--world", "office")
    try:
        assert wait_alive(bus, "robot", 60)
        pids_before = {n: p.status.pid for n, p in _ps(bus).items() if p.status}  # type: ignore[union-attr]
        layer = subprocess.Popen(
            [sys.executable, "-m", "subsume", "up", "wander", "--attach", "--router-port", str(procs.port)],
            env=env,
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        procs.procs.append(layer)
        assert wait_alive(bus, "avoid", 60) and wait_alive(bus, "wander", 60)
        heads = Inbox()
        bus.subscribe(keys.mediated("robot", "turn", "heading"), heads)
        assert heads.wait(lambda items: any(h.src == "avoid" for _, h, _ in items), 30)  # type: ignore[attr-defined]
        after = {n: p.status.pid for n, p in _ps(bus).items() if p.status}  # type: ignore[union-attr]
        for name in ("turn", "runaway", "feelforce", "mediator@robot", "robot"):
            assert after[name] == pids_before[name], f"{name} was restarted"
        r = procs.run("down", "wander", "--router-port", str(procs.port), env={"SUBSUME_ZENOH_CONNECT": ""})
        assert r.returncode == 0, r.stderr
        assert "avoid" in r.stdout and "wander" in r.stdout
        assert layer.wait(20) in (0, 1)  # its children were stopped under it
        r = procs.run("wires", env={"SUBSUME_ZENOH_CONNECT": procs.endpoint})
        assert "turn.heading" not in r.stdout  # nothing left to mediate: TURN listens to RUNAWAY again
    finally:
        bus.close()
    procs.stop(base, signal.SIGINT, timeout=20)


def _ps(bus: object) -> dict:
    from subsume.cli.inspect import snapshot

    return snapshot(bus, "robot", 0.5)[0]


def _moves_again(track: dict, still: float = 0.02, still_w: float = 0.05, rest: float = 1.0) -> list[float]:
    """Sim times at which the robot starts moving (driving or turning) after standing still for ``rest``
    seconds or more. A turn in place is moving: it starts when WANDER's timer fires, and how long it
    lasts depends on the pose, which latency at 8x bends (counted as standing, a 0.6 s turn at one
    speed and none at the other once put the start 0.6 s apart)."""
    t, x, y, th = track["t"], track["x"], track["y"], track["theta"]
    out, since = [], None
    for i in range(1, len(t)):
        dt = t[i] - t[i - 1]
        turned = abs(math.remainder(th[i] - th[i - 1], math.tau))
        moving = math.dist((x[i], y[i]), (x[i - 1], y[i - 1])) > still * dt or turned > still_w * dt
        if not moving and since is None:
            since = t[i - 1]
        elif moving and since is not None:
            if t[i - 1] - since >= rest:
                out.append(t[i - 1])
            since = None
    return out


def test_the_same_system_behaves_alike_at_two_simulation_speeds(procs: Procs, tmp_path: Path) -> None:
    """Every timer runs on the bus clock (sim time): at speed 2 and at speed 8 WANDER's new headings come
    at the same sim times, so the robot stands and moves on the same timeline, and it takes the same
    first stretch of path. Later the paths may part: TURN closes its loop through the bus, and at speed 8
    each millisecond of latency is 8 ms of turning, so one heading a few degrees off can put the robot on
    the other side of a chair (measured: within 0.18 m for the first 10 s in 28 pairs, up to 1.2 m at 15 s)."""
    tracks, reps = [], []
    for speed in ("2", "8"):
        d = tmp_path / speed
        d.mkdir()
        reps.append(
            sim_run(
                procs,
                d,
                "--system",
                "wander",
                "--world",
                "office",
                "--duration",
                "20",
                "--speed",
                speed,
                "--track",
                str(d / "track.json"),
            )
        )
        tracks.append(json.loads((d / "track.json").read_text()))
    assert reps[0]["collisions"] == reps[1]["collisions"] == 0
    assert reps[0]["path_length_m"] > 1.0
    assert reps[1]["wall_time_s"] < reps[0]["wall_time_s"] / 2

    def at(tr: dict, t: float) -> tuple[float, float]:
        i = min(range(len(tr["t"])), key=lambda k: abs(tr["t"][k] - t))
        return tr["x"][i], tr["y"][i]

    # the same first stretch: within 0.5 m (seen up to 0.18 m in 28 pairs, once 0.32 m at 5 s in a CI run
    # on a loaded machine, where a few ms of latency at 8x bend a turn)
    for t in (5.0, 10.0):
        assert math.dist(at(tracks[0], t), at(tracks[1], t)) < 0.5, t
    # WANDER's period (10 s) on a wall clock would be 80 s of sim time at speed 8: no second start at all.
    # Its heading at 20 s meets the run's end: a start in the last second is there at one speed and not
    # at the other (seen once: 19.95 s at 8x, none at 2x)
    starts = [[t for t in _moves_again(tr) if t < 19.0] for tr in tracks]
    assert starts[0], "the robot never stood still and moved again: nothing to compare"
    assert len(starts[0]) == len(starts[1]), starts
    for a, b in zip(*starts, strict=True):
        assert abs(a - b) < 0.3, starts


def test_supervised_restarts_follow_the_policy(procs: Procs) -> None:
    """--restart on-failure brings a SIGKILLed module back; the mediator always comes back; a module
    asked to stop cleanly (`subsume kill`) stays stopped."""
    up, bus = start_launcher(procs, "up", "level0", "--world", "office", "--restart", "on-failure")
    try:
        assert wait_alive(bus, "robot", 60)
        for name in ("collide", "mediator@robot"):
            pid = _ps(bus)[name].status.pid
            back = threading.Event()
            bus.watch_alive(
                keys.alive("robot", name), lambda _k, alive, ev=back: ev.set() if alive else None, history=False
            )
            r = procs.run("kill", name, "--signal", "KILL")
            assert r.returncode == 0, r.stderr
            assert back.wait(10), f"{name} was not restarted"
            assert wait_for_pid_change(bus, name, pid)
        gone = threading.Event()
        bus.watch_alive(keys.alive("robot", "runaway"), lambda _k, alive: None if alive else gone.set(), history=False)
        assert procs.run("kill", "runaway").returncode == 0  # a clean stop: not a failure
        assert gone.wait(10)
        assert "runaway" not in {n for n, p in _ps(bus).items() if p.alive}
    finally:
        bus.close()
    procs.stop(up, signal.SIGINT, timeout=20)


def wait_for_pid_change(bus: object, name: str, old: int, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        p = _ps(bus).get(name)
        if p is not None and p.status is not None and p.status.pid != old:
            return True
    return False


def test_chaos_kills_and_freezes_on_a_seeded_schedule_and_the_supervisor_restores(procs: Procs) -> None:
    up, bus = start_launcher(procs, "up", "level0", "--world", "office", "--restart", "always")
    try:
        assert wait_alive(bus, "robot", 60)
        r = procs.run(
            "chaos",
            "--seed",
            "4",
            "--interval",
            "0.5",
            "--duration",
            "4",
            "--pause",
            "0.5",
            "--pause-for",
            "0.8",
            env={"SUBSUME_ZENOH_CONNECT": procs.endpoint},
        )
        assert r.returncode == 0, r.stderr
        actions = [ln.split()[2] for ln in r.stdout.splitlines() if ln.strip()]
        assert actions.count("kill") + actions.count("pause") >= 5, r.stdout
        assert actions.count("pause") == actions.count("resume"), "every frozen module is thawed"
        # supervised with --restart always: level 0 is whole again, nothing left frozen
        for m in ("feelforce", "runaway", "collide", "turn", "forward"):
            assert wait_alive(bus, m, 15), m
        assert wait_for_status_all(bus, ["feelforce", "runaway", "collide", "turn", "forward"])
    finally:
        bus.close()  # type: ignore[attr-defined]
    procs.stop(up, signal.SIGINT, timeout=20)


def wait_for_status_all(bus: object, names: list[str], timeout: float = 10.0) -> bool:
    """Every one of ``names`` is beating (alive and not stale)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ps = _ps(bus)
        if all(n in ps and ps[n].alive and not ps[n].stale for n in names):
            return True
    return False


def test_fuzzing_every_key_of_a_running_robot_kills_nothing_and_never_drives_unsafely(procs: Procs) -> None:
    """Random bytes, wrong kinds, NaN/inf, oversize payloads and forged sources on every key of a
    running wander robot: no process dies, the motors stay within limits, and the drops are counted."""
    import random

    import msgpack

    from subsume.bus.messages import KINDS, Header, Velocity, decode, encode

    up, bus = start_launcher(procs, "up", "wander", "--world", "office")
    try:
        assert wait_alive(bus, "robot", 60)
        before = {n: p.status.pid for n, p in _ps(bus).items() if p.status}  # type: ignore[union-attr]
        motors = Inbox()
        bus.subscribe(keys.out("robot", "robot", "motors"), motors)  # type: ignore[attr-defined]
        s = wiring.load("wander")
        targets = sorted({key for m in s.modules for key in s.routes(m).values()})
        targets += [keys.clock("robot"), keys.system("robot"), keys.estop("robot")]
        targets += [keys.control("robot", m, c) for m in ("turn", "wander") for c in ("reset", "inhibit")]
        rng = random.Random(7)
        nasty = [
            b"",
            b"\xc1",
            bytes(rng.getrandbits(8) for _ in range(64)),
            b"\x00" * 70_000,
            msgpack.packb(["velocity", "forward", 2**40, 0.0, 9, float("nan"), 0.0]),
            msgpack.packb(["velocity", "forward", 2**40 + 1, 0.0, 9, 1e9, -1e9]),
            msgpack.packb(["heading", "avoid", 2**40, 0.0, 9, float("inf"), 1.0]),
            msgpack.packb(["clock", "robot", 2**40, 0.0, 9, -5.0, 0.0]),
            msgpack.packb(["rewire", "cli", 0, 0.0, 9, "/nonexistent/system.toml"]),
            encode(Velocity(50.0, -50.0), Header("forward", 2**40 + 2, 0.0, 9)),  # forged and far too fast
        ]
        for cls in KINDS.values():  # every kind, on every key: most of them the wrong kind there
            nasty.append(msgpack.packb([cls.kind, "forged", 2**41, 0.0, 9, *([0] * len(cls._fields))]))
        for key in targets:  # every key is heard before the fuzz (a put before that reaches nobody)
            assert bus.wait_subscribed(key, 30), key  # type: ignore[attr-defined]
        for _ in range(3):
            for key in targets:
                for payload in nasty:  # a burst: let it block rather than lose it in the send queue
                    bus.put(key, payload, block=True)  # type: ignore[attr-defined]
        latest: dict[str, float] = {}
        counted = threading.Event()

        def on_status(_k: str, payload: bytes) -> None:
            _, st = decode(payload)
            latest[st.module] = st.counters.get("drops", 0)  # type: ignore[attr-defined]
            if sum(latest.values()) > 100:
                counted.set()

        bus.subscribe(keys.status("robot"), on_status)  # type: ignore[attr-defined]
        assert counted.wait(10), latest
        assert wait_for_status_all(bus, [n for n in before if n != "router"])
        after = {n: p.status.pid for n, p in _ps(bus).items() if p.status}  # type: ignore[union-attr]
        assert after == before, "a process died or restarted"
        for _, _, m in motors.items:
            assert abs(m.v) <= 0.4 + 1e-9 and abs(m.w) <= 2.0 + 1e-9  # type: ignore[attr-defined]
    finally:
        bus.close()  # type: ignore[attr-defined]
    procs.stop(up, signal.SIGINT, timeout=20)
