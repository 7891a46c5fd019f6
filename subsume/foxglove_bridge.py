"""A robot's bus as Foxglove sees it: the sonar ring as a laser scan, the pose and path in an ``odom``
frame, who controls each mediated wire, and each module's state.

One ``Translator`` turns subsume messages into Foxglove's (``foxglove-sdk``), logging them on its
context; the context's sink is either a live WebSocket server (``subsume view --foxglove``: open
Foxglove and connect to ws://host:8765) or an MCAP file with Foxglove's schemas (``subsume export``: a
recording made by ``subsume record`` keeps subsume's msgpack, which Foxglove cannot decode).
"""

from __future__ import annotations

import math
import threading
from collections import deque
from typing import Any

from .bus import keys
from .bus.messages import Odometry, Sonar, Status, Wires, decode
from .errors import MessageError, SubsumeError

ODOM, BASE = "odom", "base_link"
PATH_POINTS = 2000  # poses of the path kept (and sent with each update)

STATE_SCHEMA = {
    "type": "object",
    "title": "subsume module states",
    "properties": {"states": {"type": "object", "additionalProperties": {"type": "string"}}},
}
WIRES_SCHEMA = {
    "type": "object",
    "title": "subsume mediated wires",
    "properties": {
        "host": {"type": "string"},
        "control": {"type": "object", "additionalProperties": {"type": "string"}},
    },
}


def sdk() -> Any:
    """The foxglove-sdk package, or an error that says how to get it."""
    try:
        import foxglove
    except ImportError:
        raise SubsumeError("Foxglove needs the foxglove-sdk package: pip install 'subsume[foxglove]'") from None
    return foxglove


class Translator:
    """Feed it (key, payload, time); it logs the Foxglove messages on ``context``'s channels."""

    def __init__(self, robot: str, context: Any) -> None:
        import foxglove
        from foxglove import channels

        self.robot = robot
        self.scan = channels.LaserScanChannel("/sonar", context=context)
        self.pose = channels.PoseInFrameChannel("/pose", context=context)
        self.path = channels.PosesInFrameChannel("/path", context=context)
        self.tf = channels.FrameTransformsChannel("/tf", context=context)
        self.states = foxglove.Channel("/modules", schema=STATE_SCHEMA, context=context)
        self.wires = foxglove.Channel("/wires", schema=WIRES_SCHEMA, context=context)
        self.lock = threading.Lock()
        self.trail: deque[tuple[float, float, float]] = deque(maxlen=PATH_POINTS)
        self.state: dict[str, str] = {}
        self.truth = False  # ground truth heard: it wins over odometry for the pose
        self.counts = {"translated": 0, "dropped": 0}
        self.sonar_key = keys.out(robot, "robot", "sonar")
        self.odo_key = keys.out(robot, "robot", "odometry")
        self.truth_key = keys.sim(robot, "pose")
        self.status_prefix = keys.status(robot, "")

    def listens_to(self) -> list[str]:
        """What it listens to on the bus."""
        return [self.sonar_key, self.odo_key, self.truth_key, keys.status(self.robot)]

    def feed(self, key: str, payload: bytes, log_time: int) -> None:
        try:
            _, msg = decode(payload)
        except MessageError:
            self.counts["dropped"] += 1
            return
        with self.lock:
            if key == self.sonar_key and isinstance(msg, Sonar):
                self._scan(msg, log_time)
            elif key in (self.truth_key, self.odo_key) and isinstance(msg, Odometry):
                if key == self.truth_key:
                    self.truth = True
                elif self.truth:
                    return
                self._pose(msg, log_time)
            elif key.startswith(self.status_prefix) and isinstance(msg, Wires):
                control = {str(r[0]): str(r[1]) for r in msg.rows}
                self.wires.log({"host": msg.host, "control": control}, log_time=log_time)
            elif key.startswith(self.status_prefix) and isinstance(msg, Status):
                self.state[msg.module] = msg.state
                self.states.log({"states": dict(sorted(self.state.items()))}, log_time=log_time)
            else:
                return
            self.counts["translated"] += 1

    def _stamp(self, log_time: int) -> Any:
        from foxglove.messages import Timestamp

        return Timestamp(log_time // 1_000_000_000, log_time % 1_000_000_000)

    def _scan(self, msg: Sonar, log_time: int) -> None:
        from foxglove.messages import LaserScan

        n = len(msg.ranges)
        step = 2 * math.pi / n if n else 0.0
        ranges = [r if r < msg.max_range else math.inf for r in msg.ranges]
        self.scan.log(
            LaserScan(
                timestamp=self._stamp(log_time),
                frame_id=BASE,
                start_angle=msg.angle0,
                end_angle=msg.angle0 + step * (n - 1),
                ranges=ranges,
            ),
            log_time=log_time,
        )

    def _pose(self, msg: Odometry, log_time: int) -> None:
        from foxglove.messages import (
            FrameTransform,
            FrameTransforms,
            Pose,
            PoseInFrame,
            PosesInFrame,
            Quaternion,
            Vector3,
        )

        def pose(x: float, y: float, th: float) -> Any:
            return Pose(
                position=Vector3(x=x, y=y, z=0.0), orientation=Quaternion(z=math.sin(th / 2), w=math.cos(th / 2))
            )

        ts = self._stamp(log_time)
        self.trail.append((msg.x, msg.y, msg.theta))
        self.pose.log(PoseInFrame(timestamp=ts, frame_id=ODOM, pose=pose(msg.x, msg.y, msg.theta)), log_time=log_time)
        self.path.log(
            PosesInFrame(timestamp=ts, frame_id=ODOM, poses=[pose(*p) for p in self.trail]), log_time=log_time
        )
        q = Quaternion(z=math.sin(msg.theta / 2), w=math.cos(msg.theta / 2))
        tf = FrameTransform(
            timestamp=ts, parent_frame_id=ODOM, child_frame_id=BASE, translation=Vector3(x=msg.x, y=msg.y), rotation=q
        )
        self.tf.log(FrameTransforms(transforms=[tf]), log_time=log_time)


def serve(bus: Any, robot: str, host: str, port: int, stop: threading.Event) -> dict[str, int]:
    """A live Foxglove WebSocket server on ``host:port`` showing ``robot`` until ``stop``."""
    import time

    foxglove = sdk()
    ctx = foxglove.Context()
    server = foxglove.start_server(name=f"subsume {robot}", host=host, port=port, context=ctx)
    t = Translator(robot, ctx)
    try:
        for k in t.listens_to():
            bus.subscribe(k, lambda key, payload: t.feed(key, payload, time.time_ns()))
        stop.wait()
    finally:
        server.stop()
    return t.counts


def export(messages: list[dict[str, Any]], robot: str, out: str) -> dict[str, int]:
    """Write a recording's messages (``record.read``) to ``out`` as an MCAP with Foxglove's schemas."""
    foxglove = sdk()
    ctx = foxglove.Context()
    writer = foxglove.open_mcap(out, allow_overwrite=True, context=ctx)
    t = Translator(robot, ctx)
    wanted = (t.sonar_key, t.odo_key, t.truth_key)
    try:
        for m in messages:
            if m["key"] in wanted or m["key"].startswith(t.status_prefix):
                t.feed(m["key"], m["data"], m["log"])
    finally:
        writer.close()
    return t.counts
