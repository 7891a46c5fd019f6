"""A deployment over two namespaced hosts, driven through what a team would type, and what a cut,
healed, slowed or delayed link does to it — shared by ``subsume deploy try``, the tests and the
benchmark.

Each host's share starts with ``subsume up SYSTEM --deployment MANIFEST --host NAME`` in its
namespace; a ``subsume deploy watch`` on the robot records, from the robot's side, who controls each
mediated wire, the heartbeats heard and ground truth (:mod:`subsume.timeline`). The figures are read
off that recording, on the one monotonic clock every namespace of a machine shares.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import deployment, timeline, wiring
from .netns import OFFBOARD_IP, ROBOT_IP, TwoHosts

RELAY_PORT = 7448  # the delaying relay in front of the robot's router (a late link)


def manifest_text(system: str, offboard_layers: list[str], connect: str) -> str:
    """A two-host manifest for the harness's addresses: ``offboard_layers`` off the robot."""
    layers = ", ".join(f'"{layer}"' for layer in offboard_layers)
    return f"""description = "{system}: {", ".join(offboard_layers)} off board"
system = "{system}"
robot = "robot"

[hosts.robot]
router = true
listen = ["tcp/{ROBOT_IP}:7447"]

[hosts.offboard]
router = true
listen = ["tcp/{OFFBOARD_IP}:7447"]
connect = ["{connect}"]
layers = [{layers}]
"""


