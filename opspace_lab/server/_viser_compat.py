"""Every use of viser's private internals, in one place: written against viser 1.1.1 (pyproject pins viser~=1.1.1).

viser has no public hook for what the lab's door and gate do (door.py, gate.py): check every HTTP request and
websocket handshake before viser answers it, see every frame a browser sends before viser parses or buffers it,
know which viser client a websocket connection is, parse a frame with viser's protocol, and send one client's
control its value again without changing it. The lab also names a control by the uuid viser's protocol carries.
Nothing else in the lab touches a private attribute of viser (tests/test_layout.py checks it), and
tests/test_compat.py fails on the installed version differing from VISER_VERSION or on any name in PRIVATE gone:
an upgrade of viser fails there, loudly, instead of somewhere in a running lab.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import viser
import websockets.asyncio.server as ws_server
from viser import _messages

VISER_VERSION = "1.1.1"  # the version this module was written against (pyproject: viser~=1.1.1)

# What this module relies on: (where, private attribute). tests/test_compat.py checks each on a live server.
PRIVATE = (
    ("viser.ViserServer", "_websock_server"),  # the server's websocket server
    ("viser.infra._infra", "websockets"),  # viser opens its socket with websockets.asyncio.server.serve(...)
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
ViewerCameraMessage = _messages.ViewerCameraMessage

Message = _messages.Message
_OPENING = threading.Lock()  # one server opens at a time: open_server swaps a module attribute while it does


def open_server(host: str, port: int, on_request: Callable, connection_class: type, max_size: int):
    """A viser server whose websocket server (i) calls `on_request(connection, request)` at every HTTP request
    and websocket handshake before viser's own handler (a websockets Response refuses it: the page or socket gets
    that and nothing else), (ii) makes each connection a `connection_class` (a subclass of websockets'
    ServerConnection, e.g. one whose recv() filters frames) and (iii) takes messages of at most `max_size` bytes
    (a larger one closes the connection, 1009); no response carries a Server header. viser starts its server
    inside its constructor by calling websockets.asyncio.server.serve through the module attribute; the attribute
    is swapped for that call only."""
    real = ws_server.serve

    def serve(handler, *args, **kwargs):
        viser_http = kwargs.get("process_request")

        def process_request(connection, request):
            refused = on_request(connection, request)
            if refused is not None:
                return refused
            return viser_http(connection, request) if viser_http is not None else None

        kwargs.update(process_request=process_request, create_connection=connection_class, max_size=max_size,
                      server_header=None)  # no response names the server's software
        return real(handler, *args, **kwargs)

    with _OPENING:
        ws_server.serve = serve  # type: ignore[misc,assignment]  # a patch of websockets' `serve` class: viser's
        try:                     # own call goes through `serve` above, with the door's hooks
            return viser.ViserServer(host=host, port=port, verbose=False)
        finally:
            ws_server.serve = real  # type: ignore[misc]


def client_id_of(server, connection) -> int | None:
    """The viser client id of a websocket connection (None: not, or no longer, one of the server's clients)."""
    for client_id, conn in list(server._websock_server._live_connections.items()):
        if conn is connection:
            return client_id
    return None


def parse_message(raw: bytes):
    """A frame as viser's protocol reads it (a Message); raises on anything it cannot read."""
    return _messages.Message.deserialize(raw)


def message_types() -> dict[str, type]:
    """Every message class viser's protocol defines, by the name its frames carry as "type"."""
    out, todo = {}, [_messages.Message]
    while todo:
        for sub in todo.pop().__subclasses__():
            todo.append(sub)
            if not sub.__name__.startswith("_"):
                out[sub.__name__] = sub
    return out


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
