"""Certificates and users for a secure deployment: one CA, a key and certificate per role (its common
name is the role, which the router's access rules match), the router's own, and a users file with
generated passwords. Every file is readable by its owner only.

Made with the ``cryptography`` package (``pip install 'subsume[secure]'``): EC P-256 keys, certificates
valid for a year unless told otherwise (a test makes an expired one to see it refused).
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import ConfigError

ROUTER = "router"


@dataclass(frozen=True)
class Material:
    """Where the files of one role are."""

    key: Path
    cert: Path


def _x509() -> Any:
    try:
        from cryptography import x509
    except ImportError:
        raise ConfigError(
            "making certificates needs the cryptography package: pip install 'subsume[secure]'", entry="certs"
        ) from None
    return x509


def _write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, 0o600)


class Authority:
    """A CA that signs the roles' certificates."""

    def __init__(self, folder: Path, name: str = "subsume CA") -> None:
        from cryptography.hazmat.primitives import hashes, serialization
        from cryptography.hazmat.primitives.asymmetric import ec

        x509 = _x509()
        self.folder = folder
        self._key = ec.generate_private_key(ec.SECP256R1())
        subject = x509.Name([x509.NameAttribute(x509.oid.NameOID.COMMON_NAME, name)])
        now = dt.datetime.now(dt.UTC)
        self._name = subject
        self._cert = (
            x509.CertificateBuilder()
            .subject_name(subject)
            .issuer_name(subject)
            .public_key(self._key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5))
            .not_valid_after(now + dt.timedelta(days=3650))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(
                x509.KeyUsage(
                    digital_signature=True,
                    key_cert_sign=True,
                    crl_sign=True,
                    content_commitment=False,
                    key_encipherment=False,
                    data_encipherment=False,
                    key_agreement=False,
                    encipher_only=False,
                    decipher_only=False,
                ),
                critical=True,
            )
            .sign(self._key, hashes.SHA256())
        )
        self.cert_path = folder / "ca.pem"
        _write(self.cert_path, self._cert.public_bytes(serialization.Encoding.PEM))

    def issue(
        self, name: str, hosts: list[str] | None = None, days: float = 365, expired: bool = False, stem: str = ""
    ) -> Material:
        """A key and a certificate for ``name`` (its common name), valid for ``hosts`` (DNS names or IP
        addresses, for a router), in ``<stem or name>-key.pem`` and ``-cert.pem``; ``expired``: one that
        ran out yesterday."""
        from cryptography.hazmat.primitives import hashes, serialization
        from cryptography.hazmat.primitives.asymmetric import ec

        x509 = _x509()
        key = ec.generate_private_key(ec.SECP256R1())
        now = dt.datetime.now(dt.UTC)
        start, end = (now - dt.timedelta(days=3), now - dt.timedelta(days=1)) if expired else (
            now - dt.timedelta(minutes=5), now + dt.timedelta(days=days))  # fmt: skip
        sans: list[Any] = []
        for h in hosts or []:
            try:
                sans.append(x509.IPAddress(ipaddress.ip_address(h)))
            except ValueError:
                sans.append(x509.DNSName(h))
        b = (
            x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(x509.oid.NameOID.COMMON_NAME, name)]))
            .issuer_name(self._name)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(start)
            .not_valid_after(end)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(
                x509.ExtendedKeyUsage(
                    [x509.oid.ExtendedKeyUsageOID.SERVER_AUTH, x509.oid.ExtendedKeyUsageOID.CLIENT_AUTH]
                ),
                critical=False,
            )
        )
        if sans:
            b = b.add_extension(x509.SubjectAlternativeName(sans), critical=False)
        cert = b.sign(self._key, hashes.SHA256())
        stem = stem or name
        m = Material(self.folder / f"{stem}-key.pem", self.folder / f"{stem}-cert.pem")
        _write(
            m.key,
            key.private_bytes(
                serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
            ),
        )
        _write(m.cert, cert.public_bytes(serialization.Encoding.PEM))
        return m


def make(
    folder: Path, roles: list[str], router_hosts: list[str], routers: dict[str, list[str]] | None = None
) -> dict[str, Any]:
    """A CA, the router's certificate (for ``router_hosts``), one per role, and ``users.txt``
    (``user:password`` lines); returns the passwords (role -> password) and the paths. ``routers``:
    a router per host (host -> the names and addresses it is reached at), each with a certificate
    and a user ``router-<host>`` (the password it links to the other routers with)."""
    from .acl import router_name

    ca = Authority(folder)
    router = ca.issue(ROUTER, router_hosts)
    per_host = {h: ca.issue(router_name(h), names) for h, names in (routers or {}).items()}
    users = [*roles, *(router_name(h) for h in per_host)]
    passwords = {r: secrets.token_urlsafe(18) for r in users}
    _write(folder / "users.txt", "".join(f"{r}:{pw}\n" for r, pw in passwords.items()).encode())
    return {
        "ca": ca.cert_path,
        "router": router,
        "routers": per_host,
        "roles": {r: ca.issue(r) for r in roles},
        "passwords": passwords,
        "users": folder / "users.txt",
        "authority": ca,
    }
