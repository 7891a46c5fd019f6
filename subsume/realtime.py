"""Real-time scheduling for the processes a reflex passes through.

In the paper a higher layer subsumes a lower one only by suppressing and inhibiting its wires, never by
starving it. The kernel's fair scheduler does not know that: on a robot's computer shared by a dozen
module processes, a sonar frame that wakes FEELFORCE can wait behind PATHPLAN or FREESPACE. So the
modules of a layer whose file says ``priority = "realtime"`` (level 0), the mediator and a motor base's
adapter run SCHED_FIFO: a message that wakes one of them preempts every normal process, and the higher
layers get the CPU that is left. (The simulator's adapter runs only its bus threads so, the ones that
hear the motor commands: its physics is the world, not the robot.)

``SUBSUME_REALTIME``: ``auto`` (the default: real-time where the OS permits it, a warning where not),
``off``, or the SCHED_FIFO priority, 1-98 (default 10: below the kernel's interrupt threads at 50).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping

from .errors import ConfigError

log = logging.getLogger("subsume")

ENV = "SUBSUME_REALTIME"
DEFAULT_PRIORITY = 10


def wanted(env: Mapping[str, str] = os.environ) -> int | None:
    """The SCHED_FIFO priority asked for, or None when real-time scheduling is turned off."""
    raw = env.get(ENV, "auto").strip().lower()
    if raw in ("", "auto", "on"):
        return DEFAULT_PRIORITY
    if raw in ("off", "no", "0"):
        return None
    if raw.isdigit() and 1 <= int(raw) <= 98:
        return int(raw)
    raise ConfigError(f"{raw!r}: expected auto, off, or a SCHED_FIFO priority from 1 to 98", entry=ENV)


def enter(who: str) -> str:
    """Run this process, and every thread it starts from now on, at real-time priority.

    Call it before the bus session opens: Zenoh's threads inherit the policy from the thread that
    starts them (which is why SCHED_RESET_ON_FORK, which also applies to threads, is not set). Returns
    :func:`label`.
    """
    prio = wanted()
    if prio is None:
        return label()
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
    except (OSError, AttributeError) as err:
        reason = getattr(err, "strerror", None) or "not supported on this OS"
        log.warning(
            "%s: cannot run at real-time priority %d (%s), so it runs at normal priority and the higher "
            "layers' processes can delay it. Grant it: run as root, give the interpreter CAP_SYS_NICE, or "
            "raise the rtprio limit (ulimit -r %d; LimitRTPRIO= in a systemd unit). %s=off silences this.",
            who,
            prio,
            reason,
            prio,
            ENV,
        )
    return label()


def leave() -> None:
    """Return the calling thread to normal scheduling; the threads started so far (the bus session's,
    which deliver its messages) stay at real-time priority. A simulated base's adapter is both the
    robot's motor interface, whose commands must be heard on time (on 2 busy cores its bus threads at
    normal priority were seen to hear TURN and FORWARD 140 ms late: a watchdog stop at speed 2), and
    the world, whose physics must not take the CPU from the robot's higher layers."""
    if label():
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError as err:  # lowering one's own priority needs no rights: not expected, and harmless
            log.warning("cannot return to normal priority (%s): the physics loop stays real-time", err.strerror)


def label(pid: int = 0) -> str:
    """``"rt 10"`` for a process running SCHED_FIFO or SCHED_RR at priority 10, ``""`` otherwise."""
    try:
        policy = os.sched_getscheduler(pid) & ~os.SCHED_RESET_ON_FORK
        if policy in (os.SCHED_FIFO, os.SCHED_RR):
            return f"rt {os.sched_getparam(pid).sched_priority}"
    except (OSError, AttributeError):
        pass
    return ""
