"""A serial cable made of two pseudo-terminals joined back to back (what ``socat pty,link=... pty``
does): each end is a real tty that pyserial opens, so an emulated device and the backend under test
both talk real serial. ``unplug()`` cuts the cable — the host side then sees the errors of a device
that disappeared — and ``plug()`` lays a new one at the same link path.
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
import tty


class PtyCable:
    def __init__(self, link: str | None = None) -> None:
        self.link = link
        self._fds: list[int] = []
        self._thread: threading.Thread | None = None
        self._cut = threading.Event()
        self.device_path = self.host_path = ""
        self.plug()

    def plug(self) -> None:
        """Lay a (new) cable: two pty pairs and a relay thread between their master sides."""
        self.unplug()
        dev_m, dev_s = os.openpty()
        host_m, host_s = os.openpty()
        for fd in (dev_s, host_s):
            tty.setraw(fd)
        self.device_path, host_tty = os.ttyname(dev_s), os.ttyname(host_s)
        # the slave fds stay open here so that a side that closes and reopens its port sees no hang-up
        self._fds = [dev_m, host_m, dev_s, host_s]
        self.host_path = host_tty
        if self.link:
            tmp = f"{self.link}.{os.getpid()}.tmp"
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            os.symlink(host_tty, tmp)
            os.replace(tmp, self.link)
            self.host_path = self.link
        self._cut = threading.Event()
        self._thread = threading.Thread(target=self._relay, args=(dev_m, host_m, self._cut), daemon=True)
        self._thread.start()

    def unplug(self) -> None:
        """Cut the cable: both ends see a hang-up, and the host's path no longer leads anywhere."""
        self._cut.set()
        if self._thread is not None:
            self._thread.join(1.0)
            self._thread = None
        for fd in self._fds:
            with contextlib.suppress(OSError):
                os.close(fd)
        self._fds = []
        if self.link:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.link)

    def _relay(self, a: int, b: int, cut: threading.Event) -> None:
        peer = {a: b, b: a}
        while not cut.is_set():
            try:
                ready, _, _ = select.select([a, b], [], [], 0.05)
                for fd in ready:
                    data = os.read(fd, 4096)
                    if data:
                        os.write(peer[fd], data)
            except OSError:
                return

    def close(self) -> None:
        self.unplug()
