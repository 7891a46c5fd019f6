"""``subsume chaos``: fault injection on a schedule — SIGKILL and SIGSTOP random local modules, seeded,
logging every action, so a user can watch (and a test can measure) graceful degradation."""

from __future__ import annotations

import contextlib
import os
import random
import signal
import time
from typing import Annotated

import typer

from .. import wiring
from ..bus import keys
from ..errors import ConfigError
from .common import Connect, Listen, Mode, Robot, ZenohConfig, errors
from .inspect import _client, find_local


@errors
def chaos(
    seed: Annotated[int, typer.Option("--seed", help="Seed of the schedule: the same seed, the same faults.")] = 0,
    interval: Annotated[float, typer.Option("--interval", help="Seconds between faults.")] = 5.0,
    duration: Annotated[float, typer.Option("--duration", help="Stop after this many seconds.")] = 60.0,
    pause: Annotated[
        float, typer.Option("--pause", help="Fraction of faults that freeze (SIGSTOP) instead of kill.")
    ] = 0.3,
    pause_for: Annotated[float, typer.Option("--pause-for", help="How long a frozen module stays frozen [s].")] = 2.0,
    only: Annotated[
        str | None, typer.Option("--only", help="Only modules of this layer (a layer file's name, e.g. wander).")
    ] = None,
    sweep: Annotated[
        bool,
        typer.Option("--sweep", help="SIGKILL every module once, in name order, one per interval; then stop."),
    ] = False,
    robot: Robot = "robot",
    zenoh_config: ZenohConfig = None,
    mode: Mode = None,
    connect: Connect = None,
    listen: Listen = None,
) -> None:
    """Kill and freeze random local modules on a schedule, logging what it did."""
    if not interval > 0 or not duration > 0 or not 0 <= pause <= 1 or not pause_for > 0:
        raise ConfigError("--interval, --duration and --pause-for must be > 0, --pause within [0, 1]", entry="chaos")
    allowed = set(wiring.layer_modules(only)) if only else None
    rng = random.Random(seed)
    bus = _client(zenoh_config, mode, connect, listen)
    swept: set[str] = set()
    frozen: dict[int, tuple[str, float]] = {}  # pid -> (module, thaw at)
    t0 = time.monotonic()
    try:
        next_fault = t0 + interval
        while time.monotonic() - t0 < duration:
            now = time.monotonic()
            for pid, (name, at) in list(frozen.items()):
                if now >= at:
                    _signal(pid, signal.SIGCONT)
                    del frozen[pid]
                    typer.echo(f"{now - t0:8.2f} s  resume {name} (pid {pid})")
            if now >= next_fault:
                next_fault += interval
                alive = sorted(keys.last_chunk(k) for k in bus.alive(keys.alive(robot)))
                cands = [m for m in alive if m != "robot" and not m.startswith("mediator@")]
                cands = [m for m in cands if (allowed is None or m in allowed) and find_local(robot, m)]
                cands = [m for m in cands if not any(n == m for n, _ in frozen.values())]
                if sweep:
                    cands = sorted(set(cands) - swept)[:1]
                if not cands and sweep and swept:
                    break  # every module has been killed once
                if not cands:
                    typer.echo(f"{now - t0:8.2f} s  nothing to break")
                else:
                    victim = rng.choice(cands)
                    swept.add(victim)
                    pid = find_local(robot, victim)[0]
                    if not sweep and rng.random() < pause:
                        _signal(pid, signal.SIGSTOP)
                        frozen[pid] = (victim, now + pause_for)
                        typer.echo(f"{now - t0:8.2f} s  pause  {victim} (pid {pid}) for {pause_for:g} s")
                    else:
                        _signal(pid, signal.SIGKILL)
                        typer.echo(f"{now - t0:8.2f} s  kill   {victim} (pid {pid})")
            wake = min([next_fault, t0 + duration, *(at for _, at in frozen.values())])
            time.sleep(max(0.0, min(0.2, wake - time.monotonic())))  # a schedule: the next fault is a time
    except KeyboardInterrupt:
        pass
    finally:
        for pid, (name, _) in frozen.items():
            _signal(pid, signal.SIGCONT)
            typer.echo(f"{time.monotonic() - t0:8.2f} s  resume {name} (pid {pid})")
        bus.close()


def _signal(pid: int, sig: signal.Signals) -> None:
    with contextlib.suppress(ProcessLookupError):  # it died meanwhile: nothing left to do
        os.kill(pid, sig)
