"""The lab's judge of every message a browser sends, by the sender's role, once the door (door.py) has admitted it
as one of the page's four kinds, well formed. Deny by default: what is not named here is dropped.

    camera   ViewerCameraMessage: anyone (it is what makes a connection a viser client)
    controls GuiUpdateMessage of one of the lab's controls: its value only, from a driver, passing
             controls.check; of one of the sender's own controls (gate.own: its instructor-token field and
             button, a button group of its own): a text of at most MAX_TEXT characters, a press, one of the
             group's options; of one of its own vote buttons (server.vote: Predict): what `ballot` allows (one of
             the open question's letters, for that question only, one press per interval), a refusal said. Any
             other uuid (the shared File field, ...) is dropped
    drags    SceneNodeDragMessage and SceneNodeClickMessage on one of the arms' links, from a driver, with
             finite positions within reach
    drivers  with an instructor token set, only the client that presented it last (its field, then its Drive
             button) drives, one at a time: the newer takes over and the one before watches again; every other
             client watches. Token attempts: one check per TOKEN_INTERVAL per address at most, whatever its
             connections (`address_of`; without it per connection; sooner ones, and those of a client already
             gone, are refused unchecked), failures counted and logged by count; the token itself is never
             logged, shown or put in a URL
A refused GUI value is never applied: the sending client's display is set back to the current value. Each refusal
is reported once through `on_refuse`.
"""

from __future__ import annotations

import hmac
import threading
import time
from collections.abc import Callable

from ..live.commands import MAX_DRAG_REACH, drag_point_ok
from ._viser_compat import (
    GuiUpdateMessage,
    SceneNodeClickMessage,
    SceneNodeDragMessage,
    ViewerCameraMessage,
    live_connection,
    resend_value,
)
from .controls import Control, check
from .door import Tally

MAX_TEXT = 200  # [characters] of a client's own text field (its token attempt)
TOKEN_INTERVAL = 1.0  # [s] between two token checks of one address (or connection) at least
MIN_TOKEN = 8  # [characters] the shortest instructor token serve takes
WATCHES = "this browser watches; only the instructor drives the lab"  # why a watcher's change is refused


def remote_address(server) -> Callable[[int], str | None]:
    """Gate's `address_of` for a viser server: a client id -> the IP address its connection comes from (None: the
    client is gone)."""

    def address_of(client_id: int) -> str | None:
        connection = live_connection(server, client_id)
        peer = None if connection is None else connection.remote_address  # None too once its socket closed
        return str(peer[0]) if peer else None

    return address_of


