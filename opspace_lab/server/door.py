"""The lab's front door: what a browser reaches before viser sees anything (the threat model: docs/deployment.md).

    handshake  every HTTP request must name, in its Host header, this server at its port: an address it is bound
               to (or a host of --allow-origin); a page reached through another name (DNS rebinding) gets 403. A
               websocket's Origin, when a browser sends one, must be such a page or one given with --allow-origin.
               Both are checked before the connection opens: a refused page receives nothing of the lab.
               Every refusal is the same 403 with the body FORBIDDEN: it names nothing and echoes nothing, and no
               response names the server's software.
    addresses  what one machine may take, whatever its number of connections (Budgets): at most `connections`
               open websockets per address (the next one is refused at the handshake), and `rate` requests and
               messages a second after a burst of `burst` for all of that address's connections together (a
               request over it is refused, a message waits); a driver's connection (the instructor's, `exempt`)
               is never slowed by its address's budget, nor refused.
    frames     each connection's messages: at most MAX_MESSAGE bytes (a larger one closes the connection, 1009),
               at most RATE a second after a burst of BURST (a faster sender waits: its own socket is slowed, and
               websockets queues at most 16 frames), each a msgpack map of at most MAX_DEPTH levels naming one of
               PAGE_MESSAGES (what the lab's page sends), well formed by the fields viser's protocol declares; then
               `judge` (gate.Gate) decides by the sender's role. Anything else is dropped before viser reads or
               buffers it (uploads included), counted, and logged in one line, at the 1st, 10th, 100th, ... of a
               kind. Camera messages are coalesced: one per connection per CAMERA_INTERVAL is handled, the latest.
    sending    a connection holds at most SEND_BUFFER bytes in the kernel and websockets' write buffer; one that
               leaves its frames unread for `stall` seconds (its buffers full) is closed, not buffered for.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import socket
import typing
from urllib.parse import urlsplit

import msgspec
from websockets.asyncio.server import ServerConnection

from ._viser_compat import client_id_of, message_types, open_server, parse_message
from .addresses import Addresses, Budgets, Throttle

MAX_MESSAGE = 32 * 1024  # [bytes] the largest frame taken (the page's largest, a camera message, is ~300)
MAX_DEPTH = 6  # [levels] of a frame's nesting (the page's deepest, a GUI update's value of a vector, is 3)
RATE, BURST = 100.0, 200  # [messages/s] per connection, after a burst (the page sends ~20/s while dragging)
CAMERA_INTERVAL = 1 / 30  # [s] one camera message per connection handled per interval (a page sends up to ~60/s)
SEND_BUFFER = 256 * 1024  # [bytes] a connection's kernel send buffer (a LAN moves it in milliseconds)
FORBIDDEN = "Forbidden\n"  # the body of every refusal
CAMERA = "ViewerCameraMessage"
PAGE_MESSAGES = ("ViewerCameraMessage", "GuiUpdateMessage", "SceneNodeClickMessage", "SceneNodeDragMessage")
log = logging.getLogger("opspace_lab.server")


def depth(value, limit: int = MAX_DEPTH) -> int:
    """How deeply `value` (a decoded frame) nests, counting at most to limit + 1."""
    if limit < 0 or not isinstance(value, (dict, list, tuple)):
        return 0
    items = value.values() if isinstance(value, dict) else value
    return 1 + max((depth(v, limit - 1) for v in items), default=0)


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


def well_formed(cls: type, mapping: dict, hints: dict | None = None) -> bool:
    """Whether a frame's map has exactly the fields viser's protocol declares for `cls` (their types: `hints`,
    typing.get_type_hints(cls)), each of its type (read before viser parses it: viser would warn on each mismatch
    and raise on a missing or extra field)."""
    hints = typing.get_type_hints(cls) if hints is None else hints
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    given = {k: v for k, v in mapping.items() if k != "type"}
    required = {n for n, f in fields.items() if f.default is dataclasses.MISSING
                and f.default_factory is dataclasses.MISSING}
    return (required <= set(given) <= set(fields)
            and all(_fits(v, hints[k]) for k, v in given.items()))


class Door:
    """hosts: the names and addresses this server answers to (lowercase, IPv6 without brackets);
    allow_origins: other pages (scheme://host[:port]) whose websocket is taken, each host at its port answered to
    too (a name or address the lab is reached by through a proxy or a container's published port); budgets: what
    one address may take (addresses.Budgets)."""

    def __init__(self, hosts, allow_origins=(), budgets: Budgets | None = None):
        self.allow_origins = {o.rstrip("/").lower() for o in allow_origins}
        self.hosts = {h.lower().strip("[]") for h in hosts}
        self.named = {(u.hostname, u.port or {"http": 80, "https": 443}[u.scheme])
                      for u in map(urlsplit, self.allow_origins)}  # (host, port) of --allow-origin
        self.port: int | None = None  # the bound port, once the server listens
        self.judge = None  # (client id, message) -> bool: gate.Gate.allows, once the lab's GUI exists
        self.exempt = lambda client_id: False  # whether a client drives (the gate's: its budgets do not apply)
        self.server: typing.Any = None  # the viser server, once open
        self.tally = Tally()
        self.addresses = Addresses(budgets)
        self.classes = {name: cls for name, cls in message_types().items() if name in PAGE_MESSAGES}
        self.hints = {name: typing.get_type_hints(cls) for name, cls in self.classes.items()}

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
        """None: taken (viser answers); else the fixed 403. A request of an address over its message budget (a
        page's files, fetched in a loop) or over its websockets is refused too."""
        websocket = request.headers.get("Upgrade", "").lower() == "websocket"
        reason, who = self.refusal(request.headers, websocket), "handshake"
        if reason is None:
            who = f"address {connection.address}"
            if self.addresses.wait(connection.address) > 0.0:
                reason = f"over {self.addresses.budgets.rate:g} requests and messages a second of one address"
            elif websocket and not self.addresses.opened(connection.address, connection):
                reason = f"more than {self.addresses.budgets.connections} websockets of one address"
            else:
                return None
        self.tally.count(who, "refused: " + reason)
        return connection.respond(403, FORBIDDEN)

    # -- the frames -------------------------------------------------------------------------------------------
    def connection_class(self) -> type:
        door = self

        class DoorConnection(ServerConnection):
            """A websocket whose recv() returns only the frames the door admits, one camera message of each
            CAMERA_INTERVAL (the latest), and that is closed when it leaves its frames unread for a stall."""

            def __init__(self, *args, **kwargs):
                super().__init__(*args, **kwargs)
                self.throttle, self.client_id, self.address = Throttle(RATE, BURST), None, "?"
                self.camera: bytes | None = None  # the latest camera message not yet handled
                self.camera_due, self.stall = 0.0, None

            def connection_made(self, transport) -> None:
                super().connection_made(transport)
                peer = transport.get_extra_info("peername")
                self.address = str(peer[0]) if peer else "?"
                sock = transport.get_extra_info("socket")
                if sock is not None:  # what one unread page can make the kernel hold
                    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER)

            def connection_lost(self, exc) -> None:
                door.addresses.closed(self.address, self)
                if self.stall is not None:
                    self.stall.cancel()
                super().connection_lost(exc)

            def pause_writing(self) -> None:
                super().pause_writing()
                self.stall = asyncio.get_running_loop().call_later(door.addresses.budgets.stall, door.stalled, self)

            def resume_writing(self) -> None:
                super().resume_writing()
                if self.stall is not None:
                    self.stall.cancel()
                    self.stall = None

            async def recv(self, decode=None):
                loop = asyncio.get_running_loop()
                while True:
                    if self.camera is None:
                        raw = await super().recv(decode)
                    else:
                        try:
                            raw = await asyncio.wait_for(super().recv(decode), self.camera_due - loop.time())
                        except TimeoutError:  # the latest camera message, due now
                            raw, self.camera = self.camera, None
                            self.camera_due = loop.time() + CAMERA_INTERVAL
                            if door.check(self, raw):
                                return raw
                            continue
                    if await door.admit(self, raw):
                        return raw

        return DoorConnection

    def drives(self, conn) -> bool:
        """Whether the connection is a driver's (the instructor's): no budget of its address holds it."""
        return conn.client_id is not None and bool(self.exempt(conn.client_id))

    def stalled(self, conn) -> None:
        """A connection whose frames have gone unread for a stall: closed, unless it drives."""
        conn.stall = None
        if conn.paused and not self.drives(conn):
            self.tally.count(f"address {conn.address}", "connections closed: frames unread for "
                             f"{self.addresses.budgets.stall:g} s")
            conn.transport.abort()

    async def admit(self, conn, raw) -> bool:
        """Whether a frame goes to viser now (a camera message within CAMERA_INTERVAL is kept as the latest)."""
        if conn.client_id is None and self.server is not None:
            conn.client_id = client_id_of(self.server, conn)
        who = f"client {conn.client_id}"
        wait = conn.throttle.take()
        if not self.drives(conn):
            wait = max(wait, self.addresses.wait(conn.address))
        if wait > 0.0:
            self.tally.count(who, "messages slowed to the rate limit")
            await asyncio.sleep(wait)  # the sender's own socket is slowed; others go on
        now = asyncio.get_running_loop().time()
        mapping = self.decode(who, raw)
        if mapping is None or not self.formed(who, mapping):
            return False
        if mapping["type"] == CAMERA and (conn.camera is not None or now < conn.camera_due):
            conn.camera = raw  # handled when due, unless a later one replaces it
            return False
        if mapping["type"] == CAMERA:
            conn.camera_due = now + CAMERA_INTERVAL
        return self.check(conn, raw)

    def check(self, conn, raw) -> bool:
        """Whether viser reads a well-formed frame and the judge (the gate) allows it."""
        message = self.read(f"client {conn.client_id}", raw)
        return message is not None and self.judge is not None and bool(self.judge(conn.client_id, message))

    def decode(self, who: str, raw) -> dict | None:
        """The frame as a msgpack map of at most MAX_DEPTH levels naming one of PAGE_MESSAGES; else None
        (counted, one log line)."""
        if not isinstance(raw, bytes):
            self.tally.count(who, "malformed message dropped (a text frame)")
            return None
        try:
            mapping = msgspec.msgpack.decode(raw)
        except (msgspec.DecodeError, RecursionError):
            mapping = None
        kind = mapping.get("type") if isinstance(mapping, dict) else None
        if not isinstance(kind, str):
            self.tally.count(who, "malformed message dropped (not a msgpack map with a type)")
            return None
        if kind not in PAGE_MESSAGES:  # before viser reads it: an upload never reaches viser's buffers
            shown = kind[:40] if kind.isidentifier() else "an unknown type"
            self.tally.count(who, f"{shown} refused: not a message the lab's page sends")
            return None
        if depth(mapping) > MAX_DEPTH:
            self.tally.count(who, f"malformed message dropped ({kind} nested over {MAX_DEPTH} levels)")
            return None
        return mapping

    def formed(self, who: str, mapping: dict) -> bool:
        """Whether a decoded frame has the fields viser's protocol declares for its type, each of its type."""
        kind = mapping["type"]
        if well_formed(self.classes[kind], mapping, self.hints[kind]):
            return True
        self.tally.count(who, f"malformed message dropped ({kind} with missing, extra or mistyped fields)")
        return False

    def read(self, who: str, raw):
        """A well-formed frame as viser's protocol reads it; None where it cannot (counted, one log line)."""
        try:
            return parse_message(raw)
        except Exception as err:  # what the checks let through and viser still cannot read
            self.tally.count(who, f"malformed message dropped ({type(err).__name__})")
            return None
