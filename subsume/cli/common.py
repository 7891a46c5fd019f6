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
Connect = Annotated[
    list[str] | None, typer.Option("--connect", "-e", help="Zenoh endpoint to connect to (repeatable).")
]
Listen = Annotated[list[str] | None, typer.Option("--listen", "-l", help="Zenoh endpoint to listen on (repeatable).")]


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
