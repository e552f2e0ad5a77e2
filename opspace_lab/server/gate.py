"""The one door from the network into the lab: every message a browser sends passes here before viser acts on it.

    origin  a websocket opened from a page of another origin (a browser's Origin header that names neither this
            server's own host nor one given with --allow-origin) is closed, its messages dropped
    driver  with an instructor token set, only clients that presented it (in their panel's token field, or by
            opening the instructor URL, whose websocket path carries it) may change controls or drag; the others
            watch (their changes are refused and reverted)
    values  a GUI update of one of the lab's controls must pass controls.check; a drag must name one of the arm's
            links and carry finite positions within reach
A refused GUI value is never applied: the sending client's display is set back to the current value. Each refusal
is reported once through `on_refuse`.
"""

from __future__ import annotations

import hmac
from urllib.parse import unquote, urlsplit

from ._viser_compat import (GuiUpdateMessage, SceneNodeClickMessage, SceneNodeDragMessage, live_connection,
                            resend_value, wrap_dispatch)
from .controls import Control, check
from .commands import MAX_DRAG_REACH, drag_point_ok

DRIVE_PATH = "/drive/"  # the instructor's websocket path, followed by the token


class Gate:
    def __init__(self, server, controls: dict[str, tuple[Control, object]], draggable: set[str], on_refuse,
                 token: str | None = None, allow_origins=()):
        """controls: uuid -> (Control, handle); draggable: the scene node names of the arm's links."""
        self.server, self.controls, self.draggable, self.on_refuse = server, controls, draggable, on_refuse
        self.token = token or None
        self.allow_origins = {o.rstrip("/").lower() for o in allow_origins}
        self.drivers: set[int] = set()
        self._dispatch = wrap_dispatch(server, self._handle)  # every incoming message passes _handle first

    # -- who may connect and drive --------------------------------------------------------------------------------
    def origin_allowed(self, client_id: int) -> bool:
        """No Origin header (not a browser, e.g. a script on this machine) or this server's own origin, or one
        given with --allow-origin."""
        conn = live_connection(self.server, client_id)
        if conn is None or conn.request is None:
            return True
        origin = conn.request.headers.get("Origin")
        if origin is None:
            return True
        if origin.rstrip("/").lower() in self.allow_origins:
            return True
        host = conn.request.headers.get("Host", "")
        return urlsplit(origin).netloc.lower() == host.lower()

    def present_token(self, client_id: int, token: str) -> bool:
        ok = self.token is not None and hmac.compare_digest(str(token).encode(), self.token.encode())
        if ok:
            self.drivers.add(client_id)
        return ok

    def may_drive(self, client_id: int) -> bool:
        """No token set, or this client presented it: in its panel field, or in its websocket's path
        (DRIVE_PATH + token: the instructor URL's ?websocket= points the viser client there)."""
        if self.token is None or client_id in self.drivers:
            return True
        conn = live_connection(self.server, client_id)
        path = unquote(getattr(getattr(conn, "request", None), "path", "") or "")
        if path.startswith(DRIVE_PATH) and self.present_token(client_id, path[len(DRIVE_PATH):]):
            return True
        return False

    def forget(self, client_id: int) -> None:
        self.drivers.discard(client_id)

    # -- the door -----------------------------------------------------------------------------------------------
    async def _handle(self, client_id, message) -> None:
        if not self.origin_allowed(client_id):
            conn = live_connection(self.server, client_id)
            if conn is not None:
                await conn.close(1008, "origin not allowed")
            return
        if isinstance(message, GuiUpdateMessage) and message.uuid in self.controls:
            if not self._gui_update(client_id, message):
                return
        elif isinstance(message, SceneNodeDragMessage):
            if not self._drag(client_id, message):
                return
        elif isinstance(message, SceneNodeClickMessage):  # selects an arm: a driver's action
            if message.name not in self.draggable or not self.may_drive(client_id):
                return
        await self._dispatch(client_id, message)

    def _gui_update(self, client_id, message) -> bool:
        control, handle = self.controls[message.uuid]
        if set(message.updates) != {"value"}:
            self._revert(handle)
            self.on_refuse(f"{control.label}: only its value can be set")
            return False
        if not self.may_drive(client_id):
            self._revert(handle)
            self.on_refuse(f"{control.label}: this browser watches; only the instructor drives the lab")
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
            self.on_refuse("drag: this browser watches; only the instructor drives the lab")
            return False
        if message.phase not in ("start", "update", "end"):
            return False
        if message.phase != "end" and not (drag_point_ok(message.start_position)
                                           and drag_point_ok(message.end_position)):
            self.on_refuse(f"drag refused: positions must be finite and within {MAX_DRAG_REACH:g} m of the base")
            return False
        return True

    def _revert(self, handle) -> None:
        """Send the handle's current value again (the setter skips an unchanged value, so queue it directly)."""
        resend_value(handle)
