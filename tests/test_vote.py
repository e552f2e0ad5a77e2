"""The class votes (issue 40, items 2 and 3): the tally (server.vote.Poll, Ballots) as pure functions, and on a
served lesson with websocket clients: a step is held at t = 0 while the class votes, each watcher votes once (a
second press changes its vote), the driver sees the tally, Run starts the step and closes the vote, the step holds
at its end, Reveal shows every page the tally beside the measured answer, and the step's recording holds the
question, the tally and the answer; an ad-hoc question with the arms as choices is asked and revealed; Again sets
the step up anew and holds it (a new vote)."""

import pytest

from opspace_lab.lessons import LESSONS, get_lesson
from opspace_lab.lessons.live import syllabus
from opspace_lab.live import commands
from opspace_lab.record.reader import read_recording
from opspace_lab.server import serve, shutdown
from opspace_lab.server._viser_compat import handle_uuid
from opspace_lab.server.vote import VOTE_INTERVAL, Ballots, Poll
from opspace_lab.server.watching import hide_controls
from tests.conftest import wait_for
from tests.support import Client, Clock, free_port, instructor

TOKEN = "lecture-7-token"


def test_a_poll_counts_one_vote_per_voter_and_a_second_press_changes_it():
    poll = Poll(("step", "x", 1, 1), "Which is faster, 2 or 4?", ("2", "4", "about the same"))
    assert poll.letters == ("A", "B", "C")
    for voter, letter in [(1, "A"), (2, "B"), (3, "B"), (1, "B")]:  # voter 1 changes its mind
        assert poll.cast(voter, letter) is None
    assert poll.counts() == {"A": 0, "B": 3, "C": 0} and poll.tally() == "3 votes: A 0, B 3, C 0"
    assert "not one of A, B, C" in poll.cast(4, "D") and "not one of" in poll.cast(4, 1)
    assert "not one of" in poll.cast(4, "a" * 10_000) and len(poll.votes) == 3
    poll.open = False
    assert "closed" in poll.cast(4, "A") and poll.tally() == "3 votes: A 0, B 3, C 0"
    assert Poll(("k",), "q", ("x", "y")).tally() == "0 votes: A 0, B 0"
    with pytest.raises(ValueError, match="2 to 8 choices"):
        Poll(("k",), "q", ("only one",))


def test_ballots_take_a_vote_only_for_the_open_question_from_its_own_button_at_a_bounded_rate():
    clock = Clock()
    ballots = Ballots(clock)
    first = ballots.open(Poll(("step", "x", 1, 1), "q1", ("a", "b")))
    ballots.button("u1", 7, first.key)
    ballots.button("u2", 8, first.key)
    assert ballots.refusal(7, "u1", "A") is None and ballots.cast(7, "u1", "A") is None
    assert "one vote per" in ballots.refusal(7, "u1", "B")  # at once again: the page's interval
    clock.t += VOTE_INTERVAL
    assert ballots.refusal(7, "u1", "B") is None and ballots.cast(7, "u1", "B") is None
    assert "not a vote button of this page" in ballots.refusal(7, "u2", "A")  # page 8's button
    assert "not a vote button" in ballots.refusal(7, "no-such-uuid", "A")
    second = ballots.open(Poll(("step", "x", 2, 2), "q2", ("a", "b", "c")))
    ballots.button("u3", 7, second.key)
    clock.t += VOTE_INTERVAL
    assert "another question" in ballots.refusal(7, "u1", "A")  # step 1's button, step 2 open
    assert ballots.refusal(7, "u3", "C") is None and ballots.cast(7, "u3", "C") is None
    assert first.votes == {7: "B"} and not first.open and second.votes == {7: "C"}


def test_the_style_hides_each_folder_of_the_given_controls_only():
    css = hide_controls(["u-1", "u-2"])
    assert css.startswith("<style>") and css.count('label[for="u-1"]') == 2 and "display: none" in css
    assert hide_controls([]) == ""


def _predict_uuid(client, app, cid):
    """The uuid of the Predict group the server sent this client (its own, client-scoped)."""
    page = app.votes.pages.get(cid)
    return None if page is None or len(page.parts) < 2 else handle_uuid(page.parts[1])


def _press(client, uuid, letter):
    client.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": letter}})


