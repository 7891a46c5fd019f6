"""Recording the bus into MCAP: a real simulated robot on a real bus, the recorder its own process,
the file read back with the mcap package's own reader — and after a kill -9."""

from __future__ import annotations

import json
import signal
import threading
import time
from pathlib import Path

import pytest
from conftest import Procs

from subsume import record
from subsume.bus import keys
from subsume.bus.messages import Sonar, decode

pytestmark = pytest.mark.timeout(120)


def start_robot(router: Procs) -> None:
    for m in ("feelforce", "runaway", "collide", "turn", "forward"):
        router.start("node", m, "--system", "level0")
    router.start("mediator", "--system", "level0")
    router.start("adapter", "--system", "level0", "--world", "suite", "--speed", "4")


def test_a_recording_keeps_every_key_with_its_schema_and_the_exact_payloads(router: Procs, tmp_path: Path) -> None:
    from mcap.reader import make_reader

    start_robot(router)
    out = tmp_path / "run.mcap"
    rec = router.start("record", "-o", str(out), "--system", "level0", capture=True)
    router.run("echo", keys.out("robot", "robot", "sonar"), "-n", "1")  # the robot is up and sending
    router.run("echo", keys.out("robot", "feelforce", "force"), "-n", "1")  # so is level 0
    from subsume.bus.config import BusSettings
    from subsume.bus.session import Bus

    b = Bus.open(BusSettings(mode="client", connect=[router.endpoint]))
    try:
        b.put(keys.out("robot", "feelforce", "force"), b"\xc1not msgpack", block=True)
    finally:
        b.close()
    time.sleep(2.0)  # a couple of seconds of the robot driving, recorded
    assert router.stop(rec, signal.SIGINT, timeout=30) == 0, rec.stderr.read().decode()  # type: ignore[union-attr]
    assert b"1 undecodable, kept" in rec.stderr.read()  # type: ignore[union-attr]
    with open(out, "rb") as f:
        r = make_reader(f)
        summary = r.get_summary()
        assert summary is not None
        topics = {c.topic: c for c in summary.channels.values()}
        sonar = topics[keys.out("robot", "robot", "sonar")]
        schema = summary.schemas[sonar.schema_id]
        assert schema.name == "Sonar" and schema.encoding == "jsonschema" and sonar.message_encoding == "msgpack"
        assert "ranges" in json.loads(schema.data)["prefixItems"][5]["title"]
        for key in (keys.clock("robot"), keys.out("robot", "feelforce", "force"), keys.status("robot", "turn")):
            assert key in topics, sorted(topics)
        meta = {m.name: m.metadata for m in r.iter_metadata()}
        assert meta["subsume"]["system"] == "level0" and "level0.toml" in meta["subsume"]["wiring"]
        n = 0
        for _schema, _channel, message in r.iter_messages(topics=[sonar.topic]):
            h, msg = decode(message.data)  # the exact payload: it decodes as it did on the bus
            assert isinstance(msg, Sonar) and message.publish_time == int(h.stamp * 1e9)
            n += 1
        assert n > 20
    _, s = record.read(out)
    assert s["complete"] and s["channels"][keys.out("robot", "feelforce", "force")]["messages"] >= 1


def test_a_recorder_killed_with_kill_9_leaves_a_file_readable_to_its_last_chunk(router: Procs, tmp_path: Path) -> None:
    from mcap.stream_reader import StreamReader

    start_robot(router)
    out = tmp_path / "killed.mcap"
    rec = router.start("record", "-o", str(out))
    deadline = time.monotonic() + 60
    while not out.is_file() or out.stat().st_size < 3 * 8 * 1024:
        assert time.monotonic() < deadline and rec.poll() is None, "the recorder wrote no chunks"
        time.sleep(0.1)  # watching the file grow: the event is on disk, in another process
    router.stop(rec, signal.SIGKILL)
    msgs, s = record.read(out)
    assert not s["complete"] and s["messages"] > 50, s  # what was written before the kill is all there
    assert any(m["key"] == keys.out("robot", "robot", "sonar") for m in msgs)
    seen = 0
    with open(out, "rb") as f, pytest.raises(Exception):  # noqa: B017 - mcap raises its own error at the cut
        for _rec in StreamReader(f).records:  # and the standard reader reads up to the cut
            seen += 1
    assert seen > 50


