"""The module runtime with real processes on a real Zenoh router: ports, reset, inhibit, counters,
liveliness, heartbeats, the CLI's ps/kill/echo, and bad input."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time

import msgpack
import pytest
from conftest import Inbox, Procs

from subsume.bus import keys
from subsume.bus.messages import Clock, Force, Header, Heading, Signal, Status, encode
from subsume.bus.session import Bus


def publish(bus: Bus, key: str, msgs: list[bytes], *, block: bool = False) -> None:
    for m in msgs:
        bus.put(key, m, block=block)


def wait_alive(bus: Bus, name: str, timeout: float = 15.0) -> bool:
    ev = threading.Event()

    def on(key: str, alive: bool) -> None:
        if keys.last_chunk(key) == name and alive:
            ev.set()

    sub = bus.watch_alive(keys.alive("robot"), on)
    try:
        return ev.wait(timeout)
    finally:
        sub.undeclare()


def force(seq: int, x: float = 0.0, y: float = -5.0) -> bytes:
    return encode(Force(x, y), Header("feelforce", seq, time.time(), 7))


def test_a_module_process_steps_on_input_and_honours_inhibit_and_reset(router: Procs, bus: Bus) -> None:
    p = router.start("node", "runaway", "--system", "level0", "--clock", "wall")
    assert wait_alive(bus, "runaway")
    out = Inbox()
    bus.subscribe(keys.out("robot", "runaway", "heading"), out)
    src = keys.out("robot", "feelforce", "force")
    seq = 0
    # a small force: RUNAWAY stays quiet; a large one: it flees along the force
    publish(bus, src, [force(0, 0.1, 0.1)])
    seq = 1
    while not out.wait(lambda items: len(items) >= 1, 0.1):
        publish(bus, src, [force(seq)])
        seq += 1
        assert seq < 200
    h = out.msgs()[0]
    assert isinstance(h, Heading) and abs(h.angle + 1.5708) < 1e-3
    # inhibit for 1 s: no output however much input
    bus.put(keys.control("robot", "runaway", "inhibit"), encode(Signal(1.0), Header("test", 0, 0.0)), block=True)
    assert wait_for_status(bus, "runaway", lambda s: s.state.startswith("inhibited"))
    deadline = time.monotonic() + 0.6
    n0 = len(out.items)
    while time.monotonic() < deadline:
        publish(bus, src, [force(seq)])
        seq += 1
        time.sleep(0.02)  # a paced stream of input, not a synchronisation
    # allow the messages already in flight before the inhibit landed
    assert len(out.items) - n0 <= 3
    assert wait_for_status(bus, "runaway", lambda s: s.counters["inhibited"] > 5)
    # reset: back to nil
    bus.put(keys.control("robot", "runaway", "reset"), encode(Signal(0.0), Header("test", 1, 0.0)), block=True)
    assert wait_for_status(bus, "runaway", lambda s: s.counters["resets"] >= 1)
    assert p.poll() is None


def wait_for_status(bus: Bus, name: str, pred, timeout: float = 5.0) -> Status | None:  # type: ignore[no-untyped-def]
    """The first status ``name`` beats after now that satisfies ``pred``; None if none does in time."""
    box = Inbox()
    sub = bus.subscribe(keys.status("robot", name), box)
    try:
        if not box.wait(lambda items: any(pred(m) for _, _, m in items), timeout):
            return None
        return next(m for _, _, m in box.items if pred(m))  # type: ignore[misc]
    finally:
        sub.undeclare()


def test_input_before_the_first_sim_clock_tick_waits_in_its_register(router: Procs, bus: Bus) -> None:
    """On sim time, a module does not step before the simulator's first tick; what arrives meanwhile
    waits in the register (the latest message wins, one overwritten unseen is counted) and is
    stepped on when the clock starts."""
    router.start("node", "runaway", "--system", "level0", "--clock", "sim")
    assert wait_alive(bus, "runaway")
    out = Inbox()
    bus.subscribe(keys.out("robot", "runaway", "heading"), out)
    src = keys.out("robot", "feelforce", "force")
    box = Inbox()
    bus.subscribe(keys.status("robot", "runaway"), box)
    seq = 0
    while not box.wait(lambda items: any(m.counters["in"] >= 1 for _, _, m in items), 0.3):
        publish(bus, src, [force(seq, 0.0, -5.0)])  # until the route is proven: flee along -y ...
        seq += 1
        assert seq < 50
    publish(bus, src, [force(seq, 0.0, -5.0), force(seq + 1, -5.0, 0.0)])  # ... no: the latest says -x
    assert box.wait(lambda items: any(m.counters["overwritten"] >= 1 for _, _, m in items), 5)
    last = box.msgs()[-1]
    assert last.state == "waiting-clock"  # type: ignore[attr-defined]
    assert last.counters["steps"] == 0  # type: ignore[attr-defined]
    assert out.items == []
    bus.put(keys.clock("robot"), encode(Clock(1.0, 1.0), Header("sim", 0, 1.0)), block=True)
    assert out.wait(lambda items: len(items) >= 1, 5)
    first = out.msgs()[0]
    assert isinstance(first, Heading) and abs(abs(first.angle) - math.pi) < 1e-3


def test_malformed_input_is_a_counted_drop_and_the_process_lives(router: Procs, bus: Bus) -> None:
    p = router.start("node", "runaway", "--system", "level0", "--clock", "wall")
    assert wait_alive(bus, "runaway")
    src = keys.out("robot", "feelforce", "force")
    out = Inbox()
    bus.subscribe(keys.out("robot", "runaway", "heading"), out)

    def until_heading(seq: int) -> int:
        n = len(out.items)
        while not out.wait(lambda items: len(items) > n, 0.1):
            publish(bus, src, [force(seq)])
            seq += 1
            assert seq < 400
        return seq

    # the route is known to be up before the garbage goes out, so none of it is lost on the way
    seq = until_heading(0)
    bad = [
        b"",
        b"\xff\xfe garbage",
        msgpack.packb(["force", "x", 0, 0.0, 0, float("nan"), 1.0]),
        msgpack.packb(["heading", "x", 0, 0.0, 0, 1.0, 1.0]),  # valid, but the wrong kind for this port
        msgpack.packb(["force", "x", 0, 0.0, 0, 1e300 * 10, 1.0]),
        msgpack.packb({"kind": "force"}),
        b"\x00" * 70000,
    ]
    publish(bus, src, bad, block=True)  # DROP congestion control (the default) may lose one on a busy host
    counted = wait_for_status(bus, "runaway", lambda s: s.counters["drops"] >= len(bad))
    assert counted, router.run("ps", "-c", "runaway").stdout  # its counters, to see which went missing
    until_heading(seq)
    assert p.poll() is None


def test_killed_module_leaves_ps_and_a_frozen_one_is_stale(router: Procs, bus: Bus) -> None:
    p = router.start("node", "collide", "--system", "level0", "--clock", "wall")
    q = router.start("node", "runaway", "--system", "level0", "--clock", "wall")
    assert wait_alive(bus, "collide") and wait_alive(bus, "runaway")
    gone = threading.Event()

    def on(key: str, alive: bool) -> None:
        if keys.last_chunk(key) == "collide" and not alive:
            gone.set()

    bus.watch_alive(keys.alive("robot"), on)
    p.send_signal(signal.SIGKILL)
    assert gone.wait(5.0), "liveliness token of a SIGKILLed module not withdrawn"
    q.send_signal(signal.SIGSTOP)
    try:
        r = router.run("ps")
        assert r.returncode == 0, r.stderr
        lines = {ln.split()[0]: ln for ln in r.stdout.splitlines()[1:] if ln.strip()}
        assert "collide" not in lines
        assert "STALE" in lines["runaway"], r.stdout
    finally:
        q.send_signal(signal.SIGCONT)
    r = router.run("ps")
    assert "STALE" not in r.stdout and "runaway" in r.stdout


def test_cli_kill_stops_a_module_through_the_bus(router: Procs, bus: Bus) -> None:
    p = router.start("node", "feelforce", "--system", "level0", "--clock", "wall")
    assert wait_alive(bus, "feelforce")
    r = router.run("kill", "feelforce")
    assert r.returncode == 0, r.stderr
    assert p.wait(10) == 0


def test_cli_kill_and_reset_of_a_module_nobody_runs_say_so(router: Procs) -> None:
    """Not "asked it to stop" of a message nobody could hear: exit 1, and what to look at."""
    for cmd in ("kill", "reset"):
        r = router.run(cmd, "ghost")
        assert r.returncode == 1, r.stdout
        assert "no process 'ghost'" in r.stderr and "subsume ps" in r.stderr


def test_cli_kill_with_a_signal_and_echo(router: Procs, bus: Bus) -> None:
    p = router.start("node", "runaway", "--system", "level0", "--clock", "wall")
    assert wait_alive(bus, "runaway")
    echo = router.start("echo", "feelforce.force", "--count", "2", capture=True)
    src = keys.out("robot", "feelforce", "force")
    seq = 0
    while echo.poll() is None and seq < 400:
        publish(bus, src, [force(seq)])
        seq += 1
        time.sleep(0.02)  # a paced stream until echo has seen two messages and exits
    assert echo.returncode == 0
    assert echo.stdout is not None and b"feelforce" in echo.stdout.read()
    r = router.run("kill", "runaway", "--signal", "KILL")
    assert r.returncode == 0, r.stderr
    assert p.wait(10) == -signal.SIGKILL


def test_bad_arguments_exit_2_with_a_message(procs: Procs, tmp_path) -> None:  # type: ignore[no-untyped-def]
    cases = [
        (["node", "nonesuch", "--system", "level0"], "has no module"),
        (["node", "runaway", "--system", "level0", "--param", "gain=3"], "no parameter"),
        (["node", "runaway", "--system", "level0", "--param", "threshold"], "NAME=VALUE"),
        (["node", "runaway", "--system", "level0", "--clock", "sundial"], "--clock"),
        (["up", "nosuchsystem"], "no system"),
        (["sim", "run", "--world", "atlantis"], "no world"),
        (["sim", "run", "--duration", "-1"], "duration"),
        (["ps", "--zenoh-config", str(tmp_path / "missing.json5")], "not found"),
        (["ps", "--mode", "tourist"], "Zenoh mode"),
        (["kill", "x", "--signal", "HUP"], "--signal"),
    ]
    (tmp_path / "bad.json5").write_text("{ mode: 'peer', this is not json5 ")
    cases.append((["ps", "--zenoh-config", str(tmp_path / "bad.json5")], "bad.json5"))
    for args, words in cases:
        r = procs.run(*args)
        assert r.returncode == 2, (args, r.returncode, r.stderr)
        assert words in r.stderr, (args, r.stderr)


def test_wait_subscribed_tells_when_a_put_will_be_heard(router: Procs, bus: Bus) -> None:
    key = keys.out("robot", "nobody", "x")
    assert not bus.wait_subscribed(key, 0.2)
    router.start("node", "runaway", "--system", "level0", "--clock", "wall")
    assert bus.wait_subscribed(keys.out("robot", "feelforce", "force"), 15)  # RUNAWAY's input


def _rt_permitted() -> bool:
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


def test_level0_and_the_mediator_run_realtime_the_layers_above_do_not(router: Procs, bus: Bus) -> None:
    """Level 0's layer file asks for real-time priority: its module and the mediator run SCHED_FIFO, with
    every thread (Zenoh's too), and say so in `subsume ps`; WANDER's layer does not ask;
    SUBSUME_REALTIME=off turns it off. Where the OS refuses, the process says how to grant it and runs on."""
    runaway = router.start("node", "runaway", "--system", "wander", "--clock", "wall", capture=True)
    router.start("mediator", "--system", "wander", "--clock", "wall")
    wander = router.start("node", "wander", "--system", "wander", "--clock", "wall")
    turn = router.start("node", "turn", "--system", "wander", "--clock", "wall", env={"SUBSUME_REALTIME": "off"})
    for name in ("runaway", "mediator@robot", "wander", "turn"):
        assert wait_for_status(bus, name, lambda s: True, timeout=15.0), name
    r = router.run("ps")
    # the columns after MODULE, NODE, HOST, MACHINE, PID
    prio = {ln.split()[0]: ln.split()[5:7] for ln in r.stdout.splitlines()[1:] if ln.strip()}
    fifo = os.SCHED_FIFO
    if _rt_permitted():
        assert prio["runaway"] == prio["mediator@robot"] == ["rt", "10"], r.stdout
        threads = os.listdir(f"/proc/{runaway.pid}/task")
        assert len(threads) > 3 and all(os.sched_getscheduler(int(t)) == fifo for t in threads)
    else:
        assert prio["runaway"][0] == "-", r.stdout
        router.stop(runaway)
        assert b"cannot run at real-time priority" in runaway.stderr.read()  # type: ignore[union-attr]
    assert prio["wander"][0] == prio["turn"][0] == "-", r.stdout
    assert os.sched_getscheduler(wander.pid) != fifo and os.sched_getscheduler(turn.pid) != fifo


def test_the_simulators_adapter_hears_commands_at_realtime_and_steps_the_world_at_normal(
    router: Procs, bus: Bus
) -> None:
    """The sim adapter's bus threads (which hear TURN and FORWARD, for the watchdog) run SCHED_FIFO; its
    main thread, the physics loop, does not: the world must not take the CPU from the higher layers."""
    if not _rt_permitted():
        pytest.skip("this OS does not permit SCHED_FIFO here")
    ad = router.start("adapter", "--system", "level0", "--world", "office", "--speed", "2")
    assert wait_alive(bus, "robot")
    threads = [int(t) for t in os.listdir(f"/proc/{ad.pid}/task")]
    policy = {t: os.sched_getscheduler(t) for t in threads}
    assert policy[ad.pid] == os.SCHED_OTHER, policy  # the main thread's id is the process's
    assert sum(p == os.SCHED_FIFO for p in policy.values()) >= 2, policy


def test_a_bad_realtime_setting_exits_2_naming_it(procs: Procs) -> None:
    r = procs.run("node", "runaway", "--system", "level0", env={"SUBSUME_REALTIME": "urgent"})
    assert r.returncode == 2 and "SUBSUME_REALTIME" in r.stderr and "'urgent'" in r.stderr, r.stderr


def test_a_control_key_drops_a_message_of_another_kind_and_the_module_lives(router: Procs, bus: Bus) -> None:
    """A forged Heading or Rewire on ctl/turn/kill, or an unknown command, is a counted drop; only a
    Signal on ctl/turn/kill stops TURN."""
    from subsume.bus.messages import Rewire

    p = router.start("node", "turn", "--system", "level0", "--clock", "wall")
    assert wait_alive(bus, "turn")
    kill = keys.control("robot", "turn", "kill")
    assert bus.wait_subscribed(kill, 15)
    forged = [
        (kill, encode(Heading(0.5, 1.0), Header("avoid", 1, 0.0))),
        (kill, encode(Rewire("level0"), Header("cli", 2, 0.0))),
        (keys.control("robot", "turn", "reset"), encode(Force(1.0, 0.0), Header("x", 3, 0.0))),
        (keys.control("robot", "turn", "explode"), encode(Signal(1.0), Header("x", 4, 0.0))),
    ]
    for key, payload in forged:
        bus.put(key, payload, block=True)
    assert wait_for_status(bus, "turn", lambda s: s.counters["drops"] >= len(forged)), router.run(
        "ps", "-c", "turn"
    ).stdout
    assert p.poll() is None, "a wrong-kind message on a control key stopped the module"
    bus.put(kill, encode(Signal(1.0), Header("cli", 5, 0.0)), block=True)
    assert p.wait(10) == 0


def test_up_shows_a_failing_childs_own_error(procs: Procs) -> None:
    """A child that fails at start is named with its own last words, even without --logs."""
    r = procs.run(
        "up",
        "level0",
        "--backend",
        "odrive",
        "--hw",
        "can_interface=virtual",
        "--hw",
        "channel=x",
        "--hw",
        "node_left=99",  # a misspelt entry: only the adapter knows the backend's settings
        "--router-port",
        str(procs.port),
        env={"SUBSUME_ZENOH_CONNECT": ""},
        timeout=60,
    )
    assert r.returncode != 0
    assert "did not come up: robot (exit 2)" in r.stderr, r.stderr
    assert "robot: error:" in r.stderr and "unknown entry node_left" in r.stderr, r.stderr


def test_zenoh_errors_reach_the_user_without_its_internals(procs: Procs, router: Procs) -> None:
    """No Rust source path and no Single(...) wrapper: which endpoint, and what to do."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        free = s.getsockname()[1]
    r = procs.run("ps", env={"SUBSUME_ZENOH_CONNECT": f"tcp/127.0.0.1:{free}"}, timeout=30)
    assert r.returncode != 0
    assert f"could not reach the Zenoh bus at tcp/127.0.0.1:{free}" in r.stderr, r.stderr
    assert "is the router running?" in r.stderr
    r2 = procs.run("router", "--listen", router.endpoint, timeout=30)  # that port is taken by the router
    for out in (r.stderr, r2.stderr):
        assert ".rs" not in out and "Single(" not in out, out
    assert r2.returncode != 0 and f"could not open the router on {router.endpoint}" in r2.stderr, r2.stderr
