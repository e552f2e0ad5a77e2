"""Each browser's own part of the panel (client-scoped: no other page sees it): with an instructor token, a
one-line "You are watching" at the top of the panel, where a refusal of what this page tried is said too (and
over its view), and a folded *Instructor: drive the lab* folder under the demo's controls with the token field and
*Drive* button, checked by the gate when the button is pressed (the field shows discs for what is typed, and is
emptied at once, so the typed token never shows on a projected page): the plots and the demo's controls stay on one
1366x768 screen on a watcher's page as on the instructor's. One page drives at a time: a page that presents the
token takes over, and the page that drove before is told so in its top line, its token folder shown again. On a
page that drives, bound beyond loopback, *Students connect*: the watchers' URLs and the first one's QR code. And the
one way client-influenced text goes into markdown: `literal` (a code span, shown as typed, never a link, image or
HTML)."""

from __future__ import annotations

import re
import threading
from typing import Any

from ..live import commands as cmd
from ._viser_compat import handle_uuid
from .gate import TOKEN_INTERVAL, WATCHES, Gate
from .panel import WATCHING
from .reach import qr_image

FOLDER = "Instructor: drive the lab"  # the folded folder of a watching page's token field and Drive button
DRIVES = "**This browser drives the lab.**"
TAKEN_OVER = ("**Another browser now drives the lab; this one watches.** To drive again, enter the token under "
              f"*{FOLDER}*.")


def masked(uuid: str) -> str:
    """HTML whose style shows the text field of viser's control `uuid` as discs (Chromium, Safari; elsewhere as
    nothing): what is typed is never readable on the page. viser 1.1.1 names an input only by its label's `for`
    (its row: a flex box whose first child holds p > label), so the rule picks the input of the one row whose
    label is that control's (tests/test_instructor_drivers.py checks it in Chromium)."""
    row = f'div:has(> div > p > label[for="{uuid}"]) input'
    return (f"<style>{row} {{ -webkit-text-security: disc; }} "
            f"@supports not (-webkit-text-security: disc) {{ {row} {{ color: transparent; }} }}</style>")


def literal(text: str) -> str:
    """Markdown that shows `text` as it is: a code span (no emphasis, link, image, HTML or autolink inside one),
    fenced with more backticks than any run in it, on one line."""
    text = " ".join(str(text).split())
    fence = "`" * (max((len(r) for r in re.findall(r"`+", text)), default=0) + 1)
    return f"{fence} {text} {fence}"


def escape_markdown(text: str) -> str:
    """Markdown that shows `text` with its punctuation literal (no emphasis, link, image or HTML is made of it),
    and no bare URL or address the page's GFM would turn into a link (a zero-width space breaks "://", "www."
    and "@")."""
    text = re.sub(r"(?i)(?<=www)(?=\.)|(?=://)|(?=@)", "\u200b", str(text))
    return re.sub(r"([\\`*_{}\[\]()#+\-.!|<>~&:=\"'])", r"\\\1", text)


class Refusal:
    """What a watcher's page shows of one refusal: its top line says it until `remove()` (the panel's notice
    lifetime, or the next refusal) sets it back to "You are watching"; the note over its view closes on the page's
    own clock after as long, from when the page shows it (a busy page may show it seconds late)."""

    def __init__(self, note, content: str):
        self.note, self.content = note, content

    def remove(self) -> None:
        if self.note.content == self.content:  # not a later refusal's, nor "This browser drives the lab."
            self.note.content = WATCHING