class Deployed:
    """``system`` over the two hosts of ``net``, its top layer off board, recorded from the robot."""

    def __init__(
        self, net: TwoHosts, workdir: Path, system: str = "explore", world: str = "suite", secure: bool = False
    ) -> None:
        self.net, self.dir, self.system, self.world = net, workdir, system, world
        self.dir.mkdir(parents=True, exist_ok=True)
        s = wiring.load(system)
        self.top = s.layers[-1]
        self.manifests = {}
        for name, connect in (("direct", f"tcp/{ROBOT_IP}:7447"), ("late", f"tcp/{ROBOT_IP}:{RELAY_PORT}")):
            path = self.dir / f"{system}-{name}.toml"
            path.write_text(manifest_text(system, [self.top], connect))
            self.manifests[name] = str(path)
        placed = deployment.load(self.manifests["direct"]).apply(wiring.load(system))
        self.robot_procs = [*sorted(m for m, sp in placed.modules.items() if sp.host == "robot"), "mediator@robot"]
        self.off_procs = [*sorted(m for m, sp in placed.modules.items() if sp.host == "offboard"), "mediator@offboard"]
        mediated = [i for i in placed.mediated_inputs("robot") if any(x.layer == self.top for x in i.suppressors)]
        self.T = max((x.T for i in mediated for x in i.suppressors if x.layer == self.top), default=0.0)
        self.recording = self.dir / "timeline.jsonl"
        self.up: dict[str, Any] = {}
        self.marks: dict[str, float] = {}
        self.watch_env: dict[str, str] = {}
        if secure:
            self._secure(placed)

    def _secure(self, placed: wiring.System) -> None:
        """What ``deploy certs`` and ``deploy secure`` make of the direct manifest: a secure router per
        host, the workstation's linked to the robot's, every process a client of its own host's router
        with its host's certificate; the recorder as the observer. ``up --host`` starts each router."""
        from . import acl, certs
        from . import secure as sec

        gs = acl.grants(placed)
        dep = deployment.load(self.manifests["direct"])
        ips = {"robot": ROBOT_IP, "offboard": OFFBOARD_IP}
        folder = self.dir / "certs"
        m = certs.make(folder, list(gs), ["127.0.0.1"], {h: [ip, "127.0.0.1"] for h, ip in ips.items()})
        files = {n: sec.write(self.dir / n, c) for n, c in sec.configs(dep, gs, folder, m["passwords"]).items()}
        path = self.dir / f"{self.system}-secure.toml"
        path.write_text(
            f'system = "{self.system}"\n'
            + "".join(
                f'[hosts.{h}]\nrouter_config = "{files[f"{acl.router_name(h)}.json5"]}"\n'
                f'zenoh_config = "{files[f"{h}.json5"]}"\n'
                for h in ips
            )
            + f'layers = ["{self.top}"]\n'  # the workstation's, the last table
        )
        self.manifests = {"direct": str(path)}
        self.watch_env = {"SUBSUME_ZENOH_CONFIG": str(files["observer.json5"])}

    def _up(self, host: str, link: str = "direct") -> None:
        h = self.net.robot if host == "robot" else self.net.offboard
        argv = [sys.executable, "-m", "subsume", "up", self.system, "--deployment", self.manifests[link]]
        argv += ["--host", host, "--logs", str(self.dir / f"logs-{host}")]
        if host == "robot":
            argv += ["--world", self.world]
        self.up[host] = self.net.start(h, argv, log=self.dir / f"up-{host}.log")

    def start(self, timeout: float = 60.0) -> None:
        """The robot's share and its recorder, then the workstation's; returns once the robot hears
        every process of both."""
        self._up("robot")
        if self.watch_env:  # the recorder is a client of the robot's secure router: once it is up
            self._await_line(self.dir / "up-robot.log", "processes alive", timeout)
        self.net.start(
            self.net.robot,
            [sys.executable, "-m", "subsume", "deploy", "watch", "--out", str(self.recording)],
            log=self.dir / "watch.log",
            env=self.watch_env,
        )
        self.wait_heard(self.robot_procs, time.monotonic(), timeout)
        self._up("offboard")
        self.wait_heard(self.off_procs, time.monotonic(), timeout)

    def _await_line(self, log: Path, text: str, timeout: float) -> None:
        """Until ``log`` (another process's) holds ``text``."""
        deadline = time.monotonic() + timeout
        while not (log.is_file() and text in log.read_text(errors="replace")):
            if time.monotonic() > deadline:
                raise TimeoutError(f"no {text!r} in {log} within {timeout:.0f} s")
            time.sleep(0.1)  # a file another process appends to: poll it

    def restart_offboard(self, link: str, timeout: float = 60.0) -> None:
        """Stop the workstation's share and start it again over another link (``direct``, ``late``)."""
        self.net.stop(self.up.pop("offboard"))
        self._up("offboard", link)
        self.wait_heard(self.off_procs, time.monotonic(), timeout)

    def rows(self) -> list[dict[str, Any]]:
        return timeline.load(self.recording) if self.recording.is_file() else []

    def wait_heard(self, procs: list[str], after: float, timeout: float) -> float:
        """Until the robot has heard a heartbeat of each of ``procs`` after ``after``; when it had."""
        deadline = time.monotonic() + timeout
        while True:
            heard = {r["proc"]: r["t"] for r in self.rows() if r["k"] == "beat" and r["t"] > after}
            if all(p in heard for p in procs):
                return max(heard[p] for p in procs)
            if time.monotonic() > deadline:
                missing = sorted(set(procs) - set(heard))
                raise TimeoutError(f"not heard on the robot within {timeout:.0f} s: {', '.join(missing)}")
            for name, p in self.up.items():
                if p.poll() is not None:
                    raise RuntimeError(f"`subsume up` on {name} exited {p.returncode}: see {self.dir}/up-{name}.log")
            time.sleep(0.1)  # the recording is a file another process appends to: poll it

    def wait_for(self, after: float, timeout: float, **match: Any) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            r = timeline.first(self.rows(), after, **match)
            if r is not None:
                return r
            time.sleep(0.1)  # polling the recording file, as above
        raise TimeoutError(f"no {match} on the robot within {timeout:.0f} s")

    def wait_holder(self, after: float, sink: str, who: set[str], timeout: float) -> dict[str, Any]:
        """Until the robot's mediator says a module of ``who`` holds ``sink``; that view of it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            r = holder(self.rows(), after, sink, who)
            if r is not None:
                return r
            time.sleep(0.2)  # polling the recording, as above
        raise TimeoutError(f"{sorted(who)} never held {sink} within {timeout:.0f} s (see {self.recording})")

    def wait_lateness(
        self, after: float, count: int, least: float, timeout: float, mark: str
    ) -> tuple[float, list[float], list[dict[str, Any]]]:
        """Observe the off-board messages the robot's mediator passes from ``after``: for at least
        ``least`` seconds more, and until ``count`` of them have (PATHPLAN falls quiet between goals, so
        a fixed window can hold none), or ``timeout`` seconds from now. Returns the window's end
        (marked ``mark``), how late each message came, and the recording."""
        start = time.monotonic()
        time.sleep(least)  # the window's least length: a span, not an event
        while True:
            end = self.mark(mark)
            rows = self.rows()
            late = lateness(self, rows, after, end)
            if len(late) >= count or end > start + timeout:
                return end, late, rows
            time.sleep(0.5)  # polling the recording, as above

    def mark(self, name: str) -> float:
        self.marks[name] = t = time.monotonic()
        return t


def holder(rows: list[dict[str, Any]], after: float, sink: str, who: set[str]) -> dict[str, Any] | None:
    """The first view of the robot's mediator after ``after`` in which a module of ``who`` holds ``sink``."""
    for r in rows:
        mine = r["t"] > after and r["k"] == "wires" and r["host"] == "robot"
        if mine and r["control"].get(sink, "").split(".")[0] in who:
            return r
    return None


