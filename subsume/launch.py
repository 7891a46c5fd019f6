"""Starting and stopping subsume processes: the launcher behind ``subsume up`` and ``subsume sim run``.

Every child is a ``python -m subsume.procs ...`` process (the lean entry point: no CLI framework)
in its own session (so a terminal's Ctrl-C reaches
only the launcher, which then stops the children in order), with the kernel told to SIGTERM it if the
launcher itself dies: no orphans, even after a SIGKILL of the launcher. Each child's output is read
by the launcher: its last lines are kept in memory (so a child that fails can be shown failing, with
its own words, even without ``--logs``) and written to ``DIR/<name>.log`` when a log folder is given.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import IO

from .bus import keys
from .bus.config import BusSettings

PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


@dataclass
class Child:
    name: str
    argv: list[str]
    proc: subprocess.Popen[bytes]
    started: float = field(default_factory=time.monotonic)
    restarts: int = 0
    tail: deque[str] = field(default_factory=lambda: deque(maxlen=TAIL_LINES))
    reader: threading.Thread | None = None

    def last_words(self, n: int = 4) -> str:
        """The child's last lines of output, for an error message that says why it failed."""
        if self.reader is not None and self.proc.poll() is not None:
            self.reader.join(1.0)  # an exited child's last lines may still be in the pipe
        lines = [ln for ln in self.tail if ln.strip()][-n:]
        return "\n".join(f"    {self.name}: {ln}" for ln in lines)


TAIL_LINES = 40


def _pump(stream: IO[bytes], tail: deque[str], log_path: str | None) -> None:
    """Read a child's output to its end: keep the last lines, and copy it all to its log file."""
    log = open(log_path, "ab") if log_path else None  # noqa: SIM115 - closed below
    try:
        for raw in iter(stream.readline, b""):
            tail.append(raw.decode(errors="replace").rstrip())
            if log is not None:
                log.write(raw)
                log.flush()
    finally:
        stream.close()
        if log is not None:
            log.close()


class Launcher:
    def __init__(
        self,
        settings: BusSettings,
        robot: str,
        *,
        log_dir: str | None = None,
        env: dict[str, str] | None = None,
    ) -> None:
        self.settings = settings
        self.robot = robot
        self.children: dict[str, Child] = {}
        self.log_dir = log_dir
        self.env = dict(os.environ)
        self.env.update(settings.as_env())
        self.env.update(env or {})
        self.env.setdefault("PYTHONUNBUFFERED", "1")
        self._lock = threading.Lock()

    def spawn(self, name: str, args: Sequence[str]) -> Child:
        argv = [sys.executable, "-m", "subsume.procs", *args]
        log_path = None
        if self.log_dir:
            os.makedirs(self.log_dir, exist_ok=True)
            log_path = os.path.join(self.log_dir, f"{name}.log")
        proc = subprocess.Popen(
            argv,
            env=self.env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=_die_with_parent,
        )
        child = Child(name, argv, proc)
        if proc.stdout is not None:
            child.reader = threading.Thread(target=_pump, args=(proc.stdout, child.tail, log_path), daemon=True)
            child.reader.start()
        with self._lock:
            self.children[name] = child
        return child

    def respawn(self, name: str) -> Child:
        """Start a child again with the same command line (supervised restart)."""
        old = self.children[name]
        args = old.argv[3:]  # drop: python -m subsume.procs
        child = self.spawn(name, args)
        child.restarts = old.restarts + 1
        return child

    def exited(self) -> list[tuple[str, int]]:
        """Children that have exited since they were started: (name, return code)."""
        with self._lock:
            return [(n, c.proc.returncode) for n, c in self.children.items() if c.proc.poll() is not None]

    def stop_many(self, names: Sequence[str], timeout: float = 3.0) -> dict[str, int | None]:
        """SIGTERM these children together; SIGKILL any still alive after ``timeout``."""
        with self._lock:
            kids = [self.children[n] for n in names if n in self.children]
        return {c.name: rc for c, rc in zip(kids, _terminate(kids, timeout), strict=True)}


def _terminate(children: list[Child], timeout: float) -> list[int | None]:
    for c in children:
        if c.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(c.proc.pid, signal.SIGTERM)
    deadline = time.monotonic() + timeout
    for c in children:
        try:
            c.proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(c.proc.pid, signal.SIGKILL)
            c.proc.wait()
    return [c.proc.returncode for c in children]


