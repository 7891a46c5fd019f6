"""The key-expression scheme: every key subsume uses, in one place.

All keys live under ``subsume/<robot>/`` so that two robots on one bus never cross-talk::

    subsume/<robot>/out/<module>/<port>    every output port of every module (the source end of wires)
    subsume/<robot>/in/<module>/<port>     a mediated input, published by the mediator for that sink
    subsume/<robot>/clock                  bus time, published by a simulator (absent: monotonic time)
    subsume/<robot>/ctl/<module>/<cmd>     control of one module: reset, inhibit, kill
    subsume/<robot>/status/<process>       heartbeats (counters, state) of modules and services
    subsume/<robot>/alive/<process>        liveliness tokens
    subsume/<robot>/hw/estop               emergency stop for the hardware adapter
    subsume/<robot>/sim/<topic>            simulator-only ground truth (pose, collisions) for scoring
    subsume/<robot>/system                 a layer was attached or taken down: every process re-routes

Unmediated wires cost no hop: the sink subscribes straight to the source's ``out`` key. A wire that a
suppressor or inhibitor acts on is re-published by the mediator of the sink's host on the sink's ``in``
key, and the sink subscribes there instead.
"""

from __future__ import annotations

import re

from ..errors import ConfigError

PREFIX = "subsume"
_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.@-]{0,63}$")

CONTROL_COMMANDS = ("reset", "inhibit", "kill")


def check_name(name: str, what: str = "name") -> str:
    """Robot, module and port names become key chunks: keep them to letters, digits and ``_.-@``."""
    if not _NAME.match(name):
        raise ConfigError(f"{what} {name!r} is not usable in a key: use 1-64 letters, digits, '_', '.', '-' or '@'")
    return name


def root(robot: str) -> str:
    return f"{PREFIX}/{robot}"


def out(robot: str, module: str, port: str) -> str:
    return f"{PREFIX}/{robot}/out/{module}/{port}"


def mediated(robot: str, module: str, port: str) -> str:
    return f"{PREFIX}/{robot}/in/{module}/{port}"


def clock(robot: str) -> str:
    return f"{PREFIX}/{robot}/clock"


def control(robot: str, module: str, cmd: str = "*") -> str:
    return f"{PREFIX}/{robot}/ctl/{module}/{cmd}"


def status(robot: str, process: str = "*") -> str:
    return f"{PREFIX}/{robot}/status/{process}"


def alive(robot: str, process: str = "*") -> str:
    return f"{PREFIX}/{robot}/alive/{process}"


def journal(robot: str, module: str) -> str:
    return f"{PREFIX}/{robot}/journal/{module}"


def estop(robot: str) -> str:
    return f"{PREFIX}/{robot}/hw/estop"


def sim(robot: str, topic: str) -> str:
    return f"{PREFIX}/{robot}/sim/{topic}"


def system(robot: str) -> str:
    return f"{PREFIX}/{robot}/system"


def last_chunk(key: str) -> str:
    return key.rsplit("/", 1)[-1]


def includes(expr: str, key: str) -> bool:
    """Whether key expression ``expr`` includes ``key`` (as Zenoh's access control decides it)."""
    import zenoh

    return bool(zenoh.KeyExpr(expr).includes(zenoh.KeyExpr(key)))
