"""What every subsume process on the bus has: a session, the bus clock, a liveliness token, a
heartbeat with counters, and control keys it obeys (reset, inhibit, kill).

The heartbeat is sent from the process's own loop, not from Zenoh's threads: a process whose loop is
stuck stops beating and is shown *stale* even though its session (and its liveliness token) live on.
"""

from __future__ import annotations

import logging
import os
import random
import socket
import threading
import time
from collections.abc import Callable
from typing import TypeVar

from ..errors import MessageError
from ..realtime import label as sched_label
from ..signals import stop_event_on_signals
from . import keys
from .clock import BusClock
from .config import ENV_DEPLOYMENT, ENV_DEPLOYMENT_HOST, ENV_SYSTEM, BusSettings
from .mediation import SeqFilter
from .messages import Header, Message, Rewire, Signal, Status, decode, decode_as, encode
from .session import Bus, Publisher, RateLimitedLog

log = logging.getLogger("subsume")
M = TypeVar("M", bound=Message)

#: Wall seconds between heartbeats; a process silent for STALE_AFTER is shown stale.
HEARTBEAT = 0.2
STALE_AFTER = 0.6
#: What a control key ``ctl/<process>/<cmd>`` may say; each takes a Signal (inhibit's value is its T).
CONTROL_COMMANDS = ("reset", "inhibit", "kill")


def hostname() -> str:
    return os.environ.get("SUBSUME_HOST") or socket.gethostname()


def deployment_host() -> str:
    """The deployment's host this process runs as (set by ``subsume up --host``)."""
    return os.environ.get(ENV_DEPLOYMENT_HOST) or "robot"