def test_a_replay_puts_the_recorded_payloads_back_in_order_and_a_module_alone_says_what_it_said(
    router: Procs, tmp_path: Path
) -> None:
    """Recorded from before the robot started (so the modules' memories are in the file): replayed onto
    the bus, a subscriber gets the exact recorded payloads of a key, in order; COLLIDE and RUNAWAY run
    alone on their recorded inputs say what they said in the run; with a parameter changed, the replay
    names the first output that differs and exits 1; and the recording plots (path, control timeline)."""
    from subsume.bus.config import BusSettings
    from subsume.bus.session import Bus

    out = tmp_path / "wander.mcap"
    rec = router.start("record", "-o", str(out), "--system", "wander", capture=True)
    assert rec.stderr is not None
    while b"recording" not in rec.stderr.readline():  # subscribed: nothing the robot says is missed
        assert rec.poll() is None
    for m in ("feelforce", "runaway", "collide", "turn", "forward", "wander", "avoid"):
        router.start("node", m, "--system", "wander")
    router.start("mediator", "--system", "wander")
    router.start("adapter", "--system", "wander", "--world", "suite", "--speed", "4")
    assert router.run("echo", keys.out("robot", "avoid", "heading"), "-n", "3", timeout=90).returncode == 0
    assert router.stop(rec, signal.SIGINT, timeout=30) == 0
    for p in router.procs[1:]:  # the robot is gone (the router stays): the replay is all there is on the bus
        router.stop(p)

    for m in ("collide", "runaway"):
        r = router.run("replay", str(out), "--into", m)
        assert r.returncode == 0 and "reproduces its recorded outputs exactly" in r.stdout, (m, r.stdout, r.stderr)
    r = router.run("replay", str(out), "--into", "runaway", "--param", "threshold=0.4")
    assert r.returncode == 1 and "first difference: heading #" in r.stdout, r.stdout

    force = keys.out("robot", "feelforce", "force")
    recorded = [m["data"] for m in record.read(out)[0] if m["key"] == force]
    got: list[bytes] = []
    done = threading.Event()

    def on(_key: str, payload: bytes) -> None:
        got.append(payload)
        if len(got) == len(recorded):
            done.set()

    b = Bus.open(BusSettings(mode="client", connect=[router.endpoint]))
    try:
        b.subscribe(force, on)
        replayer = router.start("replay", str(out), "--speed", "8", "--keys", force, capture=True)
        assert done.wait(60), f"{len(got)} of {len(recorded)} replayed"
        assert replayer.wait(30) == 0 and b"replayed" in (replayer.stderr.read() if replayer.stderr else b"")
    finally:
        b.close()
    assert got == recorded  # byte-exact, in the recorded order

    png = tmp_path / "wander.png"
    r = router.run("plot", str(out), "-o", str(png), "--world", "suite")
    assert r.returncode == 0 and "(ground truth)" in r.stdout and png.stat().st_size > 10_000, r.stdout + r.stderr
    assert int(r.stdout.split(", ")[1].split()[0]) > 0, r.stdout  # the mediator's views: the control timeline


