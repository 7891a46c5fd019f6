"""Runs one behaviour module as one OS process.

A message is filed into its port's single-slot register (the paper's "input ports hold the latest
message") and the module is stepped at once, on the Zenoh thread that delivered it, under the step
lock: no thread hop on the reflex path (a hop to the main loop cost ~0.2 ms per module, measured). The
main loop steps the module when its timer falls due on the bus clock, and sends the heartbeat — unless
a step has been running for too long, so a module whose step hangs goes stale even though Zenoh's
threads keep its session alive. Until a simulator's clock has ticked, messages wait in their
registers (one overwritten unseen is counted) and no step runs.

This is the per-message path of every module, run with cold caches after the process slept: it is
kept to few calls (measured: each one costs a microsecond or more there).
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from ..errors import MessageError
from ..nodes.module import Module, Ports
from . import keys
from .config import BusSettings
from .mediation import SeqFilter
from .messages import Encoder, Journal, Message, Signal, decode
from .process import STALE_AFTER, BusProcess
from .session import Publisher

log = logging.getLogger("subsume.runner")

#: "1": every step is journaled on ``journal/<module>`` (``up``/``sim run --record`` set it), so that a
#: recording holds what each module had when it stepped, and ``replay --into`` is exact.
JOURNAL_ENV = "SUBSUME_JOURNAL"

#: Given a system (file or name), this module's routes (port -> key) and reset-wire keys in it.
RoutesFor = Callable[[str], tuple[dict[str, str], list[str]]]


class _Output:
    """One output port: its publisher and the sequence number of its next message."""

    __slots__ = ("pub", "seq")

    def __init__(self, pub: Publisher) -> None:
        self.pub = pub
        self.seq = 0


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
        self._step_lock = threading.Lock()  # one step at a time; guards the registers and _unseen
        self._stepping_since: float | None = None
        self._unseen: set[str] = set()  # ports written since the last step
        self._reset_requested = False  # set from any thread, taken by the next step
        self._inhibited_until = -math.inf
        self._next_timer: float | None = None
        self._epoch = -1
        self.counters.update({"overwritten": 0, "inhibited": 0, "steps": 0, "resets": 0, "errors": 0})
        self._outs = {p: _Output(self.bus.publisher(keys.out(robot, name, p))) for p in type(module).outputs}
        self._encode = Encoder()  # used under the step lock only
        self._journal: _Output | None = None
        if os.environ.get(JOURNAL_ENV) == "1":
            self._journal = _Output(self.bus.publisher(keys.journal(robot, name)))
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
        counters, unseen, ports, clock = self.counters, self._unseen, self.ports, self.clock

        def handler(_key: str, payload: bytes) -> None:
            got = self.receive(port, payload, kind, seq)
            if got is None:
                return
            with self._step_lock:
                self._stepping_since = time.monotonic()
                try:
                    if port in unseen:
                        counters["overwritten"] += 1
                    now = clock.now()
                    ports.put(port, got[1], got[0], now)
                    unseen.add(port)
                    counters["in"] += 1
                    self.step_once(now)
                finally:
                    self._stepping_since = None

        return handler

    def step_now(self) -> None:
        """Step at once (a reset arrived): from a Zenoh thread."""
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
        self._reset_requested = True
        self.step_now()

    def control(self, cmd: str, msg: Message) -> None:
        if cmd == "reset":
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

    def step_once(self, now: float | None = None) -> float | None:
        """One pass of the loop, under the step lock, at bus time ``now`` (default: the clock's);
        returns the wall timeout until the next timer step."""
        clock = self.clock
        if not clock.ready.is_set():
            return None
        if now is None:
            now = clock.now()
        if self._epoch != clock.epoch:  # wall -> sim switch: re-arm timers on the new clock
            self._epoch = clock.epoch
            self._next_timer = None
            self._inhibited_until = -math.inf
            self.ports.restamp(now)  # and what the ports hold arrived, as far as the module can tell, now
        reset = self._reset_requested
        if reset:  # a request made while this runs is merged into this reset, or taken by the next step
            self._reset_requested = False
            self.module.reset()
            self.counters["resets"] += 1
        period = self.module.period
        due = False
        if period is not None:
            if self._next_timer is None:  # the first timer step comes at once (WANDER's first heading)
                self._next_timer = now + period
                due = True
            elif now >= self._next_timer:
                due = True
                self._next_timer = max(self._next_timer + period, now)
        if self._unseen or due or reset:
            self.ports.begin_step(frozenset(self._unseen))
            if self._journal is not None:
                self._write_journal(self._journal, now, reset)
            self._unseen.clear()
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
                        out = self._outs.get(port)
                        if out is None:
                            self.counters["errors"] += 1
                            self.ratelog.warning(f"port:{port}", "%s: undeclared output %r", self.name, port)
                            continue
                        out.pub.put(self._encode(msg, self.name, out.seq, now, self.boot))
                        out.seq += 1
                        self.counters["out"] += 1
        if self._next_timer is None:
            return None
        return clock.wall(self._next_timer - clock.now())

    def _write_journal(self, j: _Output, now: float, reset: bool) -> None:
        rows = []
        for port in sorted(self._unseen):
            h = self.ports.header(port)
            if h is not None:
                rows.append((port, h.src, h.seq))
        entry = Journal(now, reset, now < self._inhibited_until, tuple(rows))
        j.pub.put(self._encode(entry, self.name, j.seq, now, self.boot))
        j.seq += 1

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
