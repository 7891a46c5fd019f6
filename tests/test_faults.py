"""Faults worse than a clean kill, on a real robot stack (`subsume up` in the simulator): a hung
mediator, a router restarted under the robot, an adapter killed and restarted, and every module of
both control systems SIGKILLed in turn mid-run under supervision."""

from __future__ import annotations

import signal
import threading
import time

import pytest
from conftest import Inbox, Procs, wait_listening
from test_behaviour import _ps, start_launcher, wait_for_pid_change, wait_for_status_all
from test_runtime import wait_alive

from subsume import wiring
from subsume.bus import keys
from subsume.bus.config import BusSettings
from subsume.bus.session import Bus
from subsume.cli.inspect import find_local

MOTORS = keys.out("robot", "robot", "motors")


def collisions(bus: object) -> float:
    ps = _ps(bus)
    st = ps["robot"].status
    assert st is not None
    return st.counters["collisions"]


def test_a_hung_mediator_is_killed_and_restarted_and_the_wires_come_back(procs: Procs) -> None:
    """SIGSTOP the mediator: it goes silent (stale); the supervisor kills it after 1 s without a
    heartbeat and starts a new one; mediated wires carry messages again. Meanwhile the reflexes that do
    not pass through it (COLLIDE halting FORWARD) keep the robot safe: no collision."""
    up, bus = start_launcher(procs, "up", "wander", "--world", "office", "--speed", "2")
    try:
        assert wait_alive(bus, "robot", 60)  # type: ignore[arg-type]
        heads = Inbox()
        bus.subscribe(keys.mediated("robot", "turn", "heading"), heads)  # type: ignore[attr-defined]
        assert heads.wait(lambda items: len(items) > 0, 30)
        old = _ps(bus)["mediator@robot"].status.pid  # type: ignore[union-attr]
        assert procs.run("pause", "mediator@robot").returncode == 0
        assert wait_for_pid_change(bus, "mediator@robot", old, 10.0), "the hung mediator was not replaced"
        n = len(heads.items)
        assert heads.wait(lambda items: len(items) > n, 30), "mediated wires did not come back"
        assert wait_for_status_all(bus, ["mediator@robot", "turn", "forward", "avoid", "wander"])
        assert collisions(bus) == 0
    finally:
        bus.close()  # type: ignore[attr-defined]
    procs.stop(up, signal.SIGINT, timeout=20)


def test_a_restarted_router_is_rejoined_by_every_process(procs: Procs) -> None:
    """SIGKILL the embedded router: the supervisor restarts it on the same port, every process
    reconnects, and a new client of the router sees the whole robot working. Nobody is judged hung
    for the router's absence."""
    up, bus = start_launcher(procs, "up", "wander", "--world", "office")
    try:
        assert wait_alive(bus, "robot", 60)  # type: ignore[arg-type]
        pids = {n: p.status.pid for n, p in _ps(bus).items() if p.status}  # type: ignore[union-attr]
        old = find_local("robot", "router")
        r = procs.run("kill", "router", "--signal", "KILL", env={"SUBSUME_ZENOH_CONNECT": procs.endpoint})
        assert r.returncode == 0, r.stderr
    finally:
        bus.close()  # type: ignore[attr-defined]
    deadline = time.monotonic() + 15
    while find_local("robot", "router") in ([], old) and time.monotonic() < deadline:
        time.sleep(0.05)  # a process table has no event to await
    wait_listening(procs.port, 15)
    fresh = Bus.open(BusSettings(mode="client", connect=[procs.endpoint]))
    try:
        motors = Inbox()
        fresh.subscribe(MOTORS, motors)
        assert motors.wait(lambda items: len(items) > 5, 30), "no motor commands through the new router"
        names = [*wiring.load("wander").modules, "mediator@robot"]
        assert wait_for_status_all(fresh, names, 30)
        after = {n: p.status.pid for n, p in _ps(fresh).items() if p.status}  # type: ignore[union-attr]
        assert {n: after[n] for n in names} == {n: pids[n] for n in names}, "a process was restarted"
    finally:
        fresh.close()
    procs.stop(up, signal.SIGINT, timeout=20)