def test_a_served_lesson_step_waits_for_the_class_votes_runs_reveals_and_records(tmp_path):
    lesson = get_lesson("coupled_gains")  # 3 s steps of two arms
    step = lesson.steps[0]
    app, lab, server = serve("127.0.0.1", free_port(), recordings=tmp_path, block=False, token=TOKEN,
                             syllabus=syllabus(LESSONS, measure=True), lesson=lesson.name)
    try:
        port = server.get_port()
        teacher, tid = instructor(app, port, TOKEN)
        field, button, _ = app.instructor.fields[tid]
        watchers = [Client(port, address=f"127.0.0.{k}") for k in (2, 3, 4)]
        assert wait_for(lambda: len(app.instructor.fields) == 4)
        wids = [c for c in app.instructor.fields if c != tid]
        assert wait_for(lambda: all(_predict_uuid(None, app, c) for c in wids))
        assert lab.t == 0.0 and lab.paused and lab.snapshot().status.course.state == "waiting"
        assert app.votes.pages[tid].parts == [] and app.votes.pages[tid].tally is not None  # the driver: tally
        assert all(app.votes.pages[c].hidden is not None for c in wids) and app.votes.pages[tid].hidden is None
        for client, cid, letter in zip(watchers, sorted(wids), "ABB"):
            _press(client, _predict_uuid(client, app, cid), letter)
        assert wait_for(lambda: "3 votes: A 1, B 2, C 0" in app.votes.pages[tid].tally.content)
        first = sorted(wids)[0]
        assert wait_for(lambda: app.gate.clock() - app.votes.ballots._last[first] > VOTE_INTERVAL)
        _press(watchers[0], _predict_uuid(None, app, first), "B")  # changes its vote, adds none
        assert wait_for(lambda: "3 votes: A 0, B 3, C 0" in app.votes.pages[tid].tally.content)
        assert lab.t == 0.0  # still held: nothing ran while the class voted
        teacher.gui(app.course_run, True)  # Run the step
        assert wait_for(lambda: lab.snapshot().status.course.state == "ran", timeout=120)
        assert wait_for(lambda: all(app.votes.pages[c].parts == [] for c in wids))  # the votes closed
        assert lab.paused and step.duration <= lab.t < step.duration + 0.2  # held at its end
        reveal = next(h for h in app.gate.own[tid] if app.gate.own[tid][h] == "button"
                      and h not in (handle_uuid(field), handle_uuid(button)))
        teacher.send({"type": "GuiUpdateMessage", "uuid": reveal, "updates": {"value": True}})
        assert wait_for(lambda: "Measured:" in app.votes.reveal.content, timeout=120)
        shown = app.votes.reveal.content
        assert "3 votes: A 0, B 3, C 0" in shown and "B: 4" in shown  # the run decides B: 4 (lesson run says so)
        ask = next(u for u, kind in app.gate.own[tid].items() if isinstance(kind, tuple))  # Ask the class
        teacher.send({"type": "GuiUpdateMessage", "uuid": ask, "updates": {"value": "closest to the path"}})
        assert wait_for(lambda: app.votes.ballots.poll.key[0] == "ask" and all(
            app.votes.pages[c].key == app.votes.ballots.poll.key for c in wids))
        poll = app.votes.ballots.poll
        assert poll.labels == ("arm 1 (2 velocity)", "arm 2 (4 simplified accel m)") and app.votes.reveal.content == ""
        assert wait_for(lambda: app.gate.clock() - app.votes.ballots._last[first] > VOTE_INTERVAL)
        _press(watchers[0], _predict_uuid(None, app, first), "B")
        assert wait_for(lambda: poll.votes == {first: "B"})
        teacher.send({"type": "GuiUpdateMessage", "uuid": reveal, "updates": {"value": True}})
        assert wait_for(lambda: "hand to target now" in app.votes.reveal.content)
        assert "1 vote: A 0, B 1" in app.votes.reveal.content
        segment = lab.arms[0].recording.path
        teacher.gui(app.course_steps, "Again")  # set up anew and held: a new vote
        assert wait_for(lambda: lab.snapshot().status.course.entry == 2 and lab.t == 0.0 and lab.paused)
        assert wait_for(lambda: all(_predict_uuid(None, app, c) for c in wids))
        assert app.votes.reveal.content == ""
        for c in watchers + [teacher]:
            c.close()
    finally:
        shutdown(app, lab, server)
    events = [text for _, _, text in read_recording(segment).events]
    closed = [e for e in events if e.startswith("vote closed:")]
    revealed = [e for e in events if e.startswith("vote revealed:")]
    assert len(closed) == 1 and step.question in closed[0] and "3 votes: A 0, B 3, C 0" in closed[0]
    assert "A: 2; B: 4; C: about the same" in revealed[0]
    assert "measured answer: B: 4" in revealed[0] and "3 votes: A 0, B 3, C 0" in revealed[0]
    assert len(revealed) == 2 and "Which arm ends closest to the path?" in revealed[1]  # the ad-hoc question


def test_a_run_step_press_outside_a_lesson_or_after_the_step_ran_is_refused_with_what_to_do():
    import opspace_lab as osl
    from opspace_lab.live.lab import Lab

    lab = Lab(osl.load_robot(), (5,), recordings=None, clock=Clock(), syllabus=syllabus(LESSONS))
    lab.post(commands.RunStep())
    lab.tick(0)
    assert "no lesson is taught" in lab.messages[-1]
    lab.clock.t += 1.0
    lab.post(commands.StartLesson("coupled_gains"))
    lab.tick(0)
    assert lab.paused and lab.course.state() == "waiting"
    lab.post(commands.RunStep())
    lab.tick(0)
    assert not lab.paused and lab.course.state() == "running"
    while lab.t < 3.0:
        lab.tick(54)
    lab.tick(0)  # the hold at its end fires at the start of the tick after its duration
    assert lab.paused and lab.course.state() == "ran"
    lab.post(commands.RunStep())
    lab.tick(0)
    assert "press Again" in lab.messages[-1]
    lab.stop()
