"""Who controlled each mediated wire, moment by moment: a recording from one host's side of the bus.

The recorder listens where an operator's tools would (one host), and writes one JSON line per event,
stamped with this machine's monotonic clock (shared by every network namespace of one machine) and
the bus clock:

- ``msg``: a message the mediator passed into a mediated input (``sink``), from ``src`` — the module
  in control of that wire at that moment — and its ``late``ness: bus time now minus its stamp (for an
  off-board source, about one round trip: its clock lags by one way, its message takes the other);
- ``beat``: a heartbeat heard from a process, with its deployment host and pid (a far host is heard
  again; a restarted process has another pid);
- ``wires``: a mediator's view, five times a second: who holds each wire it mediates;
- ``alive``: a liveliness token appeared or vanished;
- ``truth``: the simulator's ground-truth collision count (every half second).

``control`` turns a recording into the control timeline per wire, second by second (from the
mediators' own view), and ``plot`` draws it.
"""

from __future__ import annotations

import json
import threading
import time
from collections import Counter
from pathlib import Path
from typing import IO, Any

from .bus import keys
from .bus.clock import BusClock
from .bus.messages import Odometry, Status, Wires, decode
from .errors import MessageError


class Recorder:
    """Writes the events of one robot's bus, as heard from here, to ``out`` (JSON lines)."""

    def __init__(self, bus: Any, robot: str, out: IO[str]) -> None:
        self.bus, self.robot, self.out = bus, robot, out
        self.clock = BusClock("auto")
        self.lock = threading.Lock()
        self.last_truth = -1.0
        self.counts: Counter[str] = Counter()
        bus.subscribe(keys.clock(robot), self.clock.on_payload)
        bus.subscribe(keys.mediated(robot, "*", "*"), self._on_input)
        bus.subscribe(keys.status(robot), self._on_status)
        bus.subscribe(keys.sim(robot, "pose"), self._on_truth)
        bus.watch_alive(keys.alive(robot), self._on_alive, history=True)

    def write(self, kind: str, **fields: Any) -> None:
        row = {"t": round(time.monotonic(), 4), "bus": round(self.clock.now(), 4), "k": kind, **fields}
        with self.lock:
            self.out.write(json.dumps(row) + "\n")
            self.out.flush()
            self.counts[kind] += 1

    def _on_input(self, key: str, payload: bytes) -> None:
        parts = key.split("/")  # subsume/<robot>/in/<module>/<port>
        try:
            h, _ = decode(payload)
        except MessageError:
            return
        self.write("msg", sink=f"{parts[-2]}.{parts[-1]}", src=h.src, late=round(self.clock.now() - h.stamp, 4))

    def _on_status(self, key: str, payload: bytes) -> None:
        try:
            _, msg = decode(payload)
        except MessageError:
            return
        if isinstance(msg, Status):
            self.write("beat", proc=msg.module, host=msg.host, pid=msg.pid)
        elif isinstance(msg, Wires):
            self.write("wires", host=msg.host, control={str(r[0]): str(r[1]) for r in msg.rows})

    def _on_truth(self, _key: str, payload: bytes) -> None:
        try:
            h, msg = decode(payload)
        except MessageError:
            return
        if isinstance(msg, Odometry) and h.stamp - self.last_truth >= 0.5:
            self.last_truth = h.stamp
            self.write("truth", collisions=int(msg.s), sim=round(h.stamp, 3))

    def _on_alive(self, key: str, up: bool) -> None:
        self.write("alive", proc=keys.last_chunk(key), up=up)


def load(path: str | Path) -> list[dict[str, Any]]:
    rows = []
    for line in Path(path).read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a line cut short when the recorder was killed
    return rows


def control(rows: list[dict[str, Any]], t0: float, t1: float, step: float = 1.0) -> dict[str, list[str]]:
    """Per mediated wire, for each ``step`` from ``t0`` to ``t1``: the module its mediator said held it
    most of that step ("" if none did, or no mediator was heard)."""
    n = max(1, int((t1 - t0) / step + 0.5))
    bins: dict[str, list[Counter[str]]] = {}
    for r in rows:
        if r["k"] == "wires" and t0 <= r["t"] < t0 + n * step:
            for sink, who in r["control"].items():
                band = bins.setdefault(sink, [Counter() for _ in range(n)])
                band[int((r["t"] - t0) / step)][who.split(".")[0]] += 1
    return {sink: [c.most_common(1)[0][0] if c else "" for c in cs] for sink, cs in sorted(bins.items())}


def first(rows: list[dict[str, Any]], after: float, **match: Any) -> dict[str, Any] | None:
    """The first event after ``after`` whose fields equal ``match`` (a value may be a set of choices)."""
    for r in rows:
        if r["t"] <= after:
            continue
        if all(r.get(k) in v if isinstance(v, (set, frozenset)) else r.get(k) == v for k, v in match.items()):
            return r
    return None


def draw_control(ax: Any, timeline: dict[str, list[str]], span: float, marks: dict[str, float] | None = None) -> None:
    """One band per mediated wire on ``ax``, coloured by the source in control each second; ``marks``
    (seconds from the start) as vertical lines."""
    import matplotlib.pyplot as plt

    sources = sorted({s for band in timeline.values() for s in band if s})
    colours = {s: plt.get_cmap("tab10")(i % 10) for i, s in enumerate(sources)}
    for i, band in enumerate(timeline.values()):
        for j, src in enumerate(band):
            if src:
                ax.barh(i, 1.0, left=j, color=colours[src], edgecolor="none")
    for name, t in (marks or {}).items():
        ax.axvline(t, color="black", linestyle="--", linewidth=1)
        ax.text(t, len(timeline) - 0.4, f" {name}", fontsize=8, va="bottom")
    ax.set_yticks(range(len(timeline)), list(timeline))
    ax.set_xlabel("seconds")
    ax.set_xlim(0, span)
    ax.set_ylim(-0.6, len(timeline) - 0.1)
    handles = [plt.Rectangle((0, 0), 1, 1, color=colours[s]) for s in sources]
    ax.legend(handles, sources, loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8, title="in control")


def plot(
    rows: list[dict[str, Any]],
    path: str | Path,
    t0: float,
    t1: float,
    marks: dict[str, float] | None = None,
    title: str = "",
) -> None:
    """The control timeline: one band per mediated wire, coloured by the source in control each
    second, with the events (cut, heal ...) as vertical lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    timeline = control(rows, t0, t1)
    fig, ax = plt.subplots(figsize=(11, 1.2 + 0.7 * max(1, len(timeline))))
    draw_control(ax, timeline, t1 - t0, {name: t - t0 for name, t in (marks or {}).items()})
    ax.set_title(title or "who controlled each mediated wire, second by second", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
