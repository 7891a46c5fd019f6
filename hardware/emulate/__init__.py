"""Device emulators written from the published protocols, for tests and for trying a backend without
the robot: a Create 2 on a pseudo-terminal cable, ODrive axes on CAN, and a CAN hub to carry them."""

from __future__ import annotations

import threading
from typing import Self


class Device:
    """A device that runs on its own thread: ``start()`` opens and runs it, ``close()`` stops it."""

    name = "device"

    def __init__(self) -> None:
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> Self:
        self._open()
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        self._release()

    def _open(self) -> None:
        """Open the device's end of its link (before the thread starts)."""

    def _run(self) -> None:
        raise NotImplementedError

    def _release(self) -> None:
        """Close the device's end of its link (after the thread stopped)."""
