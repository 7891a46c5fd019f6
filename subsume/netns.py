"""Two hosts on one Linux machine: network namespaces joined by a veth pair, for trying and testing a
deployment over a real link that can be cut, slowed and delayed (``subsume deploy try``, the tests).

Each namespace is a host with its own loopback and one veth end (10.77.0.1 the robot, 10.77.0.2 the
workstation). Processes started in one are in their own process group and are all killed, with the
namespaces removed, by :meth:`TwoHosts.close` — also after a failure. Needs root (``ip netns``).
This kernel has ``tc tbf`` (a slow link) but maybe no ``netem``: a late link is a delaying TCP relay
(:class:`DelayRelay`) in the robot's namespace that the workstation's router connects through.
"""

from __future__ import annotations

import contextlib
import os
import random
import selectors
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

ROBOT_IP, OFFBOARD_IP = "10.77.0.1", "10.77.0.2"


class NetnsUnavailable(RuntimeError):
    """This machine (or user) cannot make network namespaces; the message says why."""


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10, check=False)


def available() -> str | None:
    """None if namespaces can be made here, else the reason."""
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2)"
    if os.geteuid() != 0:
        return "network namespaces need root"
    name = f"subsume-probe-{os.getpid()}"
    r = _ip("netns", "add", name)
    if r.returncode != 0:
        return f"`ip netns add` refused: {r.stderr.strip()}"
    _ip("netns", "del", name)
    return None


@dataclass
class Host:
    ns: str
    ip: str
    dev: str
    machine: str  # the hostname its processes report (namespaces share the real one)


class TwoHosts:
    """``robot`` and ``offboard``: two namespaces, one veth link between them."""

    def __init__(self, tag: str | None = None) -> None:
        why = available()
        if why:
            raise NetnsUnavailable(why)
        tag = tag or str(os.getpid() % 100000)
        self.robot = Host(f"subsume-robot-{tag}", ROBOT_IP, f"sbr{tag}", "robot-pc")
        self.offboard = Host(f"subsume-offboard-{tag}", OFFBOARD_IP, f"sbo{tag}", "workstation")
        self.procs: list[subprocess.Popen[bytes]] = []
        self.env: dict[str, str] = {}  # added to every process's environment
        try:
            self._make()
        except Exception:
            self.close()
            raise

    def _check(self, *args: str) -> None:
        r = _ip(*args)
        if r.returncode != 0:
            raise NetnsUnavailable(f"ip {' '.join(args)}: {r.stderr.strip()}")

    def _make(self) -> None:
        r, o = self.robot, self.offboard
        for h in (r, o):
            self._check("netns", "add", h.ns)
            self._check("-n", h.ns, "link", "set", "lo", "up")
        self._check("link", "add", r.dev, "netns", r.ns, "type", "veth", "peer", "name", o.dev, "netns", o.ns)
        for h in (r, o):
            self._check("-n", h.ns, "addr", "add", f"{h.ip}/24", "dev", h.dev)
            self._check("-n", h.ns, "link", "set", h.dev, "up")

    # -- processes ----------------------------------------------------------------------------------

    def start(
        self, host: Host, argv: Sequence[str], *, log: str | Path | None = None, env: dict[str, str] | None = None
    ) -> subprocess.Popen[bytes]:
        """Run ``argv`` in ``host``'s namespace, in a process group of its own."""
        full_env = {**os.environ, **self.env, "SUBSUME_HOST": host.machine, **(env or {})}
        with open(log or os.devnull, "ab") as out:  # the child keeps its own descriptor
            p = subprocess.Popen(
                ["ip", "netns", "exec", host.ns, *argv],
                env=full_env,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        self.procs.append(p)
        return p

    def run(
        self, host: Host, argv: Sequence[str], timeout: float = 30.0, env: dict[str, str] | None = None
    ) -> subprocess.CompletedProcess[str]:
        """Run a command in ``host``'s namespace to its end (e.g. ``subsume ps``)."""
        env = {**os.environ, **self.env, "SUBSUME_HOST": host.machine, **(env or {})}
        return subprocess.run(
            ["ip", "netns", "exec", host.ns, *argv],
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )

    def subsume(
        self, host: Host, *args: str, timeout: float = 30.0, env: dict[str, str] | None = None
    ) -> subprocess.CompletedProcess[str]:
        return self.run(host, [sys.executable, "-m", "subsume", *args], timeout, env)

    @staticmethod
    def stop(p: subprocess.Popen[bytes], timeout: float = 15.0) -> int | None:
        """SIGINT to its group (``subsume up`` stops its children in order), then SIGKILL."""
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGINT)
            try:
                p.wait(timeout)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait(5)
        return p.returncode

    # -- the link -----------------------------------------------------------------------------------

    def cut(self) -> None:
        """Take the link down at both ends: nothing passes, in either direction."""
        for h in (self.robot, self.offboard):
            self._check("-n", h.ns, "link", "set", h.dev, "down")

    def heal(self) -> None:
        for h in (self.robot, self.offboard):
            self._check("-n", h.ns, "link", "set", h.dev, "up")

    def slow(self, rate: str = "256kbit", burst: str = "16kb", latency: str = "200ms") -> None:
        """Limit the link to ``rate`` each way (a token bucket: ``tc tbf``)."""
        for h in (self.robot, self.offboard):
            r = subprocess.run(
                ["tc", "-n", h.ns, "qdisc", "replace", "dev", h.dev, "root", "tbf", "rate", rate, "burst", burst,
                 "latency", latency],
                capture_output=True, text=True, timeout=10, check=False,
            )  # fmt: skip
            if r.returncode != 0:
                raise NetnsUnavailable(f"tc tbf on {h.dev}: {r.stderr.strip()}")

    def unslow(self) -> None:
        for h in (self.robot, self.offboard):
            subprocess.run(["tc", "-n", h.ns, "qdisc", "del", "dev", h.dev, "root"], capture_output=True, check=False)

    def close(self) -> None:
        """Stop every process started here (and any left in the namespaces), remove the namespaces."""
        for p in reversed(self.procs):
            self.stop(p)
        for h in (self.robot, self.offboard):
            r = _ip("netns", "pids", h.ns)
            for pid in r.stdout.split() if r.returncode == 0 else []:
                with contextlib.suppress(ProcessLookupError, ValueError):
                    os.kill(int(pid), signal.SIGKILL)
            _ip("netns", "del", h.ns)


