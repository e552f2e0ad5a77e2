"""The class votes (issue 40, Predict then push): while a lesson's step is held at its start, every watching page
shows the question's choices as a button group labelled *Predict* (A, B, C, D: the choices listed above it); a
page votes once per question (a second press changes its vote); the page that drives sees the tally come in
("12 votes: A 7, B 5") and, once the step has run, *Reveal* shows every page the tally beside the answer the
step's run decided (lessons.live.Course: lesson run's run of the step); the step's recording segments hold the
question, the tally and the answer (commands.Note: each arm's /events). The instructor may also ask an ad-hoc
question with the arms as choices (ASK: "Which arm ends closest to the path?"), decided by the lab's state when
it is revealed.

    Poll       one question: its choices and each page's vote (pure)
    Ballots    the open poll, which vote buttons belong to which page and question, each page's last counted
               press: `refusal` is the gate's check of a vote (gate.Gate.ballot: only the listed letters, for the
               open question only, one press per VOTE_INTERVAL, at most MAX_VOTERS pages), `cast` counts it
    ClassVote  the pages' side, driven by the scene thread (`show`, about 5 Hz): each page's Predict or tally,
               the shared reveal, and a watching page's controls hidden (watching.hide_controls). Callbacks only
               cast a vote or note a press; every page element is made, changed and removed in `show`.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..live import commands as cmd
from ._viser_compat import handle_uuid
from .watching import hide_controls

LETTERS = "ABCDEFGH"  # a choice's button: A-D for a lesson's step, up to one per arm (8) for an ad-hoc question
VOTE_INTERVAL = 0.5  # [s] one counted press per page at most this often (a faster one is refused)
MAX_VOTERS = 1000  # pages one question counts at most
END = 1e6  # the order of the panel's end
SAID_FOR = 6.0  # [s] a line under the tally (why Reveal waits) stays
ASK = {  # an ad-hoc question's button -> (its question, how the lab's state at the reveal decides it)
    "closest to the path": ("Which arm ends closest to the path?", "closest"),
    "best over the cycle": ("Which arm tracked best over the last whole cycle?", "cycle"),
}


class Poll:
    """One question (`key`: what it belongs to, e.g. a lesson's step and its entry) with its choices, and each
    voter's (page's) vote, a letter."""

    def __init__(self, key: tuple, question: str, labels, title: str = ""):
        labels = tuple(str(x) for x in labels)
        if not 2 <= len(labels) <= len(LETTERS):
            raise ValueError(f"a question has 2 to {len(LETTERS)} choices, not {len(labels)}")
        self.key, self.question, self.labels, self.title = key, str(question), labels, title
        self.letters = tuple(LETTERS[:len(labels)])
        self.votes: dict[int, str] = {}
        self.open = True

    def refusal(self, voter: int, letter) -> str | None:
        """Why `letter` from `voter` is not a vote of this poll (None: it is)."""
        if not self.open:
            return "Predict: the votes on this question closed when the step ran"
        if not isinstance(letter, str) or letter not in self.letters:
            return f"Predict = {str(letter)[:40]!r}: not one of {', '.join(self.letters)}"
        if voter not in self.votes and len(self.votes) >= MAX_VOTERS:
            return f"Predict: this question has its {MAX_VOTERS} votes"
        return None

    def cast(self, voter: int, letter) -> str | None:
        """Count `voter`'s vote (a second replaces the first); the refusal, if refused."""
        reason = self.refusal(voter, letter)
        if reason is None:
            self.votes[voter] = letter
        return reason

    def counts(self) -> dict[str, int]:
        out = dict.fromkeys(self.letters, 0)
        for letter in self.votes.values():
            out[letter] += 1
        return out

    def tally(self) -> str:
        """"12 votes: A 7, B 5, C 0"."""
        n = len(self.votes)
        return f"{n} vote{'' if n == 1 else 's'}: " + ", ".join(f"{k} {v}" for k, v in self.counts().items())

    def choices_text(self, sep: str = " · ") -> str:
        return sep.join(f"{k}: {label}" for k, label in zip(self.letters, self.labels))

    def describe(self) -> str:
        """The question and its choices, on one line (for the recording)."""
        return f"{self.title}{': ' if self.title else ''}{self.question} | {self.choices_text('; ')}"


