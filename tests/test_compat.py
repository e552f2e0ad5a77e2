"""The two modules that touch viser's and rerun's private internals (server/_viser_compat.py,
record/_rerun_compat.py): the installed versions are the ones they were written against and pyproject pins, every
private name they rely on is still there, and what they do still works on the installed library. An upgrade of
either library fails here first, in one place."""

import importlib
import re
import subprocess
import sys
import warnings
from pathlib import Path

import msgpack
import numpy as np
import pytest
import rerun as rr
import rerun.blueprint as rrb
import viser
from rerun.chunk import RrdReader

from opspace_lab.record import _rerun_compat as rc
from opspace_lab.record.writer import open_stream
from opspace_lab.server import _viser_compat as vc
from tests.conftest import wait_for
from tests.support import Client, free_port

PYPROJECT = (Path(__file__).resolve().parent.parent / "pyproject.toml").read_text()


def pinned(dist: str) -> str:
    """The version pyproject's dependencies pin `dist` to (`dist~=X.Y.Z`)."""
    found = re.findall(rf'"{re.escape(dist)}~=([0-9.]+)"', PYPROJECT)
    assert len(found) == 1, f"pyproject pins {dist} with ~= exactly once, found {found}"
    return found[0]


@pytest.mark.parametrize("module, dist, version", [(vc, "viser", vc.VISER_VERSION),
                                                   (rc, "rerun-sdk", rc.RERUN_VERSION)])
def test_installed_version_is_the_pin_the_compat_module_was_written_against(module, dist, version):
    from importlib.metadata import version as installed

    assert version == pinned(dist), f"{module.__name__} was written against {dist} {version}, pyproject pins it"
    assert f"{dist} {version}" in module.__doc__, "the module states the version it was written against"
    assert installed(dist) == version, (f"{dist} {installed(dist)} is installed, {module.__name__} was written "
                                        f"against {version}: check every name in its PRIVATE, then update it")


def _resolve(dotted: str):
    """A module or an attribute of one, from its dotted name ("rerun.blueprint.Blueprint")."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for name in parts[i:]:
            obj = getattr(obj, name)
        return obj
    raise ImportError(dotted)


def test_every_private_name_rerun_compat_relies_on_exists():
    for where, name in rc.PRIVATE:
        assert hasattr(_resolve(where), name), f"rerun-sdk {rr.__version__}: {where}.{name} is gone"
    assert rr.RecordingStream is _resolve("rerun.recording_stream.RecordingStream")


@pytest.fixture
def viser_server():
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    yield server
    server.stop()


def test_every_private_name_viser_compat_relies_on_exists_on_a_live_server(viser_server):
    server = viser_server
    slider = server.gui.add_slider("Kp", min=0.0, max=100.0, step=1.0, initial_value=50.0)
    node = server.scene.add_icosphere("/ball", radius=0.1)
    ws = getattr(server, "_websock_server")
    infra = importlib.import_module("viser.infra._infra")
    live = {"viser.ViserServer": server, "viser.infra.WebsockServer": ws, "viser.GuiInputHandle": slider,
            "viser.GuiApi": server.gui, "viser.SceneNodeHandle": node, "viser": viser, "viser.infra._infra": infra}
    assert {where for where, _ in vc.PRIVATE} <= set(live), "each place PRIVATE names is checked here"
    for where, name in vc.PRIVATE:
        assert live[where] in (viser, infra) or isinstance(live[where], _resolve(where)), where
        assert hasattr(live[where], name), f"viser {viser.__version__}: {where}.{name} is gone"
    impl = getattr(slider, "_impl")
    assert all(hasattr(impl, a) for a in ("uuid", "value", "is_button", "gui_api"))
    assert hasattr(getattr(node, "_impl"), "click_cb")
    assert hasattr(getattr(server.gui, "_websock_interface"), "queue_message")


def test_what_viser_compat_does_works_on_the_installed_viser(viser_server):
    """The door's hooks on the installed viser: click_callbacks sees a click handler; resend_value sends a value
    again; handle_uuid names a control as its GUI updates do; parse_message reads a client's frame as the message
    class the gate tests for; message_types lists the protocol's classes."""
    server = viser_server
    slider = server.gui.add_slider("Kp", min=0.0, max=100.0, step=1.0, initial_value=50.0)
    node = server.scene.add_icosphere("/ball", radius=0.1)
    assert vc.click_callbacks(node) == []
    node.on_click(lambda event: None)
    assert len(vc.click_callbacks(node)) == 1
    frame = msgpack.packb({"type": "GuiUpdateMessage", "uuid": vc.handle_uuid(slider), "updates": {"value": 75.0}})
    message = vc.parse_message(frame)
    assert isinstance(message, vc.GuiUpdateMessage) and message.updates == {"value": 75.0}
    types = vc.message_types()
    assert {"GuiUpdateMessage", "FileTransferPart", "ViewerCameraMessage"} <= set(types) and len(types) > 100
    client = Client(server.get_port(), keep=True)
    try:
        assert wait_for(lambda: len(server.get_clients()) == 1, timeout=30)
        client.gui(slider, 75.0)
        assert wait_for(lambda: slider.value == 75.0, timeout=30)
        before = len(client.gui_values(slider))
        vc.resend_value(slider)
        assert wait_for(lambda: len(client.gui_values(slider)) > before, timeout=30)
        assert client.gui_values(slider)[-1] == 75.0
    finally:
        client.close()


