"""Fixtures for tests with real processes on a real Zenoh bus on loopback.

Every process a test starts runs in its own process group and carries this test run's tag in its
environment; after each test, any tagged process still alive fails the test (after it is killed).
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

TAG = "SUBSUME_TEST_RUN"
ROOT = Path(__file__).resolve().parent.parent
os.environ.setdefault(TAG, uuid.uuid4().hex)
os.environ.setdefault("SUBSUME_LOG", "WARNING")


def tagged_pids() -> list[int]:
    tag = f"{TAG}={os.environ[TAG]}".encode()
    me = os.getpid()
    pids = []
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) == me:
            continue
        try:
            with open(f"/proc/{d}/environ", "rb") as f:
                env = f.read()
            with open(f"/proc/{d}/stat") as f:
                state = f.read().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if tag in env.split(b"\0") and state != "Z":
            pids.append(int(d))
    return pids


@pytest.fixture(autouse=True)
def no_leaked_processes() -> Iterator[None]:
    yield
    deadline = time.monotonic() + 5.0
    left = tagged_pids()
    while left and time.monotonic() < deadline:
        time.sleep(0.05)  # processes told to stop are shutting down: poll /proc until they are gone
        left = tagged_pids()
    for pid in left:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    assert not left, f"test leaked processes: {left}"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Procs:
    """Starts ``python -m subsume ...`` processes, each in its own group; kills them all at the end."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.endpoint = f"tcp/127.0.0.1:{port}"
        self.procs: list[subprocess.Popen[bytes]] = []
        self.env = dict(os.environ)
        self.env["SUBSUME_ZENOH_CONNECT"] = self.endpoint
        self.env["PYTHONUNBUFFERED"] = "1"

    def start(self, *args: str, env: dict[str, str] | None = None, capture: bool = False) -> subprocess.Popen[bytes]:
        e = dict(self.env)
        e.update(env or {})
        p = subprocess.Popen(
            [sys.executable, "-m", "subsume", *args],
            env=e,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE if capture else subprocess.DEVNULL,
            stderr=subprocess.PIPE if capture else subprocess.DEVNULL,
            start_new_session=True,
            cwd=ROOT,
        )
        self.procs.append(p)
        return p

    def run(
        self, *args: str, timeout: float = 60.0, env: dict[str, str] | None = None
    ) -> subprocess.CompletedProcess[str]:
        e = dict(self.env)
        e.update(env or {})
        return subprocess.run(
            [sys.executable, "-m", "subsume", *args],
            env=e,
            capture_output=True,
            text=True,
            timeout=timeout,
            cwd=ROOT,
            start_new_session=True,
        )

    def stop(self, p: subprocess.Popen[bytes], sig: int = signal.SIGTERM, timeout: float = 5.0) -> int:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, sig)
        try:
            return p.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            return p.wait()

    def close(self) -> None:
        for p in reversed(self.procs):
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait()
            for stream in (p.stdout, p.stderr):
                if stream is not None:
                    stream.close()


def wait_listening(port: int, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.02)  # a TCP port has no readiness event to await
    raise TimeoutError(f"nothing listens on {port}")


@pytest.fixture
def procs() -> Iterator[Procs]:
    p = Procs(free_port())
    try:
        yield p
    finally:
        p.close()


@pytest.fixture
def router(procs: Procs) -> Procs:
    """A real Zenoh router on a free loopback port; ``procs`` children connect to it."""
    procs.start("router", "--listen", procs.endpoint)
    wait_listening(procs.port)
    return procs


@pytest.fixture
def bus(router: Procs) -> Iterator[object]:
    """This test's own Zenoh session, a client of the router."""
    from subsume.bus.config import BusSettings
    from subsume.bus.session import Bus

    b = Bus.open(BusSettings(mode="client", connect=[router.endpoint]))
    try:
        yield b
    finally:
        b.close()


class Inbox:
    """Collects decoded messages from a key; tests await conditions on it (events, not sleeps)."""

    def __init__(self) -> None:
        self.items: list[tuple[float, object, object]] = []
        self.bad = 0
        self._cv = threading.Condition()

    def __call__(self, _key: str, payload: bytes) -> None:
        from subsume.bus.messages import decode
        from subsume.errors import MessageError

        try:
            h, m = decode(payload)
        except MessageError:
            with self._cv:
                self.bad += 1
                self._cv.notify_all()
            return
        with self._cv:
            self.items.append((time.monotonic(), h, m))
            self._cv.notify_all()

    def wait(self, pred: Callable[[list[tuple[float, object, object]]], bool], timeout: float = 10.0) -> bool:
        with self._cv:
            return self._cv.wait_for(lambda: pred(self.items), timeout)

    def msgs(self) -> list[object]:
        with self._cv:
            return [m for _, _, m in self.items]


def pump(base: object, until: Callable[[], bool], v: float = 0.0, w: float = 0.0, timeout: float = 5.0) -> bool:
    """Run the adapter's device loop on a motor base (drive, poll, every 10 ms) until ``until()`` holds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        base.drive(v, w)  # type: ignore[attr-defined]
        base.poll(0.01)  # type: ignore[attr-defined]
        if until():
            return True
        time.sleep(0.01)  # the loop's period, not a synchronisation
    return False


def until(pred: Callable[[], bool], timeout: float = 5.0) -> bool:
    """Look at an emulated device every 10 ms until ``pred()`` holds (it has no event to await)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.01)
    return False