class DelayRelay:
    """A TCP relay that holds every chunk ``delay`` ± ``jitter`` seconds each way, keeping order (a
    stream cannot reorder): the late link where the kernel has no netem."""

    def __init__(self, listen: tuple[str, int], target: tuple[str, int], delay: float, jitter: float) -> None:
        self.listen, self.target, self.delay, self.jitter = listen, target, delay, jitter
        self.rng = random.Random(0)
        self.sock = socket.create_server(listen, reuse_port=False)
        self.stopped = threading.Event()

    def serve(self) -> None:
        while not self.stopped.is_set():
            try:
                a, _ = self.sock.accept()
            except OSError:
                return
            try:
                b = socket.create_connection(self.target, timeout=5)
            except OSError:
                a.close()
                continue
            for s in (a, b):
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            threading.Thread(target=self._pump, args=(a, b), daemon=True).start()

    def _pump(self, a: socket.socket, b: socket.socket) -> None:
        """Both directions of one connection: read what is there, send each chunk when it is due."""
        sel = selectors.DefaultSelector()
        queues: dict[socket.socket, deque[tuple[float, bytes]]] = {a: deque(), b: deque()}  # by destination
        peer = {a: b, b: a}
        last_due = {a: 0.0, b: 0.0}
        for s in (a, b):
            sel.register(s, selectors.EVENT_READ)
        try:
            while not self.stopped.is_set():
                now = time.monotonic()
                due = [q[0][0] for q in queues.values() if q]
                timeout = max(0.0, min(due) - now) if due else 0.5
                for key, _ in sel.select(timeout):
                    src: socket.socket = key.fileobj  # type: ignore[assignment]
                    data = src.recv(65536)
                    if not data:
                        return
                    dst = peer[src]
                    when = max(
                        last_due[dst], time.monotonic() + max(0.0, self.rng.uniform(-1, 1) * self.jitter + self.delay)
                    )
                    last_due[dst] = when
                    queues[dst].append((when, data))
                now = time.monotonic()
                for dst, q in queues.items():
                    while q and q[0][0] <= now:
                        dst.sendall(q.popleft()[1])
        except OSError:
            return
        finally:
            sel.close()
            a.close()
            b.close()


def relay_main(argv: Sequence[str] | None = None) -> int:
    """``python -m subsume.netns LISTEN_HOST:PORT TARGET_HOST:PORT DELAY_S JITTER_S``"""
    args = list(argv if argv is not None else sys.argv[1:])
    (lh, lp), (th, tp) = (a.rsplit(":", 1) for a in args[:2])
    relay = DelayRelay((lh, int(lp)), (th, int(tp)), float(args[2]), float(args[3]))
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: sys.exit(0))
    print(f"relaying {lh}:{lp} -> {th}:{tp}, {args[2]} s ± {args[3]} s each way", flush=True)
    relay.serve()
    return 0


if __name__ == "__main__":
    sys.exit(relay_main())
