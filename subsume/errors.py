"""One exception tree for the whole of subsume.

::

    SubsumeError
     ├── ConfigError          a wiring, world or Zenoh config file is wrong: names file and entry (CLI exit 2)
     ├── BusError             the Zenoh session could not be opened or used (wraps zenoh.ZError)
     ├── MessageError         a payload that does not decode to a valid message: a counted drop
     ├── PortError            a module touched a port it never declared (a programming error)
     └── HardwareError        a motor base misbehaved
          └── HardwareTimeoutError   ... or went silent (also a TimeoutError)

Foreign errors are translated only at the ``bus/`` and ``hardware/`` boundaries, with ``raise ... from``.
"""

from __future__ import annotations


class SubsumeError(Exception):
    """Base of every error subsume raises on purpose."""


class ConfigError(SubsumeError):
    """A configuration file or argument is wrong; the message says which file, which entry, and why."""

    def __init__(self, message: str, *, file: str | None = None, entry: str | None = None) -> None:
        self.file = file
        self.entry = entry
        where = ""
        if file:
            where = f"{file}"
            if entry:
                where += f": {entry}"
            where += ": "
        elif entry:
            where = f"{entry}: "
        super().__init__(where + message)


class BusError(SubsumeError):
    """The message bus (Zenoh) failed: could not open a session, declare a key, or publish."""


class MessageError(SubsumeError):
    """A payload is not a valid message (bad msgpack, unknown kind, wrong types, NaN, out of range)."""


class PortError(SubsumeError):
    """A module read or wrote a port it did not declare."""


class HardwareError(SubsumeError):
    """A motor base or its link failed."""


class HardwareTimeoutError(HardwareError, TimeoutError):
    """A motor base stopped answering within its deadline."""
