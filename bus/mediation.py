"""Suppression and inhibition as pure logic (Brooks 1986, Figure 2c), with no bus in sight.

One :class:`MediatedInput` per sink port. Its sources are in priority order: the wire's original
source first, then each suppressor, lowest layer first. A message from source *i* is transmitted unless

- an inhibitor of source *i* sent within its time constant (the output "transmits nothing"), or
- a higher-priority source *j > i* sent a transmittable message within *j*'s time constant T.

So when a suppressor goes silent for T, control reverts to the layer below by itself. All times are on
the bus clock. A malformed message never reaches here (it is dropped by the decoder), so it can never
suppress or inhibit anything.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .messages import Header

PASSED, SUPPRESSED, INHIBITED, WRONG_KIND = "passed", "suppressed", "inhibited", "wrong-kind"


@dataclass
class _Source:
    port: str
    T: float | None
    last: float = -math.inf
    inhibited_until: float = -math.inf
    passed: int = 0


@dataclass
class MediatedInput:
    sink: str
    sources: list[_Source] = field(default_factory=list)
    passed: int = 0
    suppressed: int = 0
    inhibited: int = 0
    dropped: int = 0
    last_winner: str = ""

    @classmethod
    def build(cls, sink: str, original: str | None, suppressors: list[tuple[str, float]]) -> MediatedInput:
        srcs = [_Source(original, None)] if original else []
        srcs += [_Source(port, T) for port, T in suppressors]
        return cls(sink, srcs)

    def index(self, port: str) -> int | None:
        for i, s in enumerate(self.sources):
            if s.port == port:
                return i
        return None

    def offer(self, port: str, now: float) -> str:
        """Decide the fate of a valid message from ``port`` arriving at ``now``."""
        i = self.index(port)
        if i is None:
            raise KeyError(port)
        src = self.sources[i]
        if now < src.inhibited_until:
            self.inhibited += 1
            return INHIBITED
        src.last = now
        for higher in self.sources[i + 1 :]:
            if higher.T is not None and now < higher.last + higher.T:
                self.suppressed += 1
                return SUPPRESSED
        src.passed += 1
        self.passed += 1
        self.last_winner = port
        return PASSED

    def inhibit(self, port: str, T: float, now: float) -> None:
        i = self.index(port)
        if i is not None:
            s = self.sources[i]
            s.inhibited_until = max(s.inhibited_until, now + T)

    def controller(self, now: float) -> tuple[str, float]:
        """The source currently in control and how long its hold lasts (0 for the original)."""
        for s in reversed(self.sources):
            if s.T is not None and now < s.last + s.T and now >= s.inhibited_until:
                return s.port, s.last + s.T - now
        if self.sources and self.sources[0].T is None:
            return self.sources[0].port, 0.0
        return "", 0.0

    def forget(self) -> None:
        """Drop all hold state (the clock jumped): at worst one time constant of lower traffic passes."""
        for s in self.sources:
            s.last = -math.inf
            s.inhibited_until = -math.inf


class SeqFilter:
    """Drops duplicates and reordered messages from one source, per boot of that source."""

    def __init__(self) -> None:
        self._boot: int | None = None
        self._seq = -1
        self.dropped = 0

    def accept(self, h: Header) -> bool:
        if h.boot != self._boot:
            self._boot, self._seq = h.boot, h.seq
            return True
        if h.seq <= self._seq:
            self.dropped += 1
            return False
        self._seq = h.seq
        return True


@dataclass
class Plan:
    """What one mediator does, compiled from a system: pure data, easy to test."""

    inputs: dict[str, MediatedInput] = field(default_factory=dict)  # sink -> state
    sink_keys: dict[str, str] = field(default_factory=dict)  # sink -> in key
    feeds: dict[str, list[str]] = field(default_factory=dict)  # source port -> sinks it feeds
    inhibits: dict[str, list[tuple[str, float]]] = field(default_factory=dict)  # inhibitor port -> [(target, T)]
    kinds: dict[str, str] = field(default_factory=dict)  # sink -> expected message kind

    def rows(self, now: float) -> list[tuple[str | int | float, ...]]:
        """Each mediated input at ``now``, as a mediator's ``Wires`` heartbeat reports it: sink, the
        source in control ("" if none), time left of its hold, passed, suppressed, inhibited, dropped."""
        out: list[tuple[str | int | float, ...]] = []
        for sink, mi in sorted(self.inputs.items()):
            who, left = mi.controller(now)
            out.append((sink, who, round(left, 4), mi.passed, mi.suppressed, mi.inhibited, mi.dropped))
        return out

    def dispatch(self, src: str, kind: str, now: float) -> list[tuple[str, str]]:
        """A valid message of ``kind`` from output ``src`` at ``now``: apply the inhibitions it carries,
        then decide its fate on every mediated input it feeds. Returns [(sink, fate)]."""
        for target, T in self.inhibits.get(src, []):
            for sink in self.feeds.get(target, []):
                self.inputs[sink].inhibit(target, T, now)
        fates = []
        for sink in self.feeds.get(src, []):
            if kind != self.kinds[sink]:
                self.inputs[sink].dropped += 1
                fates.append((sink, WRONG_KIND))
            else:
                fates.append((sink, self.inputs[sink].offer(src, now)))
        return fates
