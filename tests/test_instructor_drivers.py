"""The instructor's token and who drives (issue 42, items 1 and 9): token guesses are checked once a second per
address whatever its connections, one browser drives at a time (the newer takes over, the older is told and
watches). That the token field shows no typed character while the server gets it is checked in Chromium by
tests/test_threats.py (the instructor's page, one browser for both)."""

import pytest

from opspace_lab.server import serve, shutdown
from opspace_lab.server.gate import TOKEN_INTERVAL, Gate
from opspace_lab.server.instructor import DRIVES, TAKEN_OVER
from tests.conftest import wait_for
from tests.support import Client, free_port

TOKEN = "lecture-7-token"


def _gate(addresses: dict[int, str | None], clock: list[float]) -> Gate:
    return Gate({}, set(), lambda text: None, TOKEN, clock=lambda: clock[0], address_of=addresses.get)


def test_token_guesses_are_checked_once_a_second_per_address_whatever_its_connections():
    """Two connections of one address share one interval (the second's guess, even the right token, is refused
    unchecked), a reconnect from there gets no fresh one, another address has its own, a client already gone is
    refused unchecked; the wrong guesses are counted by address."""
    clock = [0.0]
    gate = _gate({1: "10.0.0.5", 2: "10.0.0.5", 3: "10.0.0.9", 4: "10.0.0.5"}, clock)
    assert gate.present_token(1, "guess") == "wrong"
    assert gate.present_token(2, TOKEN) == "too soon"  # another tab of the same laptop
    gate.forget(1)
    gate.forget(2)
    assert gate.present_token(4, TOKEN) == "too soon"  # a reconnect
    assert gate.present_token(3, "guess") == "wrong"  # another address
    assert gate.present_token(5, TOKEN) == "gone" and not gate.may_drive(5)  # no address: not checked
    clock[0] += TOKEN_INTERVAL
    assert gate.present_token(4, TOKEN) == "accepted" and gate.may_drive(4)
    wrong = {who: n for (who, what), n in gate.tally.counts.items() if what.startswith("wrong")}
    assert wrong == {"address 10.0.0.5": 1, "address 10.0.0.9": 1}
    assert gate.tally.total("instructor-token attempts refused unchecked (too soon)") == 2


def test_without_address_of_each_connection_has_its_own_interval():
    """The default (address_of None): as before, one check per TOKEN_INTERVAL per connection."""
    clock = [0.0]
    gate = Gate({}, set(), lambda text: None, TOKEN, clock=lambda: clock[0])
    assert gate.present_token(1, "guess") == "wrong"
    assert gate.present_token(2, TOKEN) == "accepted"
    assert gate.present_token(1, TOKEN) == "too soon"


def test_one_client_drives_at_a_time_the_newer_takes_over():
    """The token presented by a second client makes it the driver and the first a watcher again."""
    clock = [0.0]
    gate = _gate({1: "10.0.0.5", 2: "10.0.0.9"}, clock)
    assert gate.present_token(1, TOKEN) == "accepted" and gate.may_drive(1)
    assert gate.present_token(2, TOKEN) == "accepted"
    assert gate.drivers == {2} and gate.may_drive(2) and not gate.may_drive(1)


@pytest.fixture
def lab_with_token():
    app, lab, server = serve("127.0.0.1", free_port(), recordings=None, block=False, token=TOKEN)
    yield app, lab, server
    shutdown(app, lab, server)


def _press(client, app, cid, value: str) -> None:
    field, button, _ = app.instructor.fields[cid]
    client.gui(field, value)
    client.gui(button, True)


def test_a_second_browser_with_the_token_takes_over_and_the_first_is_told_and_watches(lab_with_token):
    """Two pages of one address: the second's Drive within a second of the first's is refused unchecked (one
    interval per address); after it, the second drives, and the first's top line says another browser drives, its
    token folder is shown again, its Students connect is gone, the drag it held is let go, and its gain change is
    refused while the second's is applied."""
    app, lab, server = lab_with_token
    app.instructor.watch_urls = ("http://192.0.2.1:8080",)  # as if bound beyond loopback: Students connect
    first = Client(server.get_port(), keep=True)
    assert wait_for(lambda: len(app.instructor.fields) == 1)
    a = next(iter(app.instructor.fields))
    second = Client(server.get_port(), keep=True)
    assert wait_for(lambda: len(app.instructor.fields) == 2)
    b = next(c for c in app.instructor.fields if c != a)
    _press(first, app, a, TOKEN)
    assert wait_for(lambda: app.gate.drivers == {a} and app.instructor.fields[a][2].content == DRIVES)
    assert a in app.instructor._connect
    sim = lab.arm.runner.sim
    grab = sim.data.xpos[sim.model.body("R_EB").id].copy()
    first.drag("start", "/arms/R_EB", grab, grab + 0.05, instance=0)
    assert wait_for(lambda: lab.arm.drag_owner == a)
    _press(second, app, b, TOKEN)
    assert wait_for(lambda: "One try per" in app.instructor.fields[b][2].content)  # the same address, too soon
    assert app.gate.drivers == {a}
    assert wait_for(lambda: app.gate.clock() - app.gate._last_try[a] >= TOKEN_INTERVAL)
    _press(second, app, b, TOKEN)
    assert wait_for(lambda: app.gate.drivers == {b} and app.instructor.fields[b][2].content == DRIVES)
    field, button, note = app.instructor.fields[a]
    assert wait_for(lambda: note.content == TAKEN_OVER)
    assert field.visible and button.visible and app.instructor.folders[a].visible
    assert a not in app.instructor._connect and b in app.instructor._connect
    assert wait_for(lambda: lab.arm.drag_owner is None)  # the first page's drag let go
    first.gui(app.gains["Kp"], 61.0)
    assert wait_for(lambda: "Refused" in note.content)
    second.gui(app.gains["Kp"], 71.0)
    assert wait_for(lambda: lab.arm.runner.gains.Kp[0] == 71.0)
    assert TAKEN_OVER.startswith("**Another browser now drives the lab; this one watches.**")
    first.close()
    second.close()
