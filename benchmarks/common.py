"""Helpers shared by the benchmarks: a router, child processes in their own groups, statistics."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Children:
    def __init__(self, env: dict[str, str]) -> None:
        self.env = {**os.environ, **env, "PYTHONPATH": str(ROOT), "SUBSUME_LOG": "WARNING"}
        self.procs: list[subprocess.Popen[bytes]] = []

    def start(self, argv: Sequence[str], env: dict[str, str] | None = None) -> subprocess.Popen[bytes]:
        p = subprocess.Popen(
            list(argv),
            env={**self.env, **(env or {})},
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
            cwd=ROOT,
        )
        self.procs.append(p)
        return p

    def subsume(self, *args: str) -> subprocess.Popen[bytes]:
        return self.start([sys.executable, "-m", "subsume", *args])

    def procs_(self, *args: str) -> subprocess.Popen[bytes]:
        """A process as ``subsume up`` starts it (the lean entry point)."""
        return self.start([sys.executable, "-m", "subsume.procs", *args])

    def close(self) -> None:
        for p in self.procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        self.procs.clear()


@contextlib.contextmanager
def bus_with_router(mode: str = "peer") -> Iterator[tuple[Children, object, str]]:
    """A router on a free loopback port, a Children factory configured for it, and a bus for the bench."""
    from subsume.bus.config import BusSettings
    from subsume.bus.session import Bus

    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    kids = Children({"SUBSUME_ZENOH_CONNECT": ep, "SUBSUME_ZENOH_MODE": mode})
    kids.subsume("router", "--listen", ep)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                break
        except OSError:
            time.sleep(0.02)
    bus = Bus.open(BusSettings(mode=mode, connect=[ep]))
    try:
        yield kids, bus, ep
    finally:
        bus.close()
        kids.close()


class Answers:
    """Per kind of path, the time from a frame sent to the first answer it causes. A frame still
    unanswered when its slot ends is not timed: it shows as a frame answered fewer."""

    def __init__(self, kinds: Sequence[str]) -> None:
        self.lock = threading.Lock()
        self.sent: dict[str, float] = {}
        self.lat: dict[str, list[float]] = {k: [] for k in kinds}

    def send(self, kind: str, put: Callable[[str, bytes], None], key: str, payload: bytes) -> None:
        with self.lock:
            self.sent[kind] = time.perf_counter()
        put(key, payload)

    def arrived(self, kind: str) -> None:
        t = time.perf_counter()
        with self.lock:
            t0 = self.sent.pop(kind, None)
            if t0 is not None:
                self.lat[kind].append(t - t0)

    def expire(self, kind: str) -> None:
        with self.lock:
            self.sent.pop(kind, None)

    def clear(self) -> None:
        with self.lock:
            for v in self.lat.values():
                v.clear()


def reflex_frames() -> tuple[Any, Any]:
    """A still robot's odometry and a sonar frame with something 0.2 m ahead: RUNAWAY fires on each."""
    import math

    from subsume.bus.messages import Odometry, Sonar

    ranges = [3.0] * 12
    ranges[0] = ranges[11] = 0.2
    return Odometry(0, 0, 0, 0, 0, 0), Sonar(tuple(ranges), 6.0, math.radians(15))


class Recorder:
    """Items stamped with the time they came, added from another thread (Zenoh's, an emulated device's);
    the bench awaits the first that matches."""

    def __init__(self) -> None:
        self.items: list[tuple[Any, ...]] = []
        self.cv = threading.Condition()

    def add(self, *fields: Any) -> None:
        with self.cv:
            self.items.append((time.perf_counter(), *fields))
            self.cv.notify_all()

    def first(
        self, pred: Callable[[tuple[Any, ...]], bool], since: int = 0, timeout: float = 10.0
    ) -> tuple[Any, ...] | None:
        """The first item from index ``since`` on for which ``pred`` holds, waiting up to ``timeout``."""
        found: list[tuple[Any, ...]] = []

        def look() -> bool:
            found[:] = [x for x in self.items[since:] if pred(x)][:1]
            return bool(found)

        with self.cv:
            self.cv.wait_for(look, timeout)
        return found[0] if found else None


def wait_tokens(bus: object, key: str, n: int, timeout: float = 30.0) -> float:
    """Seconds until ``n`` liveliness tokens under ``key`` are seen."""
    seen: set[str] = set()
    ev = threading.Event()
    t0 = time.monotonic()

    def on(k: str, alive: bool) -> None:
        if alive:
            seen.add(k)
            if len(seen) >= n:
                ev.set()

    sub = bus.watch_alive(key, on)  # type: ignore[attr-defined]
    if not ev.wait(timeout):
        raise TimeoutError(f"only {len(seen)}/{n} tokens under {key}")
    sub.undeclare()
    return time.monotonic() - t0


def pct(xs: Sequence[float], q: float) -> float:
    return float(np.percentile(np.asarray(xs), q)) if len(xs) else float("nan")


def line(name: str, xs: Sequence[float], base: Sequence[float] | None = None, unit: str = "ms") -> str:
    k = 1e3 if unit == "ms" else 1.0
    s = f"{name:<44} p50 {pct(xs, 50) * k:7.3f} {unit}  p99 {pct(xs, 99) * k:7.3f} {unit}  (n={len(xs)})"
    if base is not None and len(base):
        s += f"   ratio p50 {pct(xs, 50) / pct(base, 50):4.2f}x  p99 {pct(xs, 99) / pct(base, 99):4.2f}x"
    return s


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for ln in f:
            if ln.startswith("VmRSS:"):
                return int(ln.split()[1]) / 1024
    return float("nan")


def histogram(
    path: Path, series: dict[str, Sequence[float]], title: str, unit: str = "ms", counted: str = "messages"
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = 1e3 if unit == "ms" else 1.0
    fig, ax = plt.subplots(figsize=(7, 3.6))
    hi = max(pct(v, 99.5) for v in series.values() if len(v)) * k
    bins = np.linspace(0, hi, 60)
    for name, xs in series.items():
        ax.hist(np.asarray(xs) * k, bins=bins, alpha=0.55, label=f"{name} (p50 {pct(xs, 50) * k:.2f} {unit})")
    ax.set_xlabel(f"latency [{unit}]")
    ax.set_ylabel(counted)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
