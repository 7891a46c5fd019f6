"""A CAN bus for machines without SocketCAN: a small hub speaking the socketcand protocol on loopback.

python-can's ``socketcand`` interface connects to it (``interface="socketcand", host=..., port=...,
channel="can0"``); every frame one client sends reaches every other client, as on a wire. The
socketcand ``send`` command cannot say "remote frame", and python-can writes an RTR as a DLC with no
data bytes: the hub forwards that as a frame without data, which ODrive firmware answers like an RTR.
A client that disconnects is simply gone, like a node unplugged from the bus.
"""

from __future__ import annotations

import contextlib
import logging
import selectors
import socket
import time

from . import Device

log = logging.getLogger("subsume.canhub")

#: a new client's first reply must arrive alone (python-can reads it with one recv and compares)
JOIN_GRACE = 0.05


class CanHub(Device):
    name = "canhub"

    def __init__(self, host: str = "127.0.0.1", port: int = 0) -> None:
        super().__init__()
        self._srv = socket.create_server((host, port))
        self.host, self.port = self._srv.getsockname()[:2]
        self._sel = selectors.DefaultSelector()
        self._sel.register(self._srv, selectors.EVENT_READ)
        self._clients: dict[socket.socket, _Client] = {}
        self.frames = 0
        self.bad = 0

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                for key, _ in self._sel.select(0.05):
                    if key.fileobj is self._srv:
                        self._accept()
                    else:
                        self._read(key.fileobj)  # type: ignore[arg-type]
        finally:
            for sock in list(self._clients):
                self._drop(sock)
            self._sel.close()
            self._srv.close()

    def _accept(self) -> None:
        sock, _ = self._srv.accept()
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._clients[sock] = _Client()
        self._sel.register(sock, selectors.EVENT_READ)
        sock.sendall(b"< hi >")

    def _drop(self, sock: socket.socket) -> None:
        self._clients.pop(sock, None)
        with contextlib.suppress(KeyError, ValueError):
            self._sel.unregister(sock)
        sock.close()

    def _read(self, sock: socket.socket) -> None:
        try:
            data = sock.recv(65536)
        except OSError:
            data = b""
        if not data:
            self._drop(sock)
            return
        client = self._clients[sock]
        client.buf += data
        while True:
            start, end = client.buf.find(b"<"), client.buf.find(b">")
            if start < 0 or end < 0:
                if start < 0:
                    client.buf.clear()
                break
            if end < start:
                del client.buf[: end + 1]
                continue
            words = client.buf[start + 1 : end].decode("ascii", "replace").split()
            del client.buf[: end + 1]
            self._command(sock, client, words)

    def _command(self, sock: socket.socket, client: _Client, words: list[str]) -> None:
        if not words:
            return
        if words[0] in ("open", "rawmode"):
            with contextlib.suppress(OSError):
                sock.sendall(b"< ok >")
            if words[0] == "rawmode":
                client.live_at = time.monotonic() + JOIN_GRACE
            return
        if words[0] != "send" or len(words) < 3:
            self.bad += 1
            return
        try:
            can_id, dlc = words[1], int(words[2], 16)
            data = bytes(int(b, 16) for b in words[3:])
            int(can_id, 16)
        except ValueError:
            self.bad += 1
            return
        if len(data) not in (0, dlc) or dlc > 8:
            self.bad += 1
            return
        self.frames += 1
        line = f"< frame {can_id} {time.time():.6f} {data.hex().upper()} >".encode("ascii")
        now = time.monotonic()
        for other, peer in list(self._clients.items()):
            if other is sock or peer.live_at is None or now < peer.live_at:
                continue
            try:
                other.sendall(line)
            except OSError:
                self._drop(other)


class _Client:
    def __init__(self) -> None:
        self.buf = bytearray()
        self.live_at: float | None = None
