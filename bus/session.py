"""A thin, typed wrapper over a Zenoh session: the only place that calls zenoh's API.

Callbacks never raise into Zenoh: a handler that fails is logged (rate-limited) and counted.
"""

from __future__ import annotations

import contextlib
import logging
import re
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

from ..errors import BusError
from .config import DEFAULT_ROUTER, BusSettings, build, router_config

log = logging.getLogger("subsume.bus")

RawHandler = Callable[[str, bytes], None]
LivelinessHandler = Callable[[str, bool], None]


class RateLimitedLog:
    """Log at most one line per ``interval`` seconds per key; count the rest."""

    def __init__(self, logger: logging.Logger, interval: float = 2.0) -> None:
        self._log = logger
        self._interval = interval
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}
        self._lock = threading.Lock()

    def warning(self, key: str, msg: str, *args: Any) -> None:
        now = time.monotonic()
        with self._lock:
            last = self._last.get(key, -1e9)
            if now - last < self._interval:
                self._suppressed[key] = self._suppressed.get(key, 0) + 1
                return
            n = self._suppressed.pop(key, 0)
            self._last[key] = now
        if n:
            msg += f" (+{n} similar)"
        self._log.warning(msg, *args)


_ratelog = RateLimitedLog(log)


class Publisher:
    """Publishes raw payloads on one key."""

    def __init__(self, pub: zenoh.Publisher) -> None:
        self._pub = pub

    def put(self, payload: bytes) -> None:
        try:
            self._pub.put(payload)
        except zenoh.ZError as err:
            _ratelog.warning(f"put:{self._pub.key_expr}", "put on %s failed: %s", self._pub.key_expr, err)

    def close(self) -> None:
        with contextlib.suppress(zenoh.ZError):
            self._pub.undeclare()


def zenoh_reason(err: BaseException) -> str:
    """Zenoh's error text as a user can act on it: without the Rust source locations and the
    endpoint wrappers (the raw text goes to the log, at debug level)."""
    raw = str(err)
    log.debug("zenoh said: %s", raw)
    text = re.sub(r"\s+at \S+\.rs:\d+\.?", "", raw)
    text = re.sub(r"Single\(([^)]*)\)", r"\1", text)
    text = re.sub(r"Unable to connect to any of \[([^\]]*)\]!?", r"nothing answered at \1", text)
    return " ".join(text.split()).rstrip(".")


