"""What one address (one machine of the class's network) may take from the lab, whatever the number of its
connections (docs/deployment.md, "One machine's budget"): the door (door.py) asks `Addresses` at each websocket
handshake and each message.

    connections  at most Budgets.connections open websockets per address; the next is refused at the handshake
    messages     Budgets.rate a second after a burst of Budgets.burst, for all of an address's connections together
                 (a token bucket per address, beside each connection's own: door.RATE)
    stall        a connection that leaves its frames unread for Budgets.stall seconds is closed (door.py)
A driver's connection (the instructor's) is counted by none of them (door.Door.exempt).
"""

from __future__ import annotations

import dataclasses
import time

KEPT = 1024  # addresses whose budget is kept after their last connection closed (a reconnect gets no fresh burst)


class Throttle:
    """A token bucket: take() is how long [s] the next event must wait to keep `rate` a second after `burst`."""

    def __init__(self, rate: float, burst: float, clock=time.monotonic):
        self.rate, self.burst, self.clock = rate, float(burst), clock
        self.level, self.t = float(burst), clock()

    def take(self) -> float:
        now = self.clock()
        self.level = min(self.burst, self.level + (now - self.t) * self.rate) - 1.0
        self.t = now
        return 0.0 if self.level >= 0.0 else -self.level / self.rate


@dataclasses.dataclass(frozen=True)
class Budgets:
    """What one address may take (serve --max-connections-per-address, --max-messages-per-address)."""

    connections: int = 8  # open websockets: a few tabs of one student
    rate: float = 200.0  # [messages/s] of all its connections together, after `burst`
    burst: int = 400
    stall: float = 5.0  # [s] a connection may leave its frames unread with its buffers full

    def __post_init__(self):
        if not (isinstance(self.connections, int) and not isinstance(self.connections, bool)
                and self.connections >= 1):
            raise ValueError(f"connections per address takes an integer >= 1, got {self.connections!r}")
        if not (self.rate > 0 and self.rate < float("inf")):
            raise ValueError(f"messages per address takes a rate > 0 [1/s], got {self.rate!r}")
        if not (self.burst >= 1 and self.stall > 0):
            raise ValueError(f"a burst >= 1 and a stall > 0 s are needed, got {self.burst!r} and {self.stall!r}")


class Addresses:
    """The open websockets and the message bucket of each address (one owner: the server's event loop)."""

    def __init__(self, budgets: Budgets | None = None, clock=time.monotonic):
        self.budgets, self.clock = budgets or Budgets(), clock
        self.sockets: dict[str, set] = {}
        self.buckets: dict[str, Throttle] = {}

    def opened(self, address: str, connection) -> bool:
        """Whether a new websocket of `address` is taken (then it is counted until `closed`)."""
        mine = self.sockets.setdefault(address, set())
        if len(mine) >= self.budgets.connections:
            return False
        mine.add(connection)
        return True

    def closed(self, address: str, connection) -> None:
        mine = self.sockets.get(address)
        if mine is not None:
            mine.discard(connection)
            if not mine:
                del self.sockets[address]
        if len(self.buckets) > KEPT:  # forget the budgets of addresses with nothing open
            for gone in [a for a in self.buckets if a not in self.sockets]:
                del self.buckets[gone]

    def wait(self, address: str) -> float:
        """How long [s] `address`'s next message must wait to keep to its rate."""
        bucket = self.buckets.get(address)
        if bucket is None:
            bucket = self.buckets[address] = Throttle(self.budgets.rate, self.budgets.burst, self.clock)
        return bucket.take()
