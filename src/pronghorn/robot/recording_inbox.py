"""The queue between the threads that receive (network, cameras) and the recorder's writer."""

from __future__ import annotations

import threading

__all__ = ["Inbox"]


class Inbox:
    """A thread-safe queue of (topic, type, log time ns or None, CDR bytes), bounded in bytes."""

    def __init__(self, max_bytes: int) -> None:
        self._lock = threading.Lock()
        self._items: list[tuple[str, str, int | None, bytes]] = []
        self._bytes = 0
        self.max_bytes = max_bytes
        self.dropped = 0

    def put(self, topic: str, typ: str, ns: int | None, data: bytes) -> None:
        """Queue one message (any thread); dropped and counted when it does not fit."""
        with self._lock:
            if self._bytes + len(data) > self.max_bytes:
                self.dropped += 1
                return
            self._items.append((topic, typ, ns, data))
            self._bytes += len(data)

    def take(self) -> list[tuple[str, str, int | None, bytes]]:
        """Everything queued, oldest first; the queue is empty after."""
        with self._lock:
            items, self._items, self._bytes = self._items, [], 0
        return items
