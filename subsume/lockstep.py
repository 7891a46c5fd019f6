"""A whole control system in one process, in lock step with the simulator: no bus, no latency.

For debugging behaviours in isolation and tuning parameters fast (the paper's "debug each individual
behavior in isolation"); deterministic for a seed. It uses the same modules, the same wiring and the
same mediation logic as the distributed system — only the transport differs — so what it shows is what
the processes do, minus latency. The real thing is ``subsume sim run``.

``latency`` puts the latency back, deterministically: every message (sensor frames, each module's
outputs, motor commands) reaches its sink that many sim seconds after it was sent, at the simulator's
step (10 ms), and modules step on it there. A process-per-module robot at ``--speed 8`` sees a few
milliseconds per hop of wall time, that is 10-40 ms of sim time: what that does to a behaviour can be
seen, and replayed, without the processes.
"""

from __future__ import annotations

import heapq
import itertools
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field

from .bus.mediation import PASSED
from .bus.messages import Bump, Encoders, Header, Message, Odometry, Sonar, Velocity
from .nodes.module import Module, Ports, Slot
from .wiring import ROBOT, System

FRAME = 0.05


@dataclass
class _Inst:
    name: str
    module: Module
    ports: Ports
    pending: dict[str, Slot] = field(default_factory=dict)
    next_timer: float | None = None
    reset: bool = False
    alive: bool = True


class Lockstep:
    """Run ``system`` against a sim backend; ``tap`` sees every message a source sends."""

    def __init__(self, system: System, base: object, *, watchdog: float = 0.3, latency: float = 0.0) -> None:
        from .hardware.simbase import SimBase

        if not isinstance(base, SimBase):
            raise TypeError("lockstep runs only against the sim backend")
        self.system = system
        self.base = base
        self.watchdog = watchdog
        self.latency = latency  # [s] every message takes to reach its sink (0: within the frame)
        self.in_flight: list[tuple[float, int, str, str, Message, Header]] = []  # a heap by arrival
        self.sent = itertools.count()  # keeps messages due at the same time in the order they were sent
        self.t = 0.0
        self.plan = system.mediation_plan(None)
        self.insts: dict[str, _Inst] = {}
        for name, spec in system.modules.items():
            if name == ROBOT:
                continue
            mod = spec.cls(**spec.params)
            self.insts[name] = _Inst(name, mod, Ports(spec.cls.inputs))
        # source port -> [(sink module, sink port)] for unmediated wires
        self.direct: dict[str, list[tuple[str, str]]] = defaultdict(list)
        for sink, inp in system.inputs.items():
            if not system.is_mediated(sink) and inp.original:
                self.direct[inp.original].append(tuple(sink.split(".")))  # type: ignore[arg-type]
        self.resets: dict[str, list[str]] = defaultdict(list)
        for r in system.resets:
            self.resets[r.by].append(r.module)
        self.cmd: dict[str, tuple[float, float, float]] = {}
        # observers (tests, a recorder): every message sent (source port, message, header); each mediated
        # delivery (sink, message, header); each module's step (whether reset first, what was new where)
        self.taps: list[Callable[[float, str, Message, Header], None]] = []
        self.pass_taps: list[Callable[[float, str, Message, Header], None]] = []
        self.step_taps: list[Callable[[float, str, bool, list[tuple[str, str, int]]], None]] = []
        self.seq = 0

    def kill(self, module: str) -> None:
        self.insts[module].alive = False

    def revive(self, module: str) -> None:
        inst = self.insts[module]
        spec = self.system.modules[module]
        inst.module = spec.cls(**spec.params)
        inst.ports = Ports(spec.cls.inputs)
        inst.pending.clear()
        inst.next_timer = None
        inst.alive = True

    def _deliver(self, src: str, msg: Message) -> None:
        hdr = Header(src.split(".")[0], self.seq, self.t)
        self.seq += 1
        for tap in self.taps:
            tap(self.t, src, msg, hdr)
        targets = list(self.direct.get(src, []))
        for sink, fate in self.plan.dispatch(src, msg.kind, self.t):
            if fate == PASSED:
                targets.append(tuple(sink.split(".")))  # type: ignore[arg-type]
                for passed in self.pass_taps:
                    passed(self.t, sink, msg, hdr)
        for mod, port in targets:
            if self.latency > 0:
                heapq.heappush(self.in_flight, (self.t + self.latency, next(self.sent), mod, port, msg, hdr))
            else:
                self._arrive(mod, port, msg, hdr)
        for mod in self.resets.get(src, []):
            self.insts[mod].reset = True

    def _arrive(self, mod: str, port: str, msg: Message, hdr: Header) -> None:
        if mod == ROBOT:
            if isinstance(msg, Velocity):
                self.cmd[port] = (msg.v, msg.w, self.t)
            return
        inst = self.insts[mod]
        if inst.alive:
            inst.pending[port] = Slot(msg, hdr, self.t)

    def _land(self) -> None:
        """Hand over the messages whose latency has passed."""
        while self.in_flight and self.in_flight[0][0] <= self.t + 1e-9:
            _, _, mod, port, msg, hdr = heapq.heappop(self.in_flight)
            self._arrive(mod, port, msg, hdr)

    def _run_modules(self) -> None:
        # a few rounds per frame so that chains of modules settle within the frame, like the
        # distributed system does within a few milliseconds
        for _ in range(8):
            busy = False
            for inst in self.insts.values():
                if not inst.alive:
                    continue
                period = inst.module.period
                due = False
                if period is not None:
                    if inst.next_timer is None:
                        inst.next_timer = self.t + period
                        due = True
                    elif self.t >= inst.next_timer:
                        due = True
                        inst.next_timer += period
                if not (inst.pending or due or inst.reset):
                    continue
                busy = True
                for stepped in self.step_taps:
                    new = [(port, slot.header.src, slot.header.seq) for port, slot in inst.pending.items()]
                    stepped(self.t, inst.name, inst.reset, new)
                if inst.reset:
                    inst.module.reset()
                    inst.reset = False
                for port, slot in inst.pending.items():
                    inst.ports.put(port, *slot)
                inst.ports.begin_step(set(inst.pending))
                inst.pending = {}
                for port, msg in inst.module.step(inst.ports, self.t).items():
                    self._deliver(f"{inst.name}.{port}", msg)
            if not busy:
                return

    def command(self) -> tuple[float, float]:
        v = w = 0.0
        for cv, cw, at in self.cmd.values():
            if self.t - at <= self.watchdog:
                v += cv
                w += cw
        return v, w

    def run(self, duration: float, on_frame: Callable[[Lockstep], None] | None = None) -> None:
        sim = self.base.sim
        steps = max(1, round(FRAME / sim.dt))
        while self.t < duration - 1e-9:
            for k in range(steps):
                self.base.drive(*self.command())
                sim.step()
                self.t = sim.t
                if self.latency > 0 and k < steps - 1:
                    self._land()  # messages land between frames too, and modules step on them
                    self._run_modules()
            r = sim.read()
            x, y, th, s, v, w = r.odometry
            self._deliver("robot.sonar", Sonar(tuple(r.sonar or ()), sim.ring.max_range, sim.ring.angle0))
            self._deliver("robot.odometry", Odometry(x, y, th, s, v, w))
            self._deliver("robot.encoders", Encoders(*r.encoders))
            self._deliver("robot.bump", Bump(r.bump))
            self._land()
            self._run_modules()
            if on_frame is not None:
                on_frame(self)