@dataclass
class Outage:
    """What one cut and heal did, from the robot's side (seconds from the cut, or from the heal)."""

    far_silent_s: float | None  # the last heartbeat of an off-board process heard after the cut
    released_s: float | None  # the robot's mediator first shows its own layers holding the wires
    rejoined_s: float | None  # the first off-board heartbeat heard after the heal
    level2_back_s: float | None  # the first off-board message passed by the robot's mediator after the heal
    collisions: int  # during the outage and the minute around it
    restarted: list[str]  # robot processes whose pid changed, or whose token went


def outage(d: Deployed, rows: list[dict[str, Any]], cut: float, heal: float, end: float) -> Outage:
    off = set(d.off_procs)
    window = [r for r in rows if cut <= r["t"] <= end]
    far_beats = [r["t"] for r in window if r["k"] == "beat" and r["proc"] in off and r["t"] < heal]
    released = next(
        (
            r["t"]
            for r in window
            if r["k"] == "wires"
            and r["host"] == "robot"
            and r["t"] < heal
            and not any(src.split(".")[0] in off for src in r["control"].values())
        ),
        None,
    )
    back_beat = timeline.first(rows, heal, k="beat", proc=frozenset(off))
    back_msg = timeline.first(rows, heal, k="msg", src=frozenset(off))
    truth = [r["collisions"] for r in rows if r["k"] == "truth" and cut - 30 <= r["t"] <= end]
    before = {r["proc"]: r["pid"] for r in rows if r["k"] == "beat" and r["t"] < cut and r["proc"] in d.robot_procs}
    after = {r["proc"]: r["pid"] for r in window if r["k"] == "beat" and r["proc"] in d.robot_procs}
    went = {r["proc"] for r in window if r["k"] == "alive" and not r["up"] and r["proc"] in d.robot_procs}
    restarted = sorted(went | {p for p, pid in after.items() if before.get(p, pid) != pid})
    return Outage(
        max(far_beats) - cut if far_beats else None,
        released - cut if released is not None else None,
        back_beat["t"] - heal if back_beat else None,
        back_msg["t"] - heal if back_msg else None,
        (max(truth) - min(truth)) if truth else 0,
        restarted,
    )


def lateness(d: Deployed, rows: list[dict[str, Any]], t0: float, t1: float) -> list[float]:
    """How late (bus time) each off-board message was when the robot's mediator passed it."""
    off = set(d.off_procs)
    return [r["late"] for r in rows if r["k"] == "msg" and t0 <= r["t"] <= t1 and r["src"] in off]
