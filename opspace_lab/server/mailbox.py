"""The only channel from the GUI (viser's callback threads) to the simulation thread."""

from __future__ import annotations

import threading


class Mailbox:
    """Commands posted by any thread, drained once per tick by the simulation thread, in order."""

    def __init__(self):
        self._lock = threading.Lock()
        self._items: list[tuple] = []

    def post(self, kind: str, *args) -> None:
        with self._lock:
            self._items.append((kind, *args))

    def drain(self) -> list[tuple]:
        with self._lock:
            items, self._items = self._items, []
        return items
