"""The lab's front door: what a browser reaches before viser sees anything (the threat model: docs/deployment.md).

    handshake  every HTTP request must name, in its Host header, this server at its port: an address it is bound
               to (or a host of --allow-origin); a page reached through another name (DNS rebinding) gets 403. A
               websocket's Origin, when a browser sends one, must be such a page or one given with --allow-origin.
               Both are checked before the connection opens: a refused page receives nothing of the lab.
    frames     each connection's messages: at most MAX_MESSAGE bytes (a larger one closes the connection, 1009),
               at most RATE a second after a burst of BURST (a faster sender waits: its own socket is slowed, and
               websockets queues at most 16 frames), each a msgpack map naming one of PAGE_MESSAGES (what the
               lab's page sends), well formed by the fields viser's protocol declares; then `judge` (gate.Gate)
               decides by the sender's role. Anything else is dropped before viser reads or buffers it (uploads
               included), counted, and logged in one line, at the 1st, 10th, 100th, ... of a kind.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import time
import typing
from urllib.parse import urlsplit

import msgspec
from websockets.asyncio.server import ServerConnection

from ._viser_compat import client_id_of, message_types, open_server, parse_message

MAX_MESSAGE = 32 * 1024  # [bytes] the largest frame taken (the page's largest, a camera message, is ~300)
RATE, BURST = 100.0, 200  # [messages/s] per connection, after a burst (the page sends ~20/s while dragging)
PAGE_MESSAGES = ("ViewerCameraMessage", "GuiUpdateMessage", "SceneNodeClickMessage", "SceneNodeDragMessage")
log = logging.getLogger("opspace_lab.server")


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


class Tally:
    """Refusals counted by (who, what); one log line at the 1st, 10th, 100th, ... of each, never a traceback."""

    def __init__(self):
        self.counts: dict[tuple, int] = {}

    def count(self, who: str, what: str) -> int:
        n = self.counts[(who, what)] = self.counts.get((who, what), 0) + 1
        if math.log10(n).is_integer():
            log.warning("%s: %s (%d so far)", who, what, n)
        return n

    def total(self, what_starts: str = "") -> int:
        return sum(n for (_, what), n in self.counts.items() if what.startswith(what_starts))


def _fits(value, hint) -> bool:
    """Whether a parsed value has the type viser's protocol declares for the field (numbers may come as ints)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is typing.Any:
        return True
    if origin is typing.Union:
        return any(_fits(value, a) for a in args)
    if origin is typing.Literal:
        return any(value == a and type(value) is type(a) for a in args)
    if origin is tuple:
        if not isinstance(value, (tuple, list)):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_fits(v, args[0]) for v in value)
        return len(value) == len(args) and all(_fits(v, a) for v, a in zip(value, args))
    if origin is dict:
        return isinstance(value, dict) and all(isinstance(k, str) for k in value)
    if hint is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, hint) if isinstance(hint, type) else False