class BusProcess:
    """Base of module runners, the mediator and the hardware adapter."""

    node = "process"

    def __init__(self, settings: BusSettings, robot: str, name: str, clock_mode: str = "auto") -> None:
        self.robot = keys.check_name(robot, "robot name")
        self.name = keys.check_name(name, "process name")
        self.settings = settings
        self.bus = Bus.open(settings)
        self.clock = BusClock(clock_mode)
        self.boot = random.getrandbits(63)
        self.started = time.time()
        self._machine, self._pid = hostname(), os.getpid()  # once: the heartbeat should cost little
        self._host = deployment_host()
        # a deployment's processes say which system and manifest they belong to: a tool that hears one
        # of them knows who else should be there (and shows the far ones unreachable, not absent)
        dep = os.environ.get(ENV_DEPLOYMENT, "")
        self._deployment = f"{os.environ.get(ENV_SYSTEM, '')} {dep}" if dep else ""
        self._sched = sched_label()
        self.counters: dict[str, float] = {"in": 0, "out": 0, "drops": 0}
        self.stop = threading.Event()
        self.wake = threading.Event()
        self.ratelog = RateLimitedLog(log)
        self._status_pub = self.bus.publisher(keys.status(robot, name))
        self._next_beat = 0.0
        self._seq: dict[str, int] = {}
        self._pubs: dict[str, Publisher] = {}
        self._pending_system: str | None = None
        self.bus.subscribe(keys.clock(robot), self._on_clock)
        self.bus.subscribe(keys.control(robot, name), self._on_control)
        self.bus.subscribe(keys.system(robot), self._on_system)

    # -- lifecycle -------------------------------------------------------------------------------

    def announce(self) -> None:
        """Declare the liveliness token: from now on `subsume ps` lists this process."""
        self.bus.token(keys.alive(self.robot, self.name))
        self.beat(force=True)

    def install_signals(self) -> None:
        stop_event_on_signals(self.stop, self.wake)

    def close(self) -> None:
        self.bus.close()

    # -- control ---------------------------------------------------------------------------------

    def _on_clock(self, key: str, payload: bytes) -> None:
        wrong = self.clock.on_payload(key, payload)
        if wrong is not None:
            self.drop("clock", wrong)
            return
        self.wake.set()

    def _on_control(self, key: str, payload: bytes) -> None:
        """A control key takes a Signal and nothing else: any other kind, or an unknown command, is a
        counted drop (a forged Heading on ``ctl/turn/kill`` must not stop TURN)."""
        cmd = keys.last_chunk(key)
        try:
            _, msg = decode(payload)
        except MessageError as err:
            self.drop(f"ctl/{cmd}", err)
            return
        if not isinstance(msg, Signal):
            self.drop(f"ctl/{cmd}", f"{msg.kind} message on a control key (it takes a signal)")
            return
        if cmd not in CONTROL_COMMANDS:
            self.drop(f"ctl/{cmd}", f"unknown control command {cmd!r}; expected one of {', '.join(CONTROL_COMMANDS)}")
            return
        if cmd == "kill":
            log.info("%s: kill requested on the bus", self.name)
            self.stop.set()
        else:
            self.control(cmd, msg)
        self.wake.set()

    def control(self, cmd: str, msg: Message) -> None:
        """Handle reset/inhibit; subclasses override."""

    def _on_system(self, _key: str, payload: bytes) -> None:
        try:
            _, msg = decode(payload)
        except MessageError as err:
            self.drop("system", err)
            return
        if not isinstance(msg, Rewire):
            self.drop("system", f"{msg.kind} message on the system key")
            return
        self._pending_system = msg.system  # declared and undeclared by the loop, not on Zenoh's thread
        self.wake.set()

    def service(self) -> None:
        """Work the loop owes the bus: a pending re-route, then the heartbeat."""
        system, self._pending_system = self._pending_system, None
        if system is not None:
            try:
                self.rewire(system)
                self.counters["rewires"] = self.counters.get("rewires", 0) + 1
                log.info("%s: re-routed to system %s", self.name, system)
            except Exception as err:  # a bad system file must not take a running robot down
                self.counters["errors"] = self.counters.get("errors", 0) + 1
                log.error("%s: cannot re-route to %s: %s (keeping the current wiring)", self.name, system, err)
        self.beat()

    def rewire(self, system: str) -> None:
        """Re-route to ``system``; subclasses that hold routes override."""

    # -- counters, heartbeat ---------------------------------------------------------------------

    def drop(self, where: str, err: Exception | str) -> None:
        self.counters["drops"] += 1
        self.ratelog.warning(f"drop:{where}", "%s: dropped a message on %s: %s", self.name, where, err)

    def receive(self, where: str, payload: bytes, kind: type[M], seq: SeqFilter) -> tuple[Header, M] | None:
        """Decode a payload for an input that takes ``kind``; a bad, wrong or replayed one is a drop."""
        try:
            header, msg = decode_as(payload, kind)
        except MessageError as err:
            self.drop(where, err)
            return None
        if not isinstance(msg, kind):
            self.drop(where, f"{msg.kind} message on a {kind.kind} input")
            return None
        if not seq.accept(header):
            self.drop(where, f"duplicate or out-of-order seq {header.seq} from {header.src}")
            return None
        return header, msg

    def state(self) -> str:
        return "running"

    def stuck(self) -> bool:
        """True while the process's work is hung (then no heartbeat goes out: it shows stale)."""
        return False

    def beat(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and (now < self._next_beat or self.stuck()):
            return
        self._next_beat = now + HEARTBEAT
        st = Status(
            self.name,
            self.node,
            self._host,
            self._machine,
            self._pid,
            self.started,
            self.state(),
            dict(self.counters),
            self._sched,
            self._deployment,
        )
        self._status_pub.put(encode(st, self._header("status", self.clock.now())))

    def _header(self, port: str, stamp: float) -> Header:
        seq = self._seq.get(port, 0)
        self._seq[port] = seq + 1
        return Header(self.name, seq, stamp, self.boot)

    def publish(self, key: str, port: str, msg: Message, stamp: float) -> None:
        pub = self._pubs.get(key)
        if pub is None:
            pub = self._pubs[key] = self.bus.publisher(key)
        pub.put(encode(msg, self._header(port, stamp)))
        self.counters["out"] += 1

    def send_signal(self, module: str, cmd: str, value: float = 0.0) -> None:
        self.bus.put(keys.control(self.robot, module, cmd), encode(Signal(value), self._header("ctl", 0.0)))

    def loop(self, step: Callable[[], float | None]) -> None:
        """Run ``step`` whenever woken (input, clock) or when its returned wall timeout expires."""
        timeout: float | None = 0.0
        while not self.stop.is_set():
            wait = HEARTBEAT if timeout is None else min(timeout, HEARTBEAT)
            self.wake.wait(wait)
            self.wake.clear()
            if self.stop.is_set():
                break
            timeout = step()
            self.service()