class Instructor:
    """gate: who drives; watch_urls: the URLs a class opens (empty: bound to loopback, nothing to show); pointer:
    the page's drags (pointer.Pointer: a page that no longer drives lets go of its drag)."""

    def __init__(self, gate: Gate, watch_urls=(), pointer=None):
        self.gate, self.watch_urls, self.pointer = gate, tuple(watch_urls), pointer
        self.fields: dict[int, tuple] = {}  # client id -> (token field, Drive button, its note)
        self.folders: dict[int, Any] = {}  # client id -> its folded FOLDER
        self._toasts: dict[int, Any] = {}  # client id -> its latest refusal's note over the view
        self._connect: dict[int, Any] = {}  # client id -> its Students connect folder (a page that drives)
        self._lock = threading.Lock()  # one Drive press at a time (viser's callbacks run in a thread pool)

    def joined(self, client, token_order: float | None = None) -> None:
        """A page joined: with a token, its one line at the top (order -3, above the status) and its folded token
        folder at `token_order` (the app's: under the demo's controls)."""
        if self.gate.token is None:
            self._connect_panel(client)
            return
        gui = client.gui
        note = gui.add_markdown(WATCHING, order=-3.0)
        folder = gui.add_folder(FOLDER, order=token_order, expand_by_default=False)
        with folder:
            field = gui.add_text("Instructor token", "", hint="type the token, then press Drive")
            button = gui.add_button("Drive (instructor)")
            gui.add_html(masked(handle_uuid(field)))  # discs for what is typed (a style, nothing shown)
        self.fields[client.client_id] = (field, button, note)
        self.folders[client.client_id] = folder
        own = self.gate.own.setdefault(client.client_id, {})  # beside the page's vote buttons (server.vote)
        own.update({handle_uuid(field): "text", handle_uuid(button): "button"})

        @button.on_click
        def _(event) -> None:
            self._drive(client, field.value)

    def _drive(self, client, typed) -> None:
        """A Drive press with `typed` in the field: the gate's answer on this page; taken, it drives and the page
        that drove before watches again (_watch_again)."""
        if client.client_id not in self.fields:  # the page left meanwhile
            return
        field, button, note = self.fields[client.client_id]
        with self._lock:
            before = set(self.gate.drivers)
            result = self.gate.present_token(client.client_id, typed)
            field.value = ""  # the typed token leaves the page, whatever the result
            if result == "accepted":
                field.visible = button.visible = self.folders[client.client_id].visible = False
                note.content = DRIVES
                if client.client_id not in self._connect:
                    self._connect_panel(client)
                for other in before - {client.client_id}:
                    self._watch_again(other)
            elif result == "wrong":
                note.content = "Wrong token: this browser still watches."
            elif result == "too soon":
                note.content = f"One try per {TOKEN_INTERVAL:g} s: wait a moment and press Drive again."

    def _watch_again(self, client_id: int) -> None:
        """The page that drove before watches: told so in its top line, its token folder shown again, its
        Students connect gone, and a drag it holds let go."""
        if self.pointer is not None and client_id in self.pointer.drags:
            self.pointer.forget(client_id)
            self.pointer.lab.post(cmd.DragEnd(client_id, "another browser drives"))
        connect = self._connect.pop(client_id, None)
        if connect is not None:
            connect.remove()
        if client_id in self.fields:
            field, button, note = self.fields[client_id]
            field.visible = button.visible = self.folders[client_id].visible = True
            note.content = TAKEN_OVER

    def left(self, client_id: int) -> None:
        self.fields.pop(client_id, None)
        self.folders.pop(client_id, None)
        self._toasts.pop(client_id, None)
        self._connect.pop(client_id, None)
        self.gate.forget(client_id)

    def refused(self, client_id: int, client, text: str, lifetime: float) -> Refusal:
        """A refusal of what a watching page tried, on that page only: its top line says what was refused (two
        lines at 1366x768 for a short control label; as typed, never markdown), and a note over its view, wherever
        the panel is scrolled, closing `lifetime` s after the page shows it."""
        note = self.fields[client_id][2]
        what = text.replace(WATCHES, "only the instructor drives")  # the line already says this page watches
        note.content = f"**You are watching. Refused:** {escape_markdown(what)}"
        old = self._toasts.pop(client_id, None)
        if old is not None:
            old.remove()
        if client is not None:
            self._toasts[client_id] = client.add_notification("Refused: you are watching", text, color="red",
                                                              auto_close_seconds=lifetime)
        return Refusal(note, note.content)

    def _connect_panel(self, client) -> None:
        """The watchers' URLs and the first one's QR code, on this page only."""
        if not self.watch_urls:
            return
        with client.gui.add_folder("Students connect", expand_by_default=True) as folder:
            self._connect[client.client_id] = folder
            client.gui.add_markdown("Watch on any device of this network:  \n"
                                    + "  \n".join(literal(u) for u in self.watch_urls))
            client.gui.add_image(qr_image(self.watch_urls[0]), label=self.watch_urls[0], format="png")
