"""The only channel from the GUI (viser's callback threads) to the simulation thread."""

from __future__ import annotations

import threading


class Mailbox:
    """Commands (commands.py) posted by any thread, drained once per tick by the simulation thread, in order."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._items: list = []

    def post(self, command: object) -> None:
        with self._lock:
            self._items.append(command)

    def drain(self) -> list:
        with self._lock:
            items, self._items = self._items, []
        return items