def well_formed(cls: type, mapping: dict) -> bool:
    """Whether a frame's map has exactly the fields viser's protocol declares for `cls`, each of its type (read
    before viser parses it: viser would warn on each mismatch and raise on a missing or extra field)."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    given = {k: v for k, v in mapping.items() if k != "type"}
    required = {n for n, f in fields.items() if f.default is dataclasses.MISSING
                and f.default_factory is dataclasses.MISSING}
    return (required <= set(given) <= set(fields)
            and all(_fits(v, hints[k]) for k, v in given.items()))


class Door:
    """hosts: the names and addresses this server answers to (lowercase, IPv6 without brackets);
    allow_origins: other pages (scheme://host[:port]) whose websocket is taken, each host at its port answered to
    too (a name or address the lab is reached by through a proxy or a container's published port)."""

    def __init__(self, hosts, allow_origins=()):
        self.allow_origins = {o.rstrip("/").lower() for o in allow_origins}
        self.hosts = {h.lower().strip("[]") for h in hosts}
        self.named = {(u.hostname, u.port or {"http": 80, "https": 443}[u.scheme])
                      for u in map(urlsplit, self.allow_origins)}  # (host, port) of --allow-origin
        self.port: int | None = None  # the bound port, once the server listens
        self.judge = None  # (client id, message) -> bool: gate.Gate.allows, once the lab's GUI exists
        self.server = None
        self.tally = Tally()
        self.classes = {name: cls for name, cls in message_types().items() if name in PAGE_MESSAGES}

    def open(self, host: str, port: int):
        """The viser server behind this door (its port read back: viser may take the next free one)."""
        self.server = open_server(host, port, self.on_request, self.connection_class(), MAX_MESSAGE)
        self.port = self.server.get_port()
        return self.server

    # -- the handshake ----------------------------------------------------------------------------------------
    def refusal(self, headers, websocket: bool) -> str | None:
        """Why a request is refused (None: taken): its Host, and a websocket's Origin."""
        host = headers.get("Host", "")
        if not self._ours(f"//{host}", 80):
            return f"Host {host[:80]!r} is not this lab's address (serve --allow-origin adds a name)"
        origin = headers.get("Origin")
        if websocket and origin is not None and origin.rstrip("/").lower() not in self.allow_origins:
            if not (urlsplit(origin).scheme in ("http", "https") and self._ours(origin, None)):
                return f"a page of {origin[:80]!r} may not open the lab's websocket (serve --allow-origin adds one)"
        return None

    def _ours(self, address: str, default_port: int | None) -> bool:
        try:
            parts = urlsplit(address)
            port = parts.port or default_port or {"http": 80, "https": 443}.get(parts.scheme)
        except ValueError:
            return False
        return (parts.hostname in self.hosts and port == self.port) or (parts.hostname, port) in self.named

    def on_request(self, connection, request):
        reason = self.refusal(request.headers, request.headers.get("Upgrade", "").lower() == "websocket")
        if reason is None:
            return None
        self.tally.count("handshake", "refused: " + reason)
        return connection.respond(403, f"opspace-lab: {reason}\n")

    # -- the frames -------------------------------------------------------------------------------------------
    def connection_class(self) -> type:
        door = self

        class DoorConnection(ServerConnection):
            """A websocket whose recv() returns only the frames the door admits."""

            def __init__(self, *args, **kwargs):
                super().__init__(*args, **kwargs)
                self.throttle, self.client_id = Throttle(RATE, BURST), None

            async def recv(self, decode=None):
                while True:
                    raw = await super().recv(decode)
                    if await door.admit(self, raw):
                        return raw

        return DoorConnection

    async def admit(self, conn, raw) -> bool:
        wait = conn.throttle.take()
        if wait > 0.0:
            await asyncio.sleep(wait)  # the sender's own socket is slowed; others go on
        if conn.client_id is None and self.server is not None:
            conn.client_id = client_id_of(self.server, conn)
        who = f"client {conn.client_id}"
        if wait > 0.0:
            self.tally.count(who, "messages slowed to the rate limit")
        message = self.parse(who, raw)
        return message is not None and self.judge is not None and bool(self.judge(conn.client_id, message))

    def parse(self, who: str, raw):
        """The frame as a message of PAGE_MESSAGES, well formed; else None (counted, one log line)."""
        if not isinstance(raw, bytes):
            self.tally.count(who, "malformed message dropped (a text frame)")
            return None
        try:
            mapping = msgspec.msgpack.decode(raw)
        except msgspec.DecodeError:
            mapping = None
        kind = mapping.get("type") if isinstance(mapping, dict) else None
        if not isinstance(kind, str):
            self.tally.count(who, "malformed message dropped (not a msgpack map with a type)")
            return None
        if kind not in PAGE_MESSAGES:  # before viser reads it: an upload never reaches viser's buffers
            shown = kind[:40] if kind.isidentifier() else "an unknown type"
            self.tally.count(who, f"{shown} refused: not a message the lab's page sends")
            return None
        if not well_formed(self.classes[kind], mapping):
            self.tally.count(who, f"malformed message dropped ({kind} with missing, extra or mistyped fields)")
            return None
        try:
            message = parse_message(raw)
        except Exception as err:  # what the check above let through and viser still cannot read
            self.tally.count(who, f"malformed message dropped ({kind}: {type(err).__name__})")
            return None
        return message
