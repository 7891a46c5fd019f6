"""The mediator: suppressor and inhibitor nodes as a bus service.

It subscribes to the ``out`` keys of every source of a mediated wire whose sink runs on its host, decides
each message's fate with :mod:`subsume.bus.mediation`, and re-publishes the winners, byte for byte, on
the sink's ``in`` key — so ``subsume echo`` on the sink shows which source won. Decisions run on Zenoh's
callback thread under one lock: no queue, no extra thread hop. One mediator per host mediates the wires
whose sinks run there, so a host cut off from the others keeps mediating its own wires.

A source is known by the key it arrives on, never by the ``src`` it claims. A restarted mediator starts
with empty hold state: at worst one time constant of lower-priority traffic passes before the next
suppressor message re-establishes the hold.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

from ..errors import MessageError
from . import keys
from .config import BusSettings
from .mediation import PASSED, WRONG_KIND, Plan, SeqFilter
from .messages import Wires, decode, encode
from .process import BusProcess
from .session import Publisher

log = logging.getLogger("subsume.mediator")


class Mediator(BusProcess):
    node = "mediator"

    def __init__(
        self,
        settings: BusSettings,
        robot: str,
        plan: Plan,
        host: str,
        clock_mode: str = "auto",
        plan_for: Callable[[str], Plan] | None = None,
    ) -> None:
        super().__init__(settings, robot, f"mediator@{host}", clock_mode)
        self.host = host
        self.plan_for = plan_for
        self.plan = Plan()
        self._lock = threading.Lock()
        self._epoch = self.clock.epoch
        self._pubs_by_sink: dict[str, Publisher] = {}
        self._wires_pub = self.bus.publisher(keys.status(robot, f"wires@{host}"))
        self.counters.update({"passed": 0, "suppressed": 0, "inhibited": 0})
        self._filters: dict[str, SeqFilter] = {}
        self._subs: list[object] = []
        self.replan(plan)

    def replan(self, plan: Plan) -> None:
        """Mediate per ``plan`` from now on. An input whose sources are unchanged keeps its hold state,
        so attaching a layer elsewhere does not disturb who controls this wire."""
        for sub in self._subs:
            self.bus.unsubscribe(sub)
        self._subs.clear()
        with self._lock:
            for sink, mi in plan.inputs.items():
                old = self.plan.inputs.get(sink)
                if old is not None and [s.port for s in old.sources] == [s.port for s in mi.sources]:
                    plan.inputs[sink] = old
            self.plan = plan
            for sink, key in plan.sink_keys.items():
                if sink not in self._pubs_by_sink:
                    self._pubs_by_sink[sink] = self.bus.publisher(key)
        for src in sorted(set(plan.feeds) | set(plan.inhibits)):
            mod, port = src.split(".")
            self._filters.setdefault(src, SeqFilter())
            self._subs.append(self.bus.subscribe(keys.out(self.robot, mod, port), self._handler(src)))

    def rewire(self, system: str) -> None:
        if self.plan_for is not None:
            self.replan(self.plan_for(system))

    def _handler(self, src: str) -> Callable[[str, bytes], None]:
        sinks = self.plan.feeds.get(src, [])
        seq = self._filters[src]

        def handler(_key: str, payload: bytes) -> None:
            try:
                header, msg = decode(payload)
            except MessageError as err:
                self._drop_for(sinks, src, err)
                return
            if not seq.accept(header):
                self._drop_for(sinks, src, f"duplicate or out-of-order seq {header.seq}")
                return
            self.counters["in"] += 1
            with self._lock:
                now = self.clock.now()
                if self._epoch != self.clock.epoch:
                    self._epoch = self.clock.epoch
                    for mi in self.plan.inputs.values():
                        mi.forget()
                for sink, fate in self.plan.dispatch(src, msg.kind, now):
                    if fate == WRONG_KIND:
                        self.drop(sink, f"{msg.kind} message from {src}, wire carries {self.plan.kinds[sink]}")
                        continue
                    self.counters[fate] += 1
                    if fate == PASSED:
                        self._pubs_by_sink[sink].put(payload)
                        self.counters["out"] += 1

        return handler

    def _drop_for(self, sinks: list[str], src: str, err: object) -> None:
        with self._lock:
            for sink in sinks:
                self.plan.inputs[sink].dropped += 1
        self.drop(src, err if isinstance(err, Exception) else str(err))

    def rows(self) -> list[tuple[str | int | float, ...]]:
        with self._lock:
            return self.plan.rows(self.clock.now())

    def step(self) -> float | None:
        msg = Wires(self.host, tuple(self.rows()))
        self._wires_pub.put(encode(msg, self._header("wires", self.clock.now())))
        return 0.2

    def run(self) -> int:
        self.install_signals()
        self.announce()
        log.info("mediator@%s mediating %d inputs", self.host, len(self.plan.inputs))
        try:
            self.loop(self.step)
        finally:
            self.close()
        return 0