def test_a_restarted_adapter_resumes_with_zero_velocity_first(procs: Procs) -> None:
    """SIGKILL the adapter: the modules go on (alive, beating); the supervisor restarts it, and its
    first motor command is zero."""
    up, bus = start_launcher(procs, "up", "wander", "--world", "office")
    try:
        assert wait_alive(bus, "robot", 60)  # type: ignore[arg-type]
        motors = Inbox()
        bus.subscribe(MOTORS, motors)  # type: ignore[attr-defined]
        assert motors.wait(lambda items: any(m.v > 0 for _, _, m in items), 30)  # type: ignore[attr-defined]
        old = _ps(bus)["robot"].status
        assert old is not None
        first_boot = motors.items[-1][1].boot  # type: ignore[attr-defined]  # before the kill: the new one may be quick
        gone = threading.Event()
        bus.watch_alive(  # type: ignore[attr-defined]
            keys.alive("robot", "robot"), lambda _k, alive: None if alive else gone.set(), history=False
        )
        assert procs.run("kill", "robot", "--signal", "KILL").returncode == 0
        assert gone.wait(10)
        assert wait_for_status_all(bus, ["turn", "forward", "avoid", "wander", "mediator@robot"])  # they go on
        assert wait_for_pid_change(bus, "robot", old.pid, 15.0)
        assert motors.wait(lambda items: any(h.boot != first_boot for _, h, _ in items), 15)  # type: ignore[attr-defined]
        new = [m for _, h, m in motors.items if h.boot != first_boot]  # type: ignore[attr-defined]
        assert (new[0].v, new[0].w) == (0.0, 0.0)  # type: ignore[attr-defined]
    finally:
        bus.close()  # type: ignore[attr-defined]
    procs.stop(up, signal.SIGINT, timeout=20)


@pytest.mark.parametrize("system", ["explore", "doors"])
def test_every_module_killed_in_turn_mid_run_is_restarted_without_a_collision(procs: Procs, system: str) -> None:
    """The sweep: SIGKILL each module of the wandering (explore) and the wall-hugging (doors) robot in
    turn, one a second, under `--restart on-failure`; each is restarted and takes over again; the
    suppressing layers lose and regain their wires; no collision."""
    up, bus = start_launcher(procs, "up", system, "--world", "suite", "--speed", "2", "--restart", "on-failure")
    try:
        modules = [m for m in wiring.load(system).modules if m != wiring.ROBOT]
        assert wait_for_status_all(bus, modules, 60)
        pids = {n: p.status.pid for n, p in _ps(bus).items() if p.status}  # type: ignore[union-attr]
        r = procs.run(
            "chaos",
            "--sweep",
            "--interval",
            "1",
            "--duration",
            "60",
            env={"SUBSUME_ZENOH_CONNECT": procs.endpoint},
            timeout=90,
        )
        assert r.returncode == 0, r.stderr
        killed = [ln.split()[3] for ln in r.stdout.splitlines() if " kill " in ln]
        assert sorted(killed) == sorted(modules), r.stdout
        assert wait_for_status_all(bus, modules, 30), "not every module came back"
        after = {n: p.status.pid for n, p in _ps(bus).items() if p.status}  # type: ignore[union-attr]
        assert all(after[m] != pids[m] for m in modules), "a module was not restarted"
        assert collisions(bus) == 0
    finally:
        bus.close()  # type: ignore[attr-defined]
    assert procs.stop(up, signal.SIGINT, timeout=30) == 1  # it reports the failures it survived


def test_a_seeded_chaos_run_of_two_sim_minutes_has_no_collision(procs: Procs) -> None:
    """Random SIGKILLs and SIGSTOPs (seeded) on the wandering robot for two sim-minutes under
    supervision: frozen modules are replaced once they stop beating, killed ones restarted."""
    up, bus = start_launcher(procs, "up", "explore", "--world", "suite", "--speed", "4", "--restart", "on-failure")
    try:
        modules = [m for m in wiring.load("explore").modules if m != wiring.ROBOT]
        assert wait_for_status_all(bus, modules, 60)
        clock = Inbox()
        bus.subscribe(keys.clock("robot"), clock)  # type: ignore[attr-defined]
        assert clock.wait(lambda items: len(items) > 0, 10)
        t0 = clock.items[-1][2].t  # type: ignore[attr-defined]
        r = procs.run(
            "chaos",
            *("--seed", "5", "--interval", "1", "--duration", "30", "--pause", "0.3", "--pause-for", "2"),
            env={"SUBSUME_ZENOH_CONNECT": procs.endpoint},
            timeout=90,
        )
        assert r.returncode == 0, r.stderr
        actions = [ln.split()[2] for ln in r.stdout.splitlines() if ln.strip()]
        assert actions.count("kill") >= 10 and actions.count("pause") >= 3, r.stdout
        assert clock.items[-1][2].t - t0 >= 110  # type: ignore[attr-defined]
        assert wait_for_status_all(bus, modules, 30), "not every module came back"
        assert collisions(bus) == 0, f"a collision under this schedule:\n{r.stdout}"
    finally:
        bus.close()  # type: ignore[attr-defined]
    procs.stop(up, signal.SIGINT, timeout=30)
