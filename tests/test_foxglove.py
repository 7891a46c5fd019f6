"""Foxglove: a live bridge a real client of the WebSocket protocol connects to (websocket-client), and
a recording exported with Foxglove's schemas, read back with the mcap package."""

from __future__ import annotations

import json
import signal
import struct
from pathlib import Path

import pytest
from conftest import Procs, free_port, wait_listening

from subsume.bus import keys

pytestmark = pytest.mark.timeout(120)

SUBPROTOCOL = "foxglove.sdk.v1"  # what foxglove-sdk 0.30 servers speak (the protocol of foxglove.websocket.v1)


def start_level0(router: Procs) -> None:
    for m in ("feelforce", "runaway", "collide", "turn", "forward"):
        router.start("node", m, "--system", "level0")
    router.start("mediator", "--system", "level0")
    router.start("adapter", "--system", "level0", "--world", "suite", "--speed", "2")


def test_a_foxglove_client_sees_the_sonar_as_a_laser_scan_and_the_modules_states(router: Procs) -> None:
    import websocket

    start_level0(router)
    port = free_port()
    view = router.start("view", "--foxglove", "--port", str(port), capture=True)
    wait_listening(port)
    ws = websocket.create_connection(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], timeout=20)
    try:
        channels: dict[str, dict] = {}
        while not {"/sonar", "/pose", "/tf", "/modules", "/wires"} <= set(channels):
            op, data = ws.recv_data()
            if op == websocket.ABNF.OPCODE_TEXT:
                msg = json.loads(data)
                if msg["op"] == "advertise":
                    channels.update({c["topic"]: c for c in msg["channels"]})
        assert channels["/sonar"]["schemaName"] == "foxglove.LaserScan"
        assert channels["/pose"]["schemaName"] == "foxglove.PoseInFrame"
        assert channels["/modules"]["encoding"] == "json"
        subs = {1: "/sonar", 2: "/modules"}
        ws.send(
            json.dumps(
                {
                    "op": "subscribe",
                    "subscriptions": [{"id": i, "channelId": channels[t]["id"]} for i, t in subs.items()],
                }
            )
        )
        got: dict[str, list[bytes]] = {"/sonar": [], "/modules": []}
        level0 = {"feelforce", "runaway", "collide", "turn", "forward"}

        def states() -> dict[str, str]:
            return json.loads(got["/modules"][-1])["states"] if got["/modules"] else {}

        # the first /modules message may precede every module's first status (the robot's came first)
        while len(got["/sonar"]) < 5 or not set(states()) & level0:
            op, data = ws.recv_data()  # times out (20 s) if the modules' states never come
            if op == websocket.ABNF.OPCODE_BINARY and data[0] == 1:  # messageData: sub id, time, payload
                sub, _t = struct.unpack_from("<IQ", data, 1)
                got[subs[sub]].append(data[13:])
        assert set(states()) & level0, states()
        assert all(len(p) > 12 for p in got["/sonar"])  # a scan of 12 ranges, encoded
    finally:
        ws.close()
    assert router.stop(view, signal.SIGINT, timeout=20) == 0
    assert view.stderr is not None and b"translated" in view.stderr.read()


def test_an_exported_recording_has_foxglove_schemas(router: Procs, tmp_path: Path) -> None:
    from mcap.reader import make_reader

    start_level0(router)
    run, fox = tmp_path / "run.mcap", tmp_path / "fox.mcap"
    rec = router.start("record", "-o", str(run), "--system", "level0")
    router.run("echo", keys.out("robot", "feelforce", "force"), "-n", "20")  # a second of the robot, recorded
    assert router.stop(rec, signal.SIGINT, timeout=30) == 0
    r = router.run("export", str(run), "-o", str(fox))
    assert r.returncode == 0, r.stderr
    with open(fox, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        topics = {c.topic: (summary.schemas[c.schema_id], c) for c in summary.channels.values()}
    schema, _ = topics["/sonar"]
    assert schema.name == "foxglove.LaserScan" and schema.encoding == "protobuf"
    schema, channel = topics["/modules"]
    assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
    assert summary.statistics is not None and summary.statistics.channel_message_counts[topics["/sonar"][1].id] >= 10
