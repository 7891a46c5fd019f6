"""One Zenoh config builder for every subsume process.

Precedence, lowest first: built-in defaults < a JSON5 config file < environment < command line.

- The file is ``--zenoh-config`` or else ``$SUBSUME_ZENOH_CONFIG``. With a file, the built-in defaults
  are not applied: the file says everything about the deployment (see ``deploy/``).
- Environment: ``SUBSUME_ZENOH_MODE`` (peer, client, router), ``SUBSUME_ZENOH_CONNECT`` and
  ``SUBSUME_ZENOH_LISTEN`` (comma-separated endpoints).
- Command line: ``--mode``, ``--connect``, ``--listen`` on every command that opens a session.

The built-in default is the embedded bus of ``subsume up``: every module a Zenoh *peer* that connects to
the launcher's router on loopback (``tcp/127.0.0.1:7447``) and listens on a loopback port of its own, so
that gossip forms direct peer-to-peer links; multicast scouting off (it would leave the machine); a
1 s lease so a frozen process is noticed in under a second.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ConfigError

if TYPE_CHECKING:
    import zenoh

DEFAULT_PORT = 7447
DEFAULT_ROUTER = f"tcp/127.0.0.1:{DEFAULT_PORT}"
MODES = ("peer", "client", "router")
ENV_CONFIG = "SUBSUME_ZENOH_CONFIG"
ENV_MODE = "SUBSUME_ZENOH_MODE"
ENV_CONNECT = "SUBSUME_ZENOH_CONNECT"
ENV_LISTEN = "SUBSUME_ZENOH_LISTEN"
ENV_SYSTEM = "SUBSUME_SYSTEM"  # the wiring file of the system a process belongs to
ENV_DEPLOYMENT = "SUBSUME_DEPLOYMENT"  # the manifest a deployment's processes were started with
ENV_DEPLOYMENT_HOST = "SUBSUME_DEPLOYMENT_HOST"  # the manifest's host a process runs as
LEASE_MS = 1000


@dataclass
class BusSettings:
    """What a process was told about the bus, before it is turned into a Zenoh config."""

    config_file: str | None = None
    mode: str | None = None
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    lease_ms: int = LEASE_MS

    def as_env(self) -> dict[str, str]:
        """The environment that gives a child process these same settings."""
        env = {}
        if self.config_file:
            env[ENV_CONFIG] = self.config_file
        if self.mode:
            env[ENV_MODE] = self.mode
        if self.connect:
            env[ENV_CONNECT] = ",".join(self.connect)
        if self.listen:
            env[ENV_LISTEN] = ",".join(self.listen)
        return env


def _split(value: str | None) -> list[str]:
    return [p.strip() for p in (value or "").split(",") if p.strip()]


def resolve(
    *,
    config_file: str | None = None,
    mode: str | None = None,
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    env: Mapping[str, str] | None = None,
) -> BusSettings:
    """Merge command line over environment (the file is only named here; it is read by :func:`build`)."""
    env = os.environ if env is None else env
    s = BusSettings()
    s.config_file = config_file or env.get(ENV_CONFIG) or None
    s.mode = mode or env.get(ENV_MODE) or None
    s.connect = list(connect) or _split(env.get(ENV_CONNECT))
    s.listen = list(listen) or _split(env.get(ENV_LISTEN))
    if s.mode is not None and s.mode not in MODES:
        source = "--mode" if mode else ENV_MODE
        raise ConfigError(f"Zenoh mode {s.mode!r} is not one of {', '.join(MODES)}", entry=source)
    if s.config_file and not Path(s.config_file).is_file():
        source = "--zenoh-config" if config_file else ENV_CONFIG
        raise ConfigError("Zenoh config file not found", file=s.config_file, entry=source)
    return s


def build(settings: BusSettings) -> zenoh.Config:
    """Turn settings into a ``zenoh.Config``; a bad file or endpoint is a ConfigError naming it."""
    import zenoh

    try:
        if settings.config_file:
            cfg = zenoh.Config.from_file(settings.config_file)
        else:
            cfg = zenoh.Config()
            _insert(cfg, "scouting/multicast/enabled", False)
            _insert(cfg, "scouting/gossip/enabled", True)
            _insert(cfg, "transport/link/tx/lease", settings.lease_ms)
            _insert(cfg, "transport/link/tx/keep_alive", 4)
    except zenoh.ZError as err:
        raise ConfigError(f"not a valid Zenoh config: {err}", file=settings.config_file) from err
    mode = settings.mode or (None if settings.config_file else "peer")
    connect = settings.connect or ([] if settings.config_file else [DEFAULT_ROUTER])
    listen = settings.listen or ([] if settings.config_file or mode == "client" else ["tcp/127.0.0.1:0"])
    try:
        if mode:
            _insert(cfg, "mode", mode)
        if connect:
            _insert(cfg, "connect/endpoints", connect)
        if listen:
            _insert(cfg, "listen/endpoints", listen)
    except zenoh.ZError as err:
        raise ConfigError(f"bad endpoint or mode: {err}", entry=f"mode={mode} connect={connect}") from err
    return cfg


def _insert(cfg: zenoh.Config, key: str, value: object) -> None:
    cfg.insert_json5(key, json.dumps(value))


def endpoint_address(endpoint: str) -> tuple[str, int]:
    """The host and port of a Zenoh endpoint such as ``tls/10.77.0.1:7447`` (ValueError if it has none)."""
    addr, sep, port = endpoint.partition("/")[2].rpartition(":")
    if not sep:
        raise ValueError(f"no host:port in {endpoint!r}")
    return addr.strip("[]"), int(port)


def connect_endpoints(config_file: str) -> list[str]:
    """The endpoints a Zenoh config file connects to (JSON5 as Zenoh reads it)."""
    import zenoh

    try:
        return list(json.loads(zenoh.Config.from_file(config_file).get_json("connect/endpoints")))
    except (zenoh.ZError, ValueError) as err:
        raise ConfigError(f"not a Zenoh config: {err}", file=config_file) from err


#: How soon a router re-links to another host's router after a cut: first retry, longest wait [ms]
RELINK_MS = (100, 500)
#: Zenoh's ``connect.retry`` for that
RELINK_RETRY = {"period_init_ms": RELINK_MS[0], "period_max_ms": RELINK_MS[1], "period_increase_factor": 2.0}


def router_config(listen: Sequence[str], config_file: str | None = None, connect: Sequence[str] = ()) -> zenoh.Config:
    """Config of the embedded router: listen on loopback only, no scouting. ``connect``: the routers
    of other hosts, retried for ever, quickly (a healed link is used again within RELINK_MS[1])."""
    import zenoh

    try:
        cfg = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
        _insert(cfg, "mode", "router")
        if listen:
            _insert(cfg, "listen/endpoints", list(listen))
        if connect:
            _insert(cfg, "connect/endpoints", list(connect))
            _insert(cfg, "connect/exit_on_failure", False)
            _insert(cfg, "connect/timeout_ms", -1)
            _insert(cfg, "connect/retry", RELINK_RETRY)
        if not config_file:
            _insert(cfg, "scouting/multicast/enabled", False)
            _insert(cfg, "transport/link/tx/lease", LEASE_MS)
            _insert(cfg, "transport/link/tx/keep_alive", 4)
    except zenoh.ZError as err:
        raise ConfigError(
            f"bad router config: {err}", file=config_file, entry=f"listen={list(listen)} connect={list(connect)}"
        ) from err
    return cfg
