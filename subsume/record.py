"""Recording a robot's bus into MCAP, the file format robot people already read (rosbag2, Foxglove).

One channel per key; each message's data is the exact msgpack payload that was on the bus (so a
replay is byte-exact), with a JSON schema per message kind generated from ``bus/messages.py``; log
time = arrival, publish time = the message's bus-clock stamp. Chunks are zstd-compressed and small
(``chunk`` bytes): a recorder killed with ``kill -9`` leaves a file readable up to its last finished
chunk, so at most one chunk (and whatever arrived since) is lost. A payload that does not decode is
kept all the same, on its key's channel (or one without a schema), and counted.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from .bus import keys
from .bus.messages import KINDS, Header, Journal, Message, Odometry, Status, Wires, encode, json_schema, peek_kind

if TYPE_CHECKING:
    from .lockstep import Lockstep

ENCODING = "msgpack"
WIRES_EVERY = 0.2  # [s] a mediator's heartbeat
CHUNK = 64 * 1024  # bytes of messages per chunk: what a kill -9 may lose at most (plus the open chunk)


class McapRecorder:
    """Subscribes to ``patterns`` on ``bus`` and writes every sample to ``out``."""

    def __init__(
        self,
        bus: Any,
        out: IO[bytes],
        patterns: list[str],
        metadata: dict[str, str],
        chunk: int = CHUNK,
        clock: Callable[[], int] = time.time_ns,
    ) -> None:
        from mcap.writer import CompressionType, Writer

        self.w = Writer(out, chunk_size=chunk, compression=CompressionType.ZSTD)
        self.w.start(profile="", library="subsume")
        self.w.add_metadata("subsume", metadata)
        self.lock = threading.Lock()
        self.schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.seq: Counter[str] = Counter()
        self.counts: Counter[str] = Counter()
        self.closed = False
        self.clock = clock  # log time [ns]: arrival, by the wall clock (or a lock-step run's sim clock)
        for p in patterns:
            bus.subscribe(p, self._on)

    def _schema(self, kind: str | None) -> int:
        name = kind if kind in KINDS else ""
        if name not in self.schemas:
            if name:
                self.schemas[name] = self.w.register_schema(
                    KINDS[name].__name__, "jsonschema", json.dumps(json_schema(name)).encode()
                )
            else:
                self.schemas[name] = 0  # no schema: a key whose first payload did not decode
        return self.schemas[name]

    def _on(self, key: str, payload: bytes) -> None:
        now = self.clock()
        kind, stamp = peek_kind(payload)
        with self.lock:
            if self.closed:
                return
            ch = self.channels.get(key)
            if ch is None:
                ch = self.channels[key] = self.w.register_channel(
                    key, ENCODING, self._schema(kind), {"kind": kind or ""}
                )
            self.seq[key] += 1
            publish = int(stamp * 1e9) if stamp is not None and stamp >= 0 else now
            self.w.add_message(ch, log_time=now, data=payload, publish_time=publish, sequence=self.seq[key])
            self.counts["messages"] += 1
            if kind is None:
                self.counts["undecodable"] += 1

    def close(self) -> None:
        with self.lock:
            if not self.closed:
                self.closed = True
                self.w.finish()


class LockstepRecorder:
    """A lock-step run recorded as the processes' bus would carry it, so that ``info``, ``plot``,
    ``export`` and ``replay --into`` read it as they read a recording of the processes: each module's
    outputs on its ``out`` key (the robot's sensor frames on the robot's) with the header the executor
    gave it, each mediated delivery on the sink's ``in`` key, each module's step on its journal key,
    the simulator's ground truth on ``sim/pose``, each module's state as a status heartbeat when it
    changes (and every second), and who controls each mediated wire as a mediator's heartbeat says
    it (every 0.2 s); log time is sim time. A bench's worst run, run again so, is the same run."""

    def __init__(self, steps: Lockstep, out: IO[bytes], robot: str, meta: dict[str, str]) -> None:
        self.robot, self.t = robot, 0.0
        self._put: Callable[[str, bytes], None] | None = None
        self._seq: Counter[str] = Counter()
        self._said: dict[str, tuple[str, float]] = {}
        self._wires_at = -math.inf
        self.rec = McapRecorder(self, out, default_patterns(robot), meta, clock=lambda: round(self.t * 1e9))
        steps.taps.append(self._sent)
        steps.pass_taps.append(self._passed)
        steps.step_taps.append(self._stepped)

    def subscribe(self, _pattern: str, callback: Callable[[str, bytes], None]) -> None:
        """The recorder's bus: every message this recorder puts goes to it."""
        self._put = callback

    def _send(self, key: str, src: str, msg: Message) -> None:
        self._seq[key] += 1
        self._put_as(key, msg, Header(src, self._seq[key], self.t))

    def _put_as(self, key: str, msg: Message, header: Header) -> None:
        assert self._put is not None
        self._put(key, encode(msg, header))

    def _sent(self, t: float, src: str, msg: Message, header: Header) -> None:
        module, port = src.split(".", 1)
        self.t = t
        self._put_as(keys.out(self.robot, module, port), msg, header)

    def _passed(self, t: float, sink: str, msg: Message, header: Header) -> None:
        """A mediated delivery, on the sink's ``in`` key, as its mediator re-publishes it."""
        module, port = sink.split(".", 1)
        self._put_as(keys.mediated(self.robot, module, port), msg, header)

    def _stepped(self, t: float, module: str, reset: bool, new: list[tuple[str, str, int]]) -> None:
        """A module's step, journalled as its runner journals it: ``replay --into`` then gives the
        module exactly what it had."""
        self.t = t
        self._send(keys.journal(self.robot, module), module, Journal(t, reset, False, tuple(new)))

    def frame(self, steps: Lockstep) -> None:
        """After each frame: the ground truth, and the states that changed."""
        sim = steps.base.sim
        self.t = sim.t
        (x, y), th = sim.body.position, sim.body.angle
        cv, cw = steps.base.last_command
        self._send(keys.sim(self.robot, "pose"), "sim", Odometry(x, y, th, sim.collisions, cv, cw))
        for name, inst in steps.insts.items():
            state = inst.module.state if inst.alive else "killed"
            said = self._said.get(name)
            if said is None or said[0] != state or self.t - said[1] >= 1.0:
                self._said[name] = (state, self.t)
                node = steps.system.modules[name].node
                st = Status(name, node, "robot", "lockstep", 0, 0.0, state, {}, "", "")
                self._send(keys.status(self.robot, name), name, st)
        if self.t - self._wires_at >= WIRES_EVERY - 1e-9:
            self._wires_at = self.t
            wires = Wires("robot", tuple(steps.plan.rows(self.t)))
            self._send(keys.status(self.robot, "wires@robot"), "mediator@robot", wires)

    def close(self) -> None:
        self.rec.close()


