"""Every use of viser's private internals, in one place: written against viser 1.1.1 (pyproject pins viser~=1.1.1).

viser has no public hook for what the gate does (see gate.py): see each message a browser sends before viser acts
on it, read the websocket request behind a client (its Origin, Host and path), close one connection, and send one
client's control its value again without changing it. The lab also names a control by the uuid viser's protocol
carries. Nothing else in the lab touches a private attribute of viser (tests/test_layout.py checks it), and
tests/test_compat.py fails on the installed version differing from VISER_VERSION or on any name in PRIVATE gone:
an upgrade of viser fails there, loudly, instead of somewhere in a running lab.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable

from viser import _messages

VISER_VERSION = "1.1.1"  # the version this module was written against (pyproject: viser~=1.1.1)

# What this module relies on: (where, private attribute). tests/test_compat.py checks each on a live server.
PRIVATE = (
    ("viser.ViserServer", "_websock_server"),  # the server's websocket server
    ("viser.infra.WebsockServer", "_handle_incoming_message"),  # its dispatch of every incoming message
    ("viser.infra.WebsockServer", "_live_connections"),  # client id -> websockets ServerConnection
    ("viser.GuiInputHandle", "_impl"),  # a control's state: uuid, value, is_button, gui_api
    ("viser.GuiApi", "_websock_interface"),  # where a control's messages are queued
    ("viser.SceneNodeHandle", "_impl"),  # a scene node's state: click_cb
    ("viser", "_messages"),  # the protocol's message classes
)

# The protocol's messages the gate inspects (viser._messages: no public name for them).
GuiUpdateMessage = _messages.GuiUpdateMessage
SceneNodeDragMessage = _messages.SceneNodeDragMessage
SceneNodeClickMessage = _messages.SceneNodeClickMessage

Dispatch = Callable[[int, object], Awaitable[None]]


def wrap_dispatch(server, handler: Dispatch) -> Dispatch:
    """Put `handler` (an async function of (client id, message)) in front of `server`'s dispatch of every
    incoming message; returns viser's own dispatch, which the handler awaits for a message it lets through."""
    ws = server._websock_server
    dispatch = ws._handle_incoming_message
    ws._handle_incoming_message = handler
    return dispatch


def live_connection(server, client_id: int):
    """The websockets connection of a connected client (its `.request` holds the handshake's headers and path,
    `.close(code, reason)` ends it), or None where the client is gone or unknown."""
    return server._websock_server._live_connections.get(client_id)


def handle_uuid(handle) -> str:
    """The uuid by which viser's protocol names a GUI control (the `uuid` of a GuiUpdateMessage)."""
    return handle._impl.uuid


def resend_value(handle) -> None:
    """Queue a control's current value to the browsers again, unchanged (setting `handle.value` to the value it
    has sends nothing): what sets a refused change back on the display that sent it. Buttons hold no value."""
    impl = handle._impl
    if impl.is_button:
        return
    impl.gui_api._websock_interface.queue_message(GuiUpdateMessage(impl.uuid, {"value": impl.value}))


def click_callbacks(handle) -> list:
    """The click callbacks registered on a scene node (empty: the node is not clickable)."""
    return list(handle._impl.click_cb)
