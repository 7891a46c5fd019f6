"""Options every command shares, and the translation of subsume's errors into exit codes."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Annotated, Any, TypeVar

import typer

from ..bus import config
from ..errors import BusError, ConfigError, SubsumeError

F = TypeVar("F", bound=Callable[..., Any])

Robot = Annotated[
    str,
    typer.Option("--robot", "-r", envvar="SUBSUME_ROBOT", help="Robot name: the key namespace subsume/<robot>/…"),
]
ZenohConfig = Annotated[
    str | None,
    typer.Option("--zenoh-config", envvar=config.ENV_CONFIG, help="Zenoh JSON5 config file (see deploy/)."),
]
Mode = Annotated[str | None, typer.Option("--mode", help="Zenoh mode: peer, client or router.")]
RecordOpt = Annotated[
    str | None,
    typer.Option("--record", help="Record the whole run into this MCAP file (a recorder process, started first)."),
]
Realtime = Annotated[
    bool,
    typer.Option(
        "--realtime/--no-realtime",
        help="Level 0, the mediator and a motor base's adapter run SCHED_FIFO where the OS permits.",
    ),
]
Connect = Annotated[
    list[str] | None, typer.Option("--connect", "-e", help="Zenoh endpoint to connect to (repeatable).")
]
Listen = Annotated[list[str] | None, typer.Option("--listen", "-l", help="Zenoh endpoint to listen on (repeatable).")]

# the motor base (hardware/): each backend reads its table of --hw-config, with these over it
DevicePort = Annotated[
    str | None,
    typer.Option(
        "--port",
        help="create2: serial device or pyserial URL (/dev/ttyUSB0, socket://host:4001); odrive+socketcand: TCP port.",
    ),
]
CanInterface = Annotated[
    str | None, typer.Option("--can-interface", help="odrive: python-can interface (socketcan, socketcand, ...).")
]
Channel = Annotated[str | None, typer.Option("--channel", help="odrive: CAN channel (can0).")]
HwConfig = Annotated[
    str | None,
    typer.Option("--hw-config", envvar="SUBSUME_HW_CONFIG", help="TOML file with a [create2] or [odrive] table."),
]
HwSetting = Annotated[
    list[str] | None, typer.Option("--hw", help="Any backend setting, KEY=VALUE (repeatable), e.g. left_node=3.")
]


def hw_args(port: str | None, can_interface: str | None, channel: str | None, hw: list[str] | None) -> list[str]:
    """The hardware options as ``--hw KEY=VALUE`` arguments of an adapter process that `up` starts:
    the table ``procs.hw_settings`` makes of them (a malformed pair is refused here, before any start)."""
    from .. import procs

    table = procs.hw_settings(hw or [], port=port, can_interface=can_interface, channel=channel)
    return [a for k, v in table.items() for a in ("--hw", f"{k}={v}")]


def settings(
    zenoh_config: str | None, mode: str | None, connect: list[str] | None, listen: list[str] | None
) -> config.BusSettings:
    # typer already folded $SUBSUME_ZENOH_CONFIG into zenoh_config; resolve() adds the other variables
    return config.resolve(config_file=zenoh_config, mode=mode, connect=connect or (), listen=listen or ())


def fail(message: str, code: int = 2) -> typer.Exit:
    typer.secho(f"error: {message}", fg=typer.colors.RED, err=True)
    return typer.Exit(code)


def errors(fn: F) -> F:
    """Turn subsume's errors into a clear line on stderr and an exit code (2 for configuration)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except ConfigError as err:
            raise fail(str(err), 2) from None
        except BusError as err:
            raise fail(str(err), 1) from None
        except SubsumeError as err:
            raise fail(str(err), 1) from None

    return wrapper  # type: ignore[return-value]