def default_patterns(robot: str) -> list[str]:
    return [f"{keys.root(robot)}/**"]


READY = "recording"  # the first word the recorder says once it is subscribed (the launcher waits for it)


def metadata(robot: str, system: str | None = None, **more: object) -> dict[str, str]:
    """What a recording says about itself: the robot, the versions, the system and its wiring files'
    text, and whatever else is known (world, seed)."""
    import platform

    from . import __version__

    meta = {"robot": robot, "subsume": __version__, "python": platform.python_version()}
    if system:
        from . import wiring

        s = wiring.load(system, robot)
        meta["system"] = s.name
        meta["wiring"] = json.dumps({f: Path(f).read_text() for f in s.files})
    meta.update({k: str(v) for k, v in more.items() if v is not None})
    return meta


def run_recorder(
    bus: Any, out: str, patterns: list[str], meta: dict[str, str], stop: threading.Event, duration: float = 0.0
) -> Counter[str]:
    """Record ``patterns`` into ``out`` until ``stop`` is set (or ``duration`` seconds): the recorder
    process of ``subsume record`` and of ``up``/``sim run --record``; says READY once subscribed."""
    import sys

    with open(out, "wb") as f:
        r = McapRecorder(bus, f, patterns, meta)
        print(f"{READY} {', '.join(patterns)} into {out} (Ctrl-C stops)", file=sys.stderr, flush=True)
        stop.wait(duration or None)
        r.close()
    kept = f"{r.counts['messages']} messages on {len(r.channels)} keys"
    print(f"{out}: {kept} ({r.counts['undecodable']} undecodable, kept)", file=sys.stderr, flush=True)
    return r.counts


