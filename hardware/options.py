"""Reading a backend's table of a hardware file: typed, range-checked, unknown entries refused."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..errors import ConfigError


def backend_table(path: str | None, backend: str, overrides: Mapping[str, Any]) -> tuple[dict[str, Any], str]:
    """The ``[backend]`` table of a hardware file, with command-line values over it; and its source."""
    table: dict[str, Any] = {}
    if path:
        import tomllib

        try:
            with open(path, "rb") as f:
                doc = tomllib.load(f)
        except OSError as err:
            raise ConfigError(f"cannot read the hardware file: {err.strerror}", file=path) from err
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"not valid TOML: {err}", file=path) from err
        got = doc.get(backend, {})
        if not isinstance(got, dict):
            raise ConfigError("must be a table of settings", file=path, entry=f"[{backend}]")
        table.update(got)
    table.update({k: v for k, v in overrides.items() if v is not None})
    source = path or "the command line"
    if path and overrides:
        source = f"{path} (with command-line options)"
    return table, source


class Options:
    """Typed, range-checked reads of a backend's config table; unknown entries are an error."""

    def __init__(self, cfg: Mapping[str, Any], source: str, table: str) -> None:
        self.cfg, self.source, self.table = dict(cfg), source, table
        self.used: set[str] = set()

    def take(self, name: str, typ: type, default: Any, *, lo: float | None = None, hi: float | None = None) -> Any:
        self.used.add(name)
        if name not in self.cfg or self.cfg[name] is None:
            return default
        raw = self.cfg[name]
        value = _coerce(raw, typ)
        if value is None:
            what = {int: "an integer", float: "a number", str: "a string"}.get(typ, typ.__name__)
            raise ConfigError(f"{raw!r} is not {what}", file=self.source, entry=f"{self.table}.{name}")
        if lo is not None and hi is not None and not lo <= value <= hi:
            raise ConfigError(f"{value} is outside {lo}..{hi}", file=self.source, entry=f"{self.table}.{name}")
        return value

    def error(self, name: str, message: str) -> ConfigError:
        return ConfigError(message, file=self.source, entry=f"{self.table}.{name}")

    def done(self) -> None:
        unknown = sorted(set(self.cfg) - self.used)
        if unknown:
            known = ", ".join(sorted(self.used))
            raise ConfigError(
                f"unknown entr{'y' if len(unknown) == 1 else 'ies'} {', '.join(unknown)} (known: {known})",
                file=self.source,
                entry=f"[{self.table}]",
            )


def _coerce(raw: Any, typ: type) -> Any:
    """``raw`` as ``typ`` (strings from the command line convert; a TOML float is not an int), or None."""
    if isinstance(raw, bool):
        return None
    if isinstance(raw, str) and typ is not str:
        try:
            return typ(raw)
        except ValueError:
            return None
    if typ is float and isinstance(raw, int | float):
        return float(raw)
    return raw if isinstance(raw, typ) else None