class Gate:
    def __init__(self, controls: dict[str, tuple[Control, object]], draggable: set[str], on_refuse,
                 token: str | None = None, tally: Tally | None = None, clock=time.monotonic,
                 address_of: Callable[[int], str | None] | None = None):
        """controls: uuid -> (Control, handle); draggable: the scene node names of the arm's links; address_of: a
        client id -> its remote IP address (None: gone), whose token attempts share one interval (remote_address;
        None: each connection has its own)."""
        self.controls, self.draggable, self.on_refuse = controls, draggable, on_refuse
        self.token = token or None
        self.drivers: set[int] = set()  # the one client that drives (empty: none yet, or it left)
        self.own: dict[int, dict[str, str | tuple]] = {}  # client id -> {uuid: "text" | "button" | "vote" | the
        #                                                   options of a button group} of its own controls
        self.ballot: Callable[[int, str, object], str | None] | None = None  # a vote's check (server.vote)
        self.tally, self.clock, self.address_of = tally or Tally(), clock, address_of
        self._last_try: dict[int, float] = {}  # client id -> its last checked attempt
        self._address_try: dict[str, float] = {}  # address -> its last checked attempt (with address_of)
        self._lock = threading.Lock()  # viser runs callbacks in a thread pool: one attempt checked at a time

    # -- who drives -------------------------------------------------------------------------------------------
    def may_drive(self, client_id: int) -> bool:
        return self.token is None or client_id in self.drivers

    def present_token(self, client_id: int, token) -> str:
        """"accepted" (this client drives now, and only it), "wrong", "too soon" (within TOKEN_INTERVAL of the
        last check of its address, or of its connection without `address_of`) or "gone" (no address: the client
        left), the last two unchecked."""
        with self._lock:
            address = None if self.address_of is None else self.address_of(client_id)
            who = f"client {client_id}" if address is None else f"address {address}"
            if self.address_of is not None and address is None:
                self.tally.count(who, "instructor-token attempts refused unchecked (client gone)")
                return "gone"
            now = self.clock()
            self._address_try = {a: t for a, t in self._address_try.items() if now - t < TOKEN_INTERVAL}
            if now - self._last_try.get(client_id, -1e9) < TOKEN_INTERVAL or address in self._address_try:
                self.tally.count(who, "instructor-token attempts refused unchecked (too soon)")
                return "too soon"
            self._last_try[client_id] = now
            if address is not None:
                self._address_try[address] = now
            if self.token is not None and hmac.compare_digest(str(token).encode(), self.token.encode()):
                self.drivers.add(client_id)  # the newer takes over: the one before watches from now on
                self.drivers.intersection_update({client_id})
                return "accepted"
            self.tally.count(who, "wrong instructor-token attempts")
            return "wrong"

    def forget(self, client_id: int) -> None:
        """A client left; its address's interval stays (a reconnect from there gets no fresh one)."""
        self.drivers.discard(client_id)
        self.own.pop(client_id, None)
        self._last_try.pop(client_id, None)

    # -- the judge --------------------------------------------------------------------------------------------
    def allows(self, client_id, message) -> bool:
        """Whether viser may act on this message (the door's judge); a refused value is set back and said."""
        if isinstance(message, ViewerCameraMessage):
            return True
        if isinstance(message, GuiUpdateMessage):
            if message.uuid in self.controls:
                return self._gui_update(client_id, message)
            return self._own_update(client_id, message)
        if isinstance(message, SceneNodeDragMessage):
            return self._drag(client_id, message)
        if isinstance(message, SceneNodeClickMessage):  # selects an arm: a driver's action
            return message.name in self.draggable and self.may_drive(client_id)
        return False

    def _own_update(self, client_id, message) -> bool:
        kind = self.own.get(client_id, {}).get(message.uuid)
        if kind is None or set(message.updates) != {"value"}:
            return False
        value = message.updates["value"]
        if kind == "text":
            return isinstance(value, str) and len(value) <= MAX_TEXT
        if kind == "vote":
            reason = "Predict: no vote is open" if self.ballot is None else self.ballot(client_id, message.uuid, value)
            if reason is not None:
                self.tally.count(f"client {client_id}", "votes refused")
                self.on_refuse(reason)
            return reason is None
        if isinstance(kind, tuple):
            return isinstance(value, str) and value in kind
        return kind == "button"

    def _gui_update(self, client_id, message) -> bool:
        control, handle = self.controls[message.uuid]
        if set(message.updates) != {"value"}:
            self._revert(handle)
            self.on_refuse(f"{control.label}: only its value can be set")
            return False
        if not self.may_drive(client_id):
            self._revert(handle)
            self.on_refuse(f"{control.label}: {WATCHES}")
            return False
        ok, _, reason = check(control, message.updates["value"])
        if not ok:
            self._revert(handle)
            self.on_refuse(reason)
        return ok

    def _drag(self, client_id, message) -> bool:
        if message.name not in self.draggable:
            return False  # not one of the arm's links: nothing of the lab's
        if not self.may_drive(client_id):
            self.on_refuse(f"drag: {WATCHES}")
            return False
        if message.phase != "end" and not (drag_point_ok(message.start_position)
                                           and drag_point_ok(message.end_position)):
            self.on_refuse(f"drag refused: positions must be finite and within {MAX_DRAG_REACH:g} m of the base")
            return False
        return True

    def _revert(self, handle) -> None:
        """Send the handle's current value again (the setter skips an unchanged value, so queue it directly)."""
        resend_value(handle)
