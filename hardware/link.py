"""Link supervision shared by the real bases: when to try a lost device link again."""

from __future__ import annotations


class Backoff:
    """When to try a lost link again: doubling delays from ``first`` up to ``cap`` seconds."""

    def __init__(self, first: float = 0.1, cap: float = 5.0) -> None:
        self.first, self.cap = first, cap
        self.delay = first
        self.next_at = 0.0

    def due(self, now: float) -> bool:
        return now >= self.next_at

    def failed(self, now: float) -> None:
        self.next_at = now + self.delay
        self.delay = min(self.cap, self.delay * 2.0)

    def succeeded(self) -> None:
        self.delay = self.first
        self.next_at = 0.0
