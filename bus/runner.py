"""Runs one behaviour module as one OS process.

A message is filed into its port's single-slot register (the paper's "input ports hold the latest
message"; one overwritten before a step saw it is counted, never queued) and the module is stepped at
once, on the Zenoh thread that delivered it, under the module's lock: no thread hop on the reflex path
(a hop to the main loop cost ~0.2 ms per module, measured). The main loop steps the module when its
timer falls due on the bus clock, and sends the heartbeat — unless a step has been running for too
long, so a module whose step hangs goes stale even though Zenoh's threads keep its session alive.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from ..errors import MessageError
from ..nodes.module import Module, Ports, Slot
from . import keys
from .config import BusSettings
from .mediation import SeqFilter
from .messages import Message, Signal, decode
from .process import STALE_AFTER, BusProcess

log = logging.getLogger("subsume.runner")

#: Given a system (file or name), this module's routes (port -> key) and reset-wire keys in it.
RoutesFor = Callable[[str], tuple[dict[str, str], list[str]]]


class ModuleRunner(BusProcess):
    def __init__(
        self,
        settings: BusSettings,
        robot: str,
        name: str,
        module: Module,
        routes: Mapping[str, str],
        reset_keys: Sequence[str] = (),
        clock_mode: str = "auto",
        node: str = "",
        routes_for: RoutesFor | None = None,
    ) -> None:
        super().__init__(settings, robot, name, clock_mode)
        self.routes_for = routes_for
        self.module = module
        self.node = node or type(module).__name__.lower()
        self.ports = Ports(type(module).inputs)
        self._lock = threading.Lock()  # guards the pending registers
        self._step_lock = threading.Lock()  # one step at a time
        self._stepping_since: float | None = None
        self._pending: dict[str, Slot] = {}
        self._reset_requested = False
        self._inhibited_until = -math.inf
        self._next_timer: float | None = None
        self._epoch = -1
        self.counters.update({"overwritten": 0, "inhibited": 0, "steps": 0, "resets": 0, "errors": 0})
        self._out_keys = {p: keys.out(robot, name, p) for p in type(module).outputs}
        self._subs: dict[tuple[str, str], Any] = {}  # (port or "reset", key) -> subscriber
        self._route(routes, reset_keys)

    def _route(self, routes: Mapping[str, str], reset_keys: Sequence[str]) -> None:
        """Subscribe to exactly these keys: keep the unchanged, drop the gone, add the new."""
        for port in routes:
            if port not in type(self.module).inputs:
                raise MessageError(f"route for undeclared port {port!r}")
        want = {(p, k) for p, k in routes.items()} | {("reset", k) for k in reset_keys}
        for gone in set(self._subs) - want:
            self.bus.unsubscribe(self._subs.pop(gone))
        for port, key in sorted(want - set(self._subs)):
            handler = self._on_reset_wire if port == "reset" else self._make_handler(port)
            self._subs[(port, key)] = self.bus.subscribe(key, handler)

    def rewire(self, system: str) -> None:
        if self.routes_for is None:
            return
        routes, resets = self.routes_for(system)
        self._route(routes, resets)

    def _make_handler(self, port: str):  # type: ignore[no-untyped-def]
        kind = type(self.module).inputs[port]
        seq = SeqFilter()

        def handler(_key: str, payload: bytes) -> None:
            got = self.receive(port, payload, kind, seq)
            if got is None:
                return
            header, msg = got
            with self._lock:
                if port in self._pending:
                    self.counters["overwritten"] += 1
                self._pending[port] = Slot(msg, header, self.clock.now())
                self.counters["in"] += 1
            self.step_now()

        return handler

    def step_now(self) -> None:
        """Step at once with whatever is pending (from a Zenoh thread, or the loop)."""
        with self._step_lock:
            self._stepping_since = time.monotonic()
            try:
                self.step_once()
            finally:
                self._stepping_since = None

    def stuck(self) -> bool:
        since = self._stepping_since
        return since is not None and time.monotonic() - since > STALE_AFTER / 2

    def _on_reset_wire(self, _key: str, payload: bytes) -> None:
        try:
            decode(payload)
        except MessageError as err:
            self.drop("reset", err)
            return
        with self._lock:
            self._reset_requested = True
        self.step_now()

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

    def _timer_step(self) -> float | None:
        with self._step_lock:
            return self.step_once()

    def run(self) -> int:
        self.install_signals()
        self.announce()
        log.info("%s (%s) running, pid-wide clock %s", self.name, self.node, self.clock.mode)
        try:
            self.loop(self._timer_step)
        finally:
            self.close()
        return 0