class Ballots:
    """The open poll and the vote buttons (uuid -> (voter, poll key)); thread-safe (viser's callbacks, the gate
    and the scene thread call it)."""

    def __init__(self, clock=time.monotonic) -> None:
        self.poll: Poll | None = None
        self.clock = clock
        self.buttons: dict[str, tuple[int, tuple]] = {}
        self._last: dict[int, float] = {}  # voter -> its last counted press
        self.counted = 0  # presses the gate let through (the rest were refused)
        self._lock = threading.Lock()

    def open(self, poll: Poll) -> Poll:
        with self._lock:
            if self.poll is not None:
                self.poll.open = False
            self.poll = poll
            return poll

    def button(self, uuid: str, voter: int, key: tuple) -> None:
        with self._lock:
            self.buttons[uuid] = (voter, key)

    def forget(self, voter: int) -> None:
        """A page left: its buttons go (its vote stays counted)."""
        with self._lock:
            self.buttons = {u: b for u, b in self.buttons.items() if b[0] != voter}
            self._last.pop(voter, None)

    def refusal(self, voter: int, uuid: str, letter) -> str | None:
        """The gate's check of a press of vote button `uuid` (None: it is a vote of the open question, and counts
        against the page's VOTE_INTERVAL)."""
        with self._lock:
            owner, key = self.buttons.get(uuid, (None, None))
            poll = self.poll
            if owner != voter:
                return "Predict: not a vote button of this page"
            if poll is None or key != poll.key:
                return "Predict: a vote for another question (an earlier step's); the question open now is another"
            reason = poll.refusal(voter, letter)
            if reason is not None:
                return reason
            now = self.clock()
            if now - self._last.get(voter, -1e9) < VOTE_INTERVAL:
                return f"Predict: one vote per {VOTE_INTERVAL:g} s; this press was not counted"
            self._last[voter] = now
            self.counted += 1
            return None

    def cast(self, voter: int, uuid: str, letter) -> str | None:
        """Count a press the gate allowed (its question may have closed meanwhile: refused then)."""
        with self._lock:
            poll = self.poll
            if poll is None or self.buttons.get(uuid, (None, None)) != (voter, poll.key):
                return "Predict: the question changed"
            return poll.cast(voter, letter)


@dataclass
class Page:
    """One browser's own part of the vote (client-scoped)."""

    drives: bool = False  # sees the tally, Reveal and the ad-hoc questions
    votes: bool = False  # sees Predict
    hidden: Any = None  # the style that hides the controls on a watching page
    key: tuple | None = None  # the poll its Predict is for
    parts: list = field(default_factory=list)  # its Predict: the choices' markdown and the button group
    mine: Any = None  # its choices' markdown (its vote said in it)
    folder: Any = None  # a driving page's "Class vote" folder
    tally: Any = None  # ... its tally line


