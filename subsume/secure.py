"""A secure deployment's Zenoh configs: the router with mTLS, user/password authentication and the
access rules compiled from the wiring (``subsume.acl``); and one client config per role.

Every process of a secure deployment is a client of that router: a peer could link to another peer
directly, and the router's access control only filters what passes through it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .bus.config import LEASE_MS


def router_config(
    listen: list[str], ca: Path, key: Path, cert: Path, users: Path, acl: dict[str, Any]
) -> dict[str, Any]:
    return {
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


def write(path: Path, config: dict[str, Any]) -> Path:
    """A config file (JSON, which is JSON5), readable by its owner only: it may hold a password."""
    import os

    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        json.dump(config, f, indent=2)
        f.write("\n")
    return path