class Bus:
    """One Zenoh session of one process."""

    def __init__(self, session: zenoh.Session) -> None:
        self._session = session
        self._keep: list[Any] = []
        self.callback_errors = 0

    @classmethod
    def open(cls, settings: BusSettings) -> Bus:
        cfg = build(settings)
        try:
            return cls(zenoh.open(cfg))
        except zenoh.ZError as err:
            where = ", ".join(settings.connect or ([] if settings.config_file else [DEFAULT_ROUTER]))
            where = where or f"the endpoints of {settings.config_file}"
            raise BusError(
                f"could not reach the Zenoh bus at {where} ({zenoh_reason(err)}); is the router running? "
                f"Start one with `subsume router` or `subsume up`, or point --connect at it"
            ) from err

    @classmethod
    def open_router(cls, listen: list[str], config_file: str | None = None, connect: list[str] | None = None) -> Bus:
        cfg = router_config(listen, config_file, connect or [])
        try:
            return cls(zenoh.open(cfg))
        except zenoh.ZError as err:
            raise BusError(
                f"could not open the router on {', '.join(listen)}: {zenoh_reason(err)} "
                f"(is another router or program using that port? pick another with --listen or --router-port)"
            ) from err

    @property
    def zid(self) -> str:
        return str(self._session.zid())

    def publisher(self, key: str, *, express: bool = False) -> Publisher:
        try:
            return Publisher(self._session.declare_publisher(key, express=express))
        except zenoh.ZError as err:
            raise BusError(f"could not declare a publisher on {key!r}: {zenoh_reason(err)}") from err

    def put(self, key: str, payload: bytes, *, block: bool = False) -> None:
        """Publish once on ``key``. Zenoh drops a message when its send queue is full; with ``block``
        the put waits for room instead (a burst that must arrive whole, as a test's)."""
        try:
            if block:
                self._session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)
            else:
                self._session.put(key, payload)
        except zenoh.ZError as err:
            raise BusError(f"put on {key!r} failed: {zenoh_reason(err)}") from err

    def subscribe(self, key: str, handler: RawHandler) -> Any:
        """Call ``handler(key, payload)`` on Zenoh's thread for every sample on ``key``."""

        exact = "*" not in key  # then every sample's key is this one: no need to convert each (~8 µs cold)

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                handler(key if exact else str(sample.key_expr), sample.payload.to_bytes())
            except Exception as err:  # never raise into Zenoh's thread
                self.callback_errors += 1
                _ratelog.warning(f"cb:{key}", "handler for %s failed: %r", key, err)

        try:
            sub = self._session.declare_subscriber(key, on_sample)
        except zenoh.ZError as err:
            raise BusError(f"could not subscribe to {key!r}: {zenoh_reason(err)}") from err
        self._keep.append(sub)
        return sub

    def unsubscribe(self, sub: Any) -> None:
        """Undeclare a subscriber returned by :meth:`subscribe`."""
        with contextlib.suppress(zenoh.ZError):
            sub.undeclare()
        with contextlib.suppress(ValueError):
            self._keep.remove(sub)

    def wait_subscribed(self, key: str, timeout: float = 5.0) -> bool:
        """Whether this session learns of a subscriber matching ``key`` within ``timeout`` seconds.

        A put before then reaches nobody: a process's subscriptions take a moment to spread after its
        liveliness token shows. For tests and tools that must know their message is heard."""
        seen = threading.Event()
        try:
            pub = self._session.declare_publisher(key)
        except zenoh.ZError as err:
            raise BusError(f"could not watch for subscribers of {key!r}: {zenoh_reason(err)}") from err
        listener = None
        try:
            listener = pub.declare_matching_listener(lambda status: seen.set() if status.matching else None)
            now = pub.matching_status  # a MatchingStatus at run time (zenoh's stub says bool)
            if getattr(now, "matching", now) is True:
                seen.set()
            return seen.wait(timeout)
        except zenoh.ZError as err:
            raise BusError(f"could not watch for subscribers of {key!r}: {zenoh_reason(err)}") from err
        finally:
            for obj in (listener, pub):
                with contextlib.suppress(zenoh.ZError, AttributeError):
                    obj.undeclare()  # type: ignore[union-attr]

    def token(self, key: str) -> Any:
        try:
            tok = self._session.liveliness().declare_token(key)
        except zenoh.ZError as err:
            raise BusError(f"could not declare liveliness token {key!r}: {zenoh_reason(err)}") from err
        self._keep.append(tok)
        return tok

    def alive(self, key: str, timeout: float = 1.0) -> list[str]:
        """Keys of the liveliness tokens matching ``key`` now."""
        found = []
        try:
            for reply in self._session.liveliness().get(key, timeout=timeout):
                if reply.ok is not None:
                    found.append(str(reply.ok.key_expr))
        except zenoh.ZError as err:
            raise BusError(f"liveliness query {key!r} failed: {zenoh_reason(err)}") from err
        return found

    def watch_alive(self, key: str, handler: LivelinessHandler, history: bool = True) -> Any:
        """Call ``handler(key, alive)`` as tokens matching ``key`` appear and vanish."""

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                handler(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)
            except Exception as err:
                self.callback_errors += 1
                _ratelog.warning(f"live:{key}", "liveliness handler for %s failed: %r", key, err)

        try:
            sub = self._session.liveliness().declare_subscriber(key, on_sample, history=history)
        except zenoh.ZError as err:
            raise BusError(f"could not watch liveliness {key!r}: {zenoh_reason(err)}") from err
        self._keep.append(sub)
        return sub

    def close(self) -> None:
        for obj in reversed(self._keep):
            with contextlib.suppress(zenoh.ZError, AttributeError):
                obj.undeclare()
        self._keep.clear()
        with contextlib.suppress(zenoh.ZError):
            self._session.close()