def wait_alive(
    bus: object, robot: str, names: Sequence[str], timeout: float, stop: Callable[[], bool] | None = None
) -> set[str]:
    """Block until liveliness tokens of all ``names`` are seen (or timeout); return those seen."""
    seen: set[str] = set()
    want = set(names)
    ev = threading.Event()

    def on_alive(key: str, alive: bool) -> None:
        name = keys.last_chunk(key)
        if alive:
            seen.add(name)
        else:
            seen.discard(name)
        if want <= seen:
            ev.set()

    sub = bus.watch_alive(keys.alive(robot), on_alive)  # type: ignore[attr-defined]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not ev.is_set():
        if stop is not None and stop():
            break
        ev.wait(0.05)
    with contextlib.suppress(Exception):
        sub.undeclare()
    return set(seen) & want


class Supervisor:
    """Restart policies for the children of a launcher: ``never`` (a killed module stays dead, so its
    layer's loss is visible), ``on-failure`` (any exit but a clean one, 0 or SIGTERM), ``always``; with
    exponential backoff and a limit on restarts.

    A hung child is a failure too: one with a restart policy whose heartbeat (``last_beat``) stopped for
    ``hung_after`` seconds — frozen, or its loop stuck while Zenoh's threads keep its session up — is
    SIGKILLed, and restarted like any other failure. A child that never beat is not judged, nor is any
    while most children are unheard (then it is the supervisor's own link that is down).
    """

    def __init__(
        self,
        launcher: Launcher,
        policies: dict[str, str],
        *,
        limit: int = 5,
        backoff: float = 0.5,
        max_backoff: float = 8.0,
        log: Callable[[str], None] = lambda _m: None,
        last_beat: Callable[[str], float | None] | None = None,
        hung_after: float = 1.0,
    ) -> None:
        self.launcher = launcher
        self.last_beat = last_beat
        self.hung_after = hung_after
        self.policies = policies
        self.limit = limit
        self.backoff = backoff
        self.max_backoff = max_backoff
        self.log = log
        self._due: dict[str, float] = {}
        self.failed: set[str] = set()
        self.done: set[str] = set()  # exited for good

    def wants_restart(self, name: str, rc: int) -> bool:
        policy = self.policies.get(name, "never")
        clean = rc in (0, -signal.SIGTERM)
        return policy == "always" or (policy == "on-failure" and not clean)

    def poll(self) -> None:
        now = time.monotonic()
        self._kill_hung(now)
        for name, rc in self.launcher.exited():
            if name in self.done or name in self._due:
                continue
            child = self.launcher.children[name]
            if rc not in (0, -signal.SIGTERM):
                self.failed.add(name)
                words = child.last_words() if rc > 0 else ""  # a signal leaves no words of its own
                if words:
                    self.log(f"{name} failed (exit {rc}):\n{words}")
            if self.wants_restart(name, rc) and child.restarts < self.limit:
                delay = 0.0 if child.restarts == 0 else min(self.max_backoff, self.backoff * 2 ** (child.restarts - 1))
                self._due[name] = now + delay
                self.log(f"{name} exited ({rc}); restarting in {delay:.1f} s ({child.restarts + 1}/{self.limit})")
            else:
                self.done.add(name)
                why = "restart limit reached" if self.wants_restart(name, rc) else "the layers above it degrade"
                self.log(f"{name} exited ({rc}); {why}, the rest runs on")
        for name, at in list(self._due.items()):
            if now >= at:
                del self._due[name]
                self.launcher.respawn(name)

    def _kill_hung(self, now: float) -> None:
        if self.last_beat is None:
            return
        heard = [t for t in map(self.last_beat, self.launcher.children) if t is not None]
        fresh = sum(1 for t in heard if now - t <= self.hung_after / 2)
        if fresh * 2 < len(heard):
            return  # most are unheard: the supervisor's own link is down (a router restarting), not they
        for name, child in list(self.launcher.children.items()):
            if child.proc.poll() is not None or self.policies.get(name, "never") == "never":
                continue
            seen = self.last_beat(name)
            if seen is None or seen < child.started or now - seen <= self.hung_after:
                continue
            self.log(f"{name} hung (no heartbeat for {now - seen:.1f} s): killing it")
            with contextlib.suppress(ProcessLookupError):
                os.killpg(child.proc.pid, signal.SIGKILL)
            child.proc.wait()

    def all_done(self) -> bool:
        return bool(self.launcher.children) and len(self.done) == len(self.launcher.children)
