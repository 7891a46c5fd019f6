"""Runs one behaviour module as one OS process.

Zenoh's callback threads only file each message into its port's single-slot register (the paper's
"input ports hold the latest message"; an overwritten message is counted, never queued) and wake the
loop. The loop owns the module: it applies reset and inhibit, steps the module on new input or when its
timer falls due on the bus clock, and publishes what the step returns.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Mapping

from ..errors import MessageError
from ..nodes.module import Module, Ports, Slot
from . import keys
from .config import BusSettings
from .mediation import SeqFilter
from .messages import Message, Signal, decode
from .process import BusProcess

log = logging.getLogger("subsume.runner")


class ModuleRunner(BusProcess):
    def __init__(
        self,
        settings: BusSettings,
        robot: str,
        name: str,
        module: Module,
        routes: Mapping[str, str],
        reset_keys: list[str] = (),  # type: ignore[assignment]
        clock_mode: str = "auto",
        node: str = "",
    ) -> None:
        super().__init__(settings, robot, name, clock_mode)
        self.module = module
        self.node = node or type(module).__name__.lower()
        self.ports = Ports(type(module).inputs)
        self._lock = threading.Lock()
        self._pending: dict[str, Slot] = {}
        self._reset_requested = False
        self._inhibited_until = -math.inf
        self._next_timer: float | None = None
        self._epoch = -1
        self.counters.update({"overwritten": 0, "inhibited": 0, "steps": 0, "resets": 0, "errors": 0})
        self._out_keys = {p: keys.out(robot, name, p) for p in type(module).outputs}
        for port, key in routes.items():
            if port not in type(module).inputs:
                raise MessageError(f"route for undeclared port {port!r}")
            self.bus.subscribe(key, self._make_handler(port))
        for key in reset_keys:
            self.bus.subscribe(key, self._on_reset_wire)

    def _make_handler(self, port: str):  # type: ignore[no-untyped-def]
        kind = type(self.module).inputs[port]
        seq = SeqFilter()

        def handler(_key: str, payload: bytes) -> None:
            try:
                header, msg = decode(payload)
            except MessageError as err:
                self.drop(port, err)
                return
            if not isinstance(msg, kind):
                self.drop(port, f"{msg.kind} message on a {kind.kind} port")
                return
            if not seq.accept(header):
                self.drop(port, f"duplicate or out-of-order seq {header.seq} from {header.src}")
                return
            with self._lock:
                if port in self._pending:
                    self.counters["overwritten"] += 1
                self._pending[port] = Slot(msg, header, self.clock.now())
                self.counters["in"] += 1
            self.wake.set()

        return handler

    def _on_reset_wire(self, _key: str, payload: bytes) -> None:
        try:
            decode(payload)
        except MessageError as err:
            self.drop("reset", err)
            return
        with self._lock:
            self._reset_requested = True
        self.wake.set()

    def control(self, cmd: str, msg: Message) -> None:
        if cmd == "reset":
            with self._lock:
                self._reset_requested = True
        elif cmd == "inhibit" and isinstance(msg, Signal):
            T = msg.value if msg.value > 0 else 1.0
            self._inhibited_until = max(self._inhibited_until, self.clock.now() + T)

    def state(self) -> str:
        if self.clock.mode == "sim" and not self.clock.ready.is_set():
            return "waiting-clock"
        if self.clock.now() < self._inhibited_until:
            return f"inhibited:{self.module.state}"
        return self.module.state

    def step_once(self) -> float | None:
        """One pass of the loop; returns the wall timeout until the next timer step."""
        if not self.clock.ready.is_set():
            return None
        now = self.clock.now()
        with self._lock:
            pending, self._pending = self._pending, {}
            reset, self._reset_requested = self._reset_requested, False
        if self._epoch != self.clock.epoch:  # wall -> sim switch: re-arm timers on the new clock
            self._epoch = self.clock.epoch
            self._next_timer = None
            self._inhibited_until = -math.inf
        if reset:
            self.module.reset()
            self.counters["resets"] += 1
        for port, slot in pending.items():
            self.ports.put(port, slot)
        period = self.module.period
        due = False
        if period is not None:
            if self._next_timer is None:  # the first timer step comes at once (WANDER's first heading)
                self._next_timer = now + period
                due = True
            elif now >= self._next_timer:
                due = True
                self._next_timer = max(self._next_timer + period, now)
        if pending or due or reset:
            self.ports.begin_step(set(pending))
            try:
                outputs = self.module.step(self.ports, now)
            except Exception as err:  # a faulty module must not take its process down
                self.counters["errors"] += 1
                self.ratelog.warning(f"step:{self.name}", "%s: step failed: %r", self.name, err)
                outputs = {}
            self.counters["steps"] += 1
            if outputs:
                if now < self._inhibited_until:
                    self.counters["inhibited"] += len(outputs)
                else:
                    for port, msg in outputs.items():
                        key = self._out_keys.get(port)
                        if key is None:
                            self.counters["errors"] += 1
                            self.ratelog.warning(f"port:{port}", "%s: undeclared output %r", self.name, port)
                            continue
                        self.publish(key, port, msg, now)
        if self._next_timer is None:
            return None
        return self.clock.wall(self._next_timer - self.clock.now())

    def run(self) -> int:
        self.install_signals()
        self.announce()
        log.info("%s (%s) running, pid-wide clock %s", self.name, self.node, self.clock.mode)
        try:
            self.loop(self.step_once)
        finally:
            self.close()
        return 0


def wait_clock(runner: BusProcess, timeout: float) -> bool:
    """Block until the bus clock is ready (a sim clock arrived) or ``timeout`` wall seconds pass."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not runner.stop.is_set():
        if runner.clock.ready.wait(0.1):
            return True
    return runner.clock.ready.is_set()
