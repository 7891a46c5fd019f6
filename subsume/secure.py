"""A secure deployment's Zenoh configs: a router per host with mTLS, user/password authentication and
the access rules compiled for it from the wiring (``subsume.acl``), the routers linked to each other
as the manifest links them; and one client config per role.

Every process of a secure deployment is a client of its own host's router, on loopback: a peer could
link to another peer directly, and a router's access control only filters what passes through it.
With a router per host the robot's own wires never leave the robot's router, so a cut link costs
it only what came from the other side (one router for both hosts stalled every wire for ~8 s).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .bus.config import LEASE_MS, RELINK_RETRY
from .errors import ConfigError

if TYPE_CHECKING:
    from .acl import Grant
    from .deployment import Deployment

PORT = 7447  # where each host's processes reach its router: tls/127.0.0.1:PORT


def router_config(
    listen: list[str],
    ca: Path,
    key: Path,
    cert: Path,
    users: Path,
    acl: dict[str, Any],
    connect: list[str] | None = None,
    user: str | None = None,
    password: str | None = None,
) -> dict[str, Any]:
    """A secure router; with ``connect``, one of a router per host: it links to the other hosts'
    routers with its own certificate and ``user``/``password``, re-linking for ever after a cut."""
    cfg: dict[str, Any] = {
        "mode": "router",
        "listen": {"endpoints": listen},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {
            "link": {
                "tx": {"lease": LEASE_MS, "keep_alive": 4},
                "tls": {
                    "root_ca_certificate": str(ca),
                    "listen_private_key": str(key),
                    "listen_certificate": str(cert),
                    "enable_mtls": True,
                },
            },
            "auth": {"usrpwd": {"dictionary_file": str(users)}},
        },
        "access_control": acl,
    }
    if connect:
        cfg["connect"] = {"endpoints": connect, "exit_on_failure": False, "timeout_ms": -1, "retry": RELINK_RETRY}
        cfg["transport"]["link"]["tls"] |= {"connect_private_key": str(key), "connect_certificate": str(cert)}
        if user is None or password is None:
            raise ValueError("a router that links to another says who it is: user and password")
        cfg["transport"]["auth"]["usrpwd"] |= {"user": user, "password": password}
    return cfg


def client_config(
    connect: list[str], ca: Path, key: Path | None, cert: Path | None, user: str, password: str
) -> dict[str, Any]:
    """A client of the secure router as ``user``; without ``key``/``cert`` it offers no certificate
    (and is refused: the router requires one)."""
    tls: dict[str, Any] = {"root_ca_certificate": str(ca), "enable_mtls": True}
    if key is not None and cert is not None:
        tls |= {"connect_private_key": str(key), "connect_certificate": str(cert)}
    return {
        "mode": "client",
        "connect": {"endpoints": connect},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {
            "link": {"tx": {"lease": LEASE_MS, "keep_alive": 4}, "tls": tls},
            "auth": {"usrpwd": {"user": user, "password": password}},
        },
    }


def tls(endpoint: str, manifest: str, entry: str) -> str:
    """A manifest's TCP endpoint as the TLS one the secure router uses instead."""
    proto, _, addr = endpoint.partition("/")
    if proto not in ("tcp", "tls") or not addr:
        raise ConfigError(
            f"a secure router listens and links over TLS; {endpoint!r} is not a tcp/ or tls/ endpoint",
            file=manifest,
            entry=entry,
        )
    return f"tls/{addr}"


def configs(
    dep: Deployment,
    gs: dict[str, Grant],
    certs: Path,
    passwords: dict[str, str],
    robot: str = "robot",
    port: int = PORT,
) -> dict[str, dict[str, Any]]:
    """Every Zenoh config of a secure deployment with a router per host, by file name: for each host
    ``router-<host>.json5`` (it listens where the manifest says and on loopback, links to the routers
    the manifest links it to, and has the rules :func:`subsume.acl.router_rules` compiles for it) and
    ``<host>.json5`` for its processes; ``operator.json5`` and ``observer.json5``, for tools run on any
    host. ``certs``: the folder ``subsume deploy certs`` made (its files are named by role)."""
    from . import acl

    local = f"tls/127.0.0.1:{port}"
    out: dict[str, dict[str, Any]] = {}

    def password(user: str) -> str:
        if user not in passwords:
            raise ConfigError(
                f"no user {user!r} (make them with `subsume deploy certs --deployment {dep.file}`)",
                file=str(certs / "users.txt"),
            )
        return passwords[user]

    for h in dep.hosts.values():
        name = acl.router_name(h.name)
        listen = [tls(e, dep.file, f"hosts.{h.name}.listen[{i}]") for i, e in enumerate(h.listen)]
        connect = [tls(e, dep.file, f"hosts.{h.name}.connect[{i}]") for i, e in enumerate(h.connect)]
        out[f"{name}.json5"] = router_config(
            [*listen, *([local] if local not in listen else [])],
            certs / "ca.pem",
            certs / f"{name}-key.pem",
            certs / f"{name}-cert.pem",
            certs / "users.txt",
            acl.router_rules(gs, h.name, robot),
            connect=connect,
            user=name if connect else None,
            password=password(name) if connect else None,
        )
    for role in gs:
        out[f"{role}.json5"] = client_config(
            [local], certs / "ca.pem", certs / f"{role}-key.pem", certs / f"{role}-cert.pem", role, password(role)
        )
    return out


def write(path: Path, config: dict[str, Any]) -> Path:
    """A config file (JSON, which is JSON5), readable by its owner only: it may hold a password."""
    import os

    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        json.dump(config, f, indent=2)
        f.write("\n")
    return path