def test_a_lockstep_run_is_recorded_as_the_processes_bus_carries_it_and_is_the_benchs_run(
    procs: Procs, tmp_path: Path
) -> None:
    """``sim run --lockstep --record``: every module's outputs on its ``out`` key, ground truth, each
    module's state and each mediated wire's controller, timed by sim time; and the run is the bench's
    lock-step run of the same world and seed, to the collision."""
    from subsume import robustness

    out, rep = tmp_path / "ls.mcap", tmp_path / "report.json"
    args = ("-s", "explore", "-w", "suite", "-d", "20", "--seed", "3", "--report", str(rep), "--plot", "")
    done = procs.run("sim", "run", "--lockstep", "--record", str(out), *args)
    assert done.returncode == 0, done.stderr
    messages, s = record.read(out)
    assert s["complete"] and s["metadata"]["system"] == "explore" and s["metadata"]["mode"] == "lockstep"
    ch = s["channels"]
    for key in (
        keys.out("robot", "robot", "sonar"),
        keys.out("robot", "feelforce", "force"),
        keys.out("robot", "turn", "turn"),
        keys.sim("robot", "pose"),
        keys.status("robot", "feelforce"),
        keys.status("robot", "wires@robot"),
    ):
        assert ch[key]["messages"] > 0, key
    assert ch[keys.out("robot", "robot", "sonar")]["messages"] == 400  # 20 sim-s at 20 Hz: log time is sim time
    assert 19.0 < s["duration_s"] <= 20.0
    assert record.control_rows(messages, "robot"), "the mediated wires' controllers, as a mediator says them"
    felt = {decode(m["data"])[1].state for m in messages if m["key"] == keys.status("robot", "feelforce")}  # type: ignore[attr-defined]
    assert "feeling" in felt and felt <= {"nil", "feeling", "approached", "pinched"}, felt
    # the bench's run of the same world and seed
    score, _ = robustness.run_lockstep(robustness.Job("explore", "suite", "", 3, 20.0))
    got = json.loads(rep.read_text())
    for k in ("collisions", "min_clearance_m", "path_length_m", "rooms_visited", "coverage"):
        assert got[k] == score[k], k
    assert got["mode"] == "lockstep"
    # each module replayed alone on its journalled inputs does what it did in the run (TURN's heading
    # and AVOID's attraction come through the mediation); with a parameter changed it does not
    for module in ("feelforce", "turn", "avoid"):
        again = procs.run("replay", str(out), "--into", module)
        assert again.returncode == 0 and f"{module} reproduces its recorded outputs exactly" in again.stdout, (
            again.stdout
        )
    changed = procs.run("replay", str(out), "--into", "feelforce", "--param", "gain=0.2")
    assert changed.returncode == 1 and "first difference: force" in changed.stdout, changed.stdout
    bad = procs.run("sim", "run", "--latency", "0.02", "-d", "5")
    assert bad.returncode == 2 and "--latency is for --lockstep" in bad.stderr + bad.stdout
    bad = procs.run("sim", "run", "--lockstep", "-d", "5", "--record", str(tmp_path / "no" / "x.mcap"))
    assert bad.returncode == 2 and "--record: no folder" in bad.stderr, bad.stderr


def test_a_replay_does_not_count_outputs_a_lagging_process_sent_too_late_to_be_recorded() -> None:
    """Fed by their stamps, replayed outputs carry their inputs' stamps and recorded ones the time the
    process stepped: a process 1 s behind as the recording ended had its last outputs unrecorded,
    which is the recording's end, not a difference; the same outputs missing with no lag are one."""
    from subsume import replay
    from subsume.bus.messages import Halt

    said = [(0.05 * i, Halt(False)) for i in range(200)]  # inputs every 0.05 s, 10 s of them
    late = [(t + (1.0 if t > 8.0 else 0.0), m) for t, m in said[:180]]  # 1 s behind at the end: 20 unrecorded
    for recorded, differs in ((late, False), (said[:180], True)):
        rep = replay._compare(
            replay.IntoReport("collide"), ["halt"], {"halt": recorded}, {"halt": said}, 9.95 - 0.25, 0
        )
        assert (rep.first is not None) == differs
        assert rep.same != differs
    wrong = [*said[:100], (5.0, Halt(True)), *said[101:]]  # a real difference, mid-run, is still one
    rep = replay._compare(replay.IntoReport("collide"), ["halt"], {"halt": late}, {"halt": wrong}, 9.7, 0)
    assert rep.first is not None and rep.first.index == 100