class ClassVote:
    """The vote on the server's pages. `gate`: who drives (and whose own buttons are whose); `order`: where on the
    panel the vote goes (the lesson card's order: just under it); `controls`: the uuids of the lab's labelled
    controls (their folders are hidden on a watching page)."""

    def __init__(self, server, gate, lab, order: float, controls=()):
        self.server, self.gate, self.lab, self.order = server, gate, lab, order
        self.ballots = Ballots()
        gate.ballot = self.ballots.refusal
        self.controls = tuple(controls)
        self.pages: dict[int, Page] = {}
        self.reveal = server.gui.add_markdown("", order=order + 0.1)  # every page: the tally beside the answer
        self._asked: str | None = None  # an ad-hoc question asked (its ASK button), not yet opened
        self._reveal_asked = False
        self._revealed: tuple | None = None  # the key of the poll revealed last
        self._step_seen: tuple | None = None  # the key of the step whose vote opened last
        self._said: tuple[str, float] = ("", 0.0)  # a line for the tally, and until when
        self._asks = 0

    # -- the scene thread ---------------------------------------------------------------------------------------
    def show(self, snap) -> None:
        """Open, close and reveal as the lab's lesson step says; each page's part as its role says."""
        course = snap.status.course
        if self._asked is not None:
            question = ASK[self._asked][0]
            labels = [f"arm {i + 1} ({s.status.label})" for i, s in enumerate(snap.arms)]
            self._asks += 1
            self._open(Poll(("ask", self._asks, self._asked), question, labels, "ad-hoc question"))
            self._asked = None
        key = None if course is None or not course.choices else ("step", course.lesson, course.step, course.entry)
        if key is not None and course.state == "waiting" and key != self._step_seen:  # a step entered: its vote
            self._step_seen = key
            self._open(Poll(key, course.question, course.choices,
                            f"{course.lesson} step {course.step} of {course.steps}"))
        poll = self.ballots.poll
        if poll is not None and poll.open and poll.key == key and course.state != "waiting":
            poll.open = False  # the step runs: its votes close, and its recording says what they were
            self.lab.post(cmd.Note(f"vote closed: {poll.describe()} | {poll.tally()}"))
        if self._reveal_asked:
            self._try_reveal(snap)
        self._pages(course is not None)

    def _open(self, poll: Poll) -> None:
        self.ballots.open(poll)
        self.reveal.content = ""
        self._reveal_asked = False

    def _try_reveal(self, snap) -> None:
        """Reveal the open (or just closed) question's tally beside its answer, on every page, and note both in
        the recording; a step's only once it has run and its answer is measured (until then: said on the tally
        line, and the reveal waits)."""
        poll, course = self.ballots.poll, snap.status.course
        if poll is None:
            self._reveal_asked = False
            return
        if poll.key[0] == "ask":
            answer = self._measured(poll, snap)
        else:
            if course is None or poll.key != ("step", course.lesson, course.step, course.entry):
                self._reveal_asked = False
                return
            if course.state != "ran":
                self._say("Reveal: after the step has run (press Run the step)")
                self._reveal_asked = False
                return
            if course.answer is None:
                self._say("Reveal: measuring the answer (lesson run's run of this step) ...")
                return
            answer = course.answer
        poll.open = False
        self._reveal_asked, self._revealed = False, poll.key
        self.reveal.content = (f"**Predicted** ({poll.question}): {poll.tally()}  \n"
                               f"{poll.choices_text()}  \n**Measured:** {answer}")
        self.lab.post(cmd.Note(f"vote revealed: {poll.describe()} | {poll.tally()} | measured answer: {answer}"))

    @staticmethod
    def _measured(poll: Poll, snap) -> str:
        """An ad-hoc question's answer from the lab's state now: the arm closest to its target, or the
        leaderboard's best over the last whole cycle."""
        how = poll.key[2]
        arms = snap.arms[:len(poll.labels)]
        if ASK[how][1] == "closest":
            d = [1000 * float(np.linalg.norm(s.target - s.hand)) for s in arms]
            why = ", ".join(f"{k} {v:.2f} mm" for k, v in zip(poll.letters, d))
            i = int(np.argmin(d))
            return f"{poll.letters[i]}: {poll.labels[i]} (hand to target now: {why})"
        rms = [s.status.cycle_rms for s in arms]
        if any(r is None for r in rms):
            return "not decided: no whole task cycle yet"
        i = int(np.argmin(rms))
        why = ", ".join(f"{k} {1000 * r:.2f} mm" for k, r in zip(poll.letters, rms))
        return f"{poll.letters[i]}: {poll.labels[i]} (RMS over the last cycle: {why})"

    def _say(self, text: str) -> None:
        """A line under the driving pages' tally for SAID_FOR s."""
        self._said = (text, time.monotonic() + SAID_FOR)

    def _tally_text(self) -> str:
        poll = self.ballots.poll
        if poll is None:
            return "**Class vote:** no question open"
        state = "open" if poll.open else "closed"
        said, until = self._said
        return (f"**Class vote** ({state}; {poll.title or 'question'}): **{poll.tally()}**  \n"
                f"{poll.choices_text()}"
                + (f"  \n*{said}*" if said and time.monotonic() < until else ""))

    def _pages(self, lesson: bool = False) -> None:
        clients = self.server.get_clients()
        for gone in set(self.pages) - set(clients):
            self.pages.pop(gone)
            self.ballots.forget(gone)
        poll = self.ballots.poll
        for client_id, client in clients.items():
            page = self.pages.setdefault(client_id, Page())
            token = self.gate.token is not None
            drives, votes = self.gate.may_drive(client_id), not (token and client_id in self.gate.drivers)
            self._role(client, page, drives, token and not drives, lesson)
            want = poll.key if (votes and poll is not None and poll.open) else None
            if page.key != want or page.votes != votes:
                self._predict(client, page, poll if want is not None else None)
                page.votes = votes
            elif page.mine is not None and poll is not None:
                _set(page.mine, self._choices(poll, client_id))
            if page.tally is not None:
                _set(page.tally, self._tally_text())

    def _role(self, client, page: Page, drives: bool, watches: bool, lesson: bool) -> None:
        """A watching page's controls hidden; a driving page's tally, Reveal and ad-hoc questions (unfolded while
        a lesson is taught, under the lesson's card; otherwise folded at the panel's end, below the demo's controls,
        which stay on a 1366x768 screen)."""
        gui = client.gui
        if watches and page.hidden is None:
            page.hidden = gui.add_html(hide_controls(self.controls))
        elif not watches and page.hidden is not None:
            page.hidden.remove()
            page.hidden = None
        if drives and page.folder is None:
            page.folder = gui.add_folder("Class vote", order=self.order + 0.4 if lesson else END,
                                         expand_by_default=lesson)
            with page.folder:
                page.tally = gui.add_markdown(self._tally_text())
                reveal = gui.add_button("Reveal the vote and the answer")
                ask = gui.add_button_group("Ask the class", tuple(ASK))
            own = self.gate.own.setdefault(client.client_id, {})
            own[handle_uuid(reveal)], own[handle_uuid(ask)] = "button", tuple(ASK)
            reveal.on_click(lambda event: self._press(event, "reveal"))
            ask.on_click(lambda event: self._press(event, event.target.value))
        elif not drives and page.folder is not None:
            page.folder.remove()
            page.folder = page.tally = None
        page.drives = drives

    def _press(self, event, what: str) -> None:
        """A driving page's Reveal or ad-hoc question (acted on in `show`)."""
        if event.client_id is None or not self.gate.may_drive(event.client_id):
            return
        if what == "reveal":
            self._reveal_asked = True
        elif what in ASK:
            self._asked = what

    def _predict(self, client, page: Page, poll: Poll | None) -> None:
        """The page's Predict for `poll` (None: none), in place of the one it had."""
        for part in page.parts:
            part.remove()
        page.parts, page.mine, page.key = [], None, None
        if poll is None:
            return
        gui, voter = client.gui, client.client_id
        page.mine = gui.add_markdown(self._choices(poll, voter), order=self.order + 0.2)
        group = gui.add_button_group("Predict", poll.letters, order=self.order + 0.3)
        uuid = handle_uuid(group)
        self.ballots.button(uuid, voter, poll.key)
        self.gate.own.setdefault(voter, {})[uuid] = "vote"
        group.on_click(lambda event: self.ballots.cast(voter, uuid, event.target.value))
        page.parts, page.key = [page.mine, group], poll.key

    def _choices(self, poll: Poll, voter: int) -> str:
        mine = poll.votes.get(voter)
        said = f"Your vote: **{mine}** (press another to change it)" if mine else "Press your prediction:"
        return (f"**Predict** ({poll.title or 'question'}): {poll.question}  \n"
                f"{poll.choices_text()}  \n{said}")


def _set(markdown, content: str) -> None:
    """A markdown's content, sent only where it changed."""
    if markdown.content != content:
        markdown.content = content