def read(path: str | Path) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Every message of a recording, in file order, as far as the file is whole (a recording cut by
    a kill is read up to its last complete chunk): (messages, summary)."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Chunk, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk

    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    out: list[dict[str, Any]] = []
    meta: dict[str, str] = {}
    whole = True
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, emit_chunks=True).records:
                recs = breakup_chunk(rec) if isinstance(rec, Chunk) else [rec]
                for r in recs:
                    if isinstance(r, Schema):
                        schemas[r.id] = r
                    elif isinstance(r, Channel):
                        channels[r.id] = r
                    elif isinstance(r, Metadata) and r.name == "subsume":
                        meta = dict(r.metadata)
                    elif isinstance(r, Message):
                        ch = channels[r.channel_id]
                        out.append({"key": ch.topic, "log": r.log_time, "publish": r.publish_time, "data": r.data})
        except (McapError, EOFError, ValueError, KeyError, OSError):
            whole = False  # cut short (a killed recorder): everything before the cut is above
    per_key = Counter(m["key"] for m in out)
    summary = {
        "messages": len(out),
        "channels": {
            ch.topic: {
                "schema": schemas[ch.schema_id].name if ch.schema_id in schemas else "",
                "messages": per_key[ch.topic],
            }
            for ch in channels.values()
        },
        "duration_s": (out[-1]["log"] - out[0]["log"]) / 1e9 if out else 0.0,
        "metadata": meta,
        "complete": whole,
    }
    return out, summary


def path_of(messages: list[dict[str, Any]], robot: str) -> tuple[str, dict[str, list[float]]]:
    """The robot's path in a recording: the simulator's ground truth (``sim/pose``) when there is one,
    else the base's odometry (a real robot); (which, {"t", "x", "y"})."""
    from .bus.messages import Odometry, decode
    from .errors import MessageError

    for source, key in (("ground truth", keys.sim(robot, "pose")), ("odometry", keys.out(robot, "robot", "odometry"))):
        t, x, y = [], [], []
        for m in messages:
            if m["key"] != key:
                continue
            try:
                h, msg = decode(m["data"])
            except MessageError:
                continue
            if isinstance(msg, Odometry):
                t.append(h.stamp)
                x.append(msg.x)
                y.append(msg.y)
        if x:
            return source, {"t": t, "x": x, "y": y}
    return "", {"t": [], "x": [], "y": []}


def control_rows(messages: list[dict[str, Any]], robot: str) -> list[dict[str, Any]]:
    """The mediators' views in a recording (their ``Wires`` heartbeats) as ``timeline`` rows, timed by
    the bus clock."""
    from .bus.messages import Wires, decode
    from .errors import MessageError

    rows = []
    prefix = keys.status(robot, "wires@")
    for m in messages:
        if not m["key"].startswith(prefix):
            continue
        try:
            h, msg = decode(m["data"])
        except MessageError:
            continue
        if isinstance(msg, Wires):
            rows.append({"t": h.stamp, "k": "wires", "control": {str(r[0]): str(r[1]) for r in msg.rows}})
    return rows