def test_open_server_puts_a_request_check_and_a_connection_class_before_viser():
    """open_server on the installed viser: on_request sees every request first (its Response is what a refused
    request gets), each websocket is the connection class (whose recv() viser reads), client_id_of finds the
    viser client of a connection, and a frame over max_size closes the connection (1009)."""
    from websockets.asyncio.server import ServerConnection
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    seen, frames = [], []

    def on_request(connection, request):
        seen.append(request.headers.get("X-Probe"))
        return connection.respond(403, "no\n") if request.headers.get("X-Probe") == "refuse" else None

    class Probe(ServerConnection):
        async def recv(self, decode=None):
            raw = await super().recv(decode)
            frames.append(self)
            return raw

    server = vc.open_server("127.0.0.1", free_port(), on_request, Probe, 4096)
    try:
        port = server.get_port()
        with pytest.raises(InvalidStatus) as refused:
            connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"],
                    additional_headers={"X-Probe": "refuse"})
        assert refused.value.response.status_code == 403 and "refuse" in seen
        client = Client(port, headers={"X-Probe": "take"})
        assert wait_for(lambda: len(server.get_clients()) == 1 and frames, timeout=30)
        assert vc.client_id_of(server, frames[0]) == next(iter(server.get_clients()))
        assert vc.client_id_of(server, object()) is None
        client.ws.send(b"\0" * 5000)
        assert wait_for(lambda: client.ws.close_code is not None, timeout=30) and client.ws.close_code == 1009
    finally:
        server.stop()


def _write(path, messages: int = 20, close: bool = True):
    """A small recording through the writer's open_stream (the compat's save_with_blueprint): `messages` text
    rows of 2000 characters, each flushed (one message each)."""
    rec = open_stream(path, "compat-test", rrb.Blueprint(rrb.TextLogView(origin="/events")))
    rng = np.random.default_rng(0)
    for _ in range(messages):
        rec.log("/events", rr.TextLog("".join(rng.choice(list("abcdefghij"), 2000))))
        rec.flush()
    if close:
        rec.disconnect()
    return rec


def _open(path) -> tuple[list, list]:
    """(recordings, warnings caught) of rerun's reader on `path`."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        reader = RrdReader(str(path))
        stores = reader.recordings()
        assert list(reader.blueprints()), "the file holds its blueprint"
    return stores, caught


def test_the_texts_rerun_compat_parses_are_rerun_s(tmp_path):
    """A file still open warns of no footer, a closed one does not; a file cut in the middle of a message raises
    the error torn_prefix reads, and its prefix of that length reads back (without footer)."""
    path = tmp_path / "open.rrd"
    rec = _write(path, close=False)
    stores, caught = _open(path)
    assert len(stores) == 1 and rc.warned_no_footer(caught)
    rec.disconnect()
    stores, caught = _open(path)
    assert len(stores) == 1 and not rc.warned_no_footer(caught)
    data = path.read_bytes()
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(Exception) as err:
        RrdReader(str(cut)).recordings()
    prefix = rc.torn_prefix(err.value)
    assert prefix is not None, f"rerun's error text changed: {err.value}"
    assert 0 < prefix < len(data) // 2
    cut.write_bytes(data[:prefix])
    stores, caught = _open(cut)
    assert len(stores) == 1 and rc.warned_no_footer(caught)
    assert rc.torn_prefix(ValueError("some other damage")) is None


def test_set_aside_keeps_the_stream_and_stops_every_sweep():
    """In a process of its own (the replacement is process-wide): a stream set aside is kept, every stream's
    __del__ is the no-op, and no sweep runs from then on; the process exits at once."""
    code = """
import rerun as rr
from opspace_lab.record import _rerun_compat as rc
assert rc.sweep_orphaned_streams() is True
s = rr.RecordingStream("compat-test")
rc.set_aside(s)
assert rc.FAILED_STREAMS == [s] and rr.RecordingStream.__del__ is rc._no_sweep
assert rc.sweep_orphaned_streams() is False
del s
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]
