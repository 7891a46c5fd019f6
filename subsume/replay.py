"""Replaying a recording: back onto the bus in bus-clock order, or into one module alone.

``republish`` puts the recorded payloads back on their keys, paced by their bus-clock stamps, so that
``echo``, ``wires``, a plot or a live layer run on a past run. ``into`` is the paper's debugging in
isolation: one module alone, fed what it had in the run, its outputs compared with the ones it sent.
A module is a pure state machine, so they match — exactly when the recording holds the module's
journal (``up``/``sim run --record`` turn it on: its runner says, each step, the bus time and which
messages were new on which ports). Without one (``subsume record`` joining a running robot), the
inputs are fed in bus-clock order at their stamps: modules whose inputs come in causal order still
match, but a recording of separate processes cannot say in which order two inputs sent within a hop's
latency of each other reached the module, nor the bus time its process read (each extrapolates the
clock itself), so modules that mix streams by time (TURN, FEELFORCE) can differ for that; and a
recording begun mid-run lacks what the module remembered.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from .bus import keys
from .bus.messages import Clock, Journal, Message, Signal, decode, peek_kind
from .errors import ConfigError, MessageError
from .nodes.module import Ports
from .wiring import System

OTHER_CLOCK = 3600.0  # [s] a stamp this far from the bus time so far is on another clock
LAG_OVER = 20  # a module's lag behind its inputs, as the last this many matched outputs show it


def select(
    messages: list[dict[str, Any]], include: Sequence[str] = (), exclude: Sequence[str] = ()
) -> list[dict[str, Any]]:
    """The messages whose keys match an ``include`` pattern (all if none) and no ``exclude`` one, in
    bus-clock order. A payload without a stamp, or stamped on another clock (a process sends on wall
    time until it hears the simulator's clock), keeps its place after the message before it."""
    out: list[tuple[int, float, int, dict[str, Any]]] = []
    epoch, last = 0, -math.inf
    for i, m in enumerate(messages):
        kind, stamp = peek_kind(m["data"])
        if kind == Clock.kind and epoch == 0 and stamp is not None:
            epoch, last = 1, stamp  # the simulator's clock begins: what came before ran on wall time
        elif stamp is not None and not (epoch and abs(stamp - last) > OTHER_CLOCK):
            last = stamp
        if include and not any(keys.includes(p, m["key"]) for p in include):
            continue
        if any(keys.includes(p, m["key"]) for p in exclude):
            continue
        out.append((epoch, last, i, m))
    out.sort(key=lambda x: x[:3])
    return [x[3] for x in out]


def republish(
    bus: Any,
    messages: list[dict[str, Any]],
    speed: float = 1.0,
    stop: threading.Event | None = None,
    progress: Callable[[int], None] | None = None,
) -> int:
    """Put ``messages`` (from ``select``) back on the bus at ``speed`` times their bus-clock pace;
    returns how many were put."""
    stop = stop or threading.Event()
    start, t0, n = time.monotonic(), None, 0
    for m in messages:
        _, stamp = peek_kind(m["data"])
        if stamp is not None:
            t0 = stamp if t0 is None else t0
            wait = (stamp - t0) / speed - (time.monotonic() - start)
            if wait > 0 and stop.wait(wait):
                break
        if stop.is_set():
            break
        bus.put(m["key"], m["data"])
        n += 1
        if progress is not None and n % 500 == 0:
            progress(n)
    return n


@dataclass
class Difference:
    """The first output that differs: its port, its place in that port's sequence and what each run said."""

    port: str
    index: int
    t: float
    recorded: Message | None
    replayed: Message | None

    def __str__(self) -> str:
        def show(m: Message | None) -> str:
            return "nothing" if m is None else repr(m)

        said = f"recorded {show(self.recorded)}, replayed {show(self.replayed)}"
        return f"{self.port} #{self.index} (t = {self.t:.3f} s): {said}"


@dataclass
class IntoReport:
    module: str
    fed: int = 0  # input messages given to the module
    steps: int = 0
    dropped: int = 0  # recorded inputs that did not decode (the runner drops them too)
    recorded: dict[str, int] = field(default_factory=dict)  # outputs per port in the recording
    replayed: dict[str, int] = field(default_factory=dict)
    matched: dict[str, int] = field(default_factory=dict)
    first: Difference | None = None
    journaled: bool = False  # stepped as the runner's journal says (exact), not by the inputs' stamps
    missing: int = 0  # journaled inputs the recording does not hold (the recorder lost them)

    @property
    def same(self) -> bool:
        return self.first is None and self.recorded == self.replayed


def same_message(a: Message, b: Message, tolerance: float) -> bool:
    """The same kind and fields, floats within ``tolerance`` (relative and absolute)."""
    if type(a) is not type(b):
        return False
    for x, y in zip(a, b, strict=True):
        xs, ys = (x, y) if isinstance(x, tuple) and isinstance(y, tuple) else ((x,), (y,))
        if len(xs) != len(ys):
            return False
        for u, v in zip(xs, ys, strict=True):
            if isinstance(u, float) and isinstance(v, float):
                if not math.isclose(u, v, rel_tol=tolerance, abs_tol=tolerance):
                    return False
            elif u != v:
                return False
    return True


def into(
    messages: Iterable[dict[str, Any]],
    system: System,
    module: str,
    params: dict[str, Any] | None = None,
    tolerance: float = 1e-9,
    tail: float = 0.25,
) -> IntoReport:
    """Run ``module`` of ``system`` alone on the recorded ``messages`` (as ``record.read`` gives
    them) and compare its outputs with the recorded ones, but for the last ``tail`` bus seconds
    (and the module's own lag behind its inputs, as the recording ended).
    When the recording holds the module's journal, each step is the runner's own: the same inputs,
    in the same order, at the same bus time."""
    messages = list(messages)
    spec = system.modules.get(module)
    if spec is None:
        names = ", ".join(sorted(system.modules))
        raise ConfigError(f"system {system.name!r} has no module {module!r}; it has {names}", entry=module)
    cls = spec.cls
    merged = {**spec.params, **(params or {})}
    cls.make_params(merged, where="--param")
    m = cls(**merged)
    robot = system.robot
    port_of = {key: port for port, key in system.routes(module).items()}
    resets = set(system.reset_keys(module)) | {keys.control(robot, module, "reset")}
    inhibit = keys.control(robot, module, "inhibit")
    out_port = {keys.out(robot, module, p): p for p in cls.outputs}
    clock_key = keys.clock(robot)
    ports = Ports(cls.inputs)
    unseen: set[str] = set()
    rep = IntoReport(module)
    recorded: dict[str, list[tuple[float, Message]]] = {p: [] for p in cls.outputs}
    replayed: dict[str, list[tuple[float, Message]]] = {p: [] for p in cls.outputs}
    inhibited_until: float = -math.inf
    next_timer: float | None = None

    def step(now: float, due: bool = False, reset: bool = False) -> None:
        nonlocal next_timer
        if reset:
            m.reset()
        if m.period is not None:
            if next_timer is None:
                next_timer, due = now + m.period, True
            elif now >= next_timer:
                next_timer, due = max(next_timer + m.period, now), True
        if not (unseen or due or reset):
            return
        ports.begin_step(frozenset(unseen))
        unseen.clear()
        rep.steps += 1
        outs = m.step(ports, now)
        if now >= inhibited_until:
            for p, msg in outs.items():
                replayed[p].append((now, msg))

    journal_key = keys.journal(robot, module)
    if any(x["key"] == journal_key for x in messages):
        end = _journaled(messages, journal_key, port_of, out_port, m, ports, rep, recorded, replayed)
        return _compare(rep, cls.outputs, recorded, replayed, end - tail, tolerance)
    wanted = set(port_of) | resets | set(out_port) | {inhibit, clock_key}
    ordered = select([x for x in messages if x["key"] in wanted])
    end, clocked = -math.inf, False
    for rec in ordered:
        key = rec["key"]
        try:
            header, msg = decode(rec["data"])
        except MessageError:
            rep.dropped += key in port_of or key in resets
            continue
        if isinstance(msg, Clock) and not clocked:
            clocked, end, next_timer = True, -math.inf, None  # sim time begins: timers re-arm on it
        elif clocked and abs(header.stamp - end) > OTHER_CLOCK:
            continue  # sent on wall time before its sender heard the clock: when, in sim time, is unknown
        now = end = max(end, header.stamp)
        if m.period is not None and next_timer is not None:
            while next_timer <= now:  # the timer steps that came due before this message
                step(next_timer)
        if key == clock_key and isinstance(msg, Clock):
            if m.period is not None and next_timer is None:
                step(now)  # the first timer step comes as soon as the clock runs
        elif key in out_port:
            recorded[out_port[key]].append((header.stamp, msg))
        elif key in port_of:
            port = port_of[key]
            if isinstance(msg, cls.inputs[port]):
                ports.put(port, msg, header, now)
                unseen.add(port)
                rep.fed += 1
                step(now)
            else:
                rep.dropped += 1
        elif key in resets:
            step(now, reset=True)
        elif key == inhibit and isinstance(msg, Signal):
            inhibited_until = max(inhibited_until, now + (msg.value if msg.value > 0 else 1.0))
    return _compare(rep, cls.outputs, recorded, replayed, end - tail, tolerance)


Outs = dict[str, list[tuple[float, Message]]]


def _journaled(
    messages: list[dict[str, Any]],
    journal_key: str,
    port_of: dict[str, str],
    out_port: dict[str, str],
    m: Any,
    ports: Ports,
    rep: IntoReport,
    recorded: Outs,
    replayed: Outs,
) -> float:
    """Step ``m`` as its runner's journal says; returns the last step's bus time."""
    rep.journaled = True
    key_of = {port: key for key, port in port_of.items()}
    held: dict[tuple[str, str, int], tuple[Any, Message]] = {}  # (key, sender, seq) -> message
    steps: list[tuple[int, Journal]] = []
    for rec in messages:
        key = rec["key"]
        try:
            header, msg = decode(rec["data"])
        except MessageError:
            rep.dropped += key in port_of
            continue
        if key == journal_key and isinstance(msg, Journal):
            steps.append((header.seq, msg))
        elif key in out_port:
            recorded[out_port[key]].append((header.stamp, msg))
        elif key in port_of:
            held[(key, header.src, header.seq)] = (header, msg)
    end = -math.inf
    for _, j in sorted(steps, key=lambda x: x[0]):
        if j.reset:
            m.reset()
        new = set()
        for port, src, seq in j.inputs:
            got = held.get((key_of.get(str(port), ""), str(src), int(seq)))
            if got is None:
                rep.missing += 1
                continue
            ports.put(str(port), got[1], got[0], j.now)
            new.add(str(port))
            rep.fed += 1
        ports.begin_step(frozenset(new))
        rep.steps += 1
        outs = m.step(ports, j.now)
        if not j.inhibited:
            for p, msg in outs.items():
                replayed[p].append((j.now, msg))
        end = j.now
    return end


def _compare(
    rep: IntoReport, outputs: Iterable[str], recorded: Outs, replayed: Outs, cut: float, tolerance: float
) -> IntoReport:
    """Match each port's outputs in order; an output either side has from after ``cut`` (the
    recording's last moments, which may not have reached the recorder) is not a difference. Nor is
    one from within the module's own lag of it: fed by the inputs' stamps, a replayed output is
    stamped with its input's, the recorded one with the bus time its process stepped at, and a
    process descheduled as the recording ended (a loaded machine) sent its last outputs too late
    to be recorded, that much later than their inputs."""
    for p in outputs:
        a, b = recorded[p], replayed[p]
        k = 0
        while k < min(len(a), len(b)) and same_message(a[k][1], b[k][1], tolerance):
            k += 1
        lag = max((a[i][0] - b[i][0] for i in range(max(0, k - LAG_OVER), k)), default=0.0)
        if k < max(len(a), len(b)) and min(x[0] for x in (a[k : k + 1] + b[k : k + 1])) > cut - max(0.0, lag):
            a, b = a[:k], b[:k]
        rep.recorded[p], rep.replayed[p], rep.matched[p] = len(a), len(b), k
        if k < max(len(a), len(b)):
            t = (a[k] if k < len(a) else b[k])[0]
            d = Difference(p, k, t, a[k][1] if k < len(a) else None, b[k][1] if k < len(b) else None)
            if rep.first is None or d.t < rep.first.t:
                rep.first = d
    return rep
