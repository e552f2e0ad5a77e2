"""Each browser's own part of the panel (client-scoped: no other page sees it): with an instructor token, its
*Instructor token* field and *Drive* button, checked by the gate when the button is pressed (the field is
emptied at once, so the typed token does not stay on a projected page); on a page that drives, bound beyond
loopback, *Students connect*: the watchers' URLs and the first one's QR code. And the one way client-influenced
text goes into markdown: `literal` (a code span, shown as typed, never a link, image or HTML)."""

from __future__ import annotations

import re

from ._viser_compat import handle_uuid
from .gate import TOKEN_INTERVAL, Gate
from .reach import qr_image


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


class Instructor:
    """gate: who drives; watch_urls: the URLs a class opens (empty: bound to loopback, nothing to show)."""

    def __init__(self, gate: Gate, watch_urls=()):
        self.gate, self.watch_urls = gate, tuple(watch_urls)
        self.fields: dict[int, tuple] = {}  # client id -> (token field, Drive button, its note)

    def joined(self, client) -> None:
        if self.gate.token is None:
            self._connect_panel(client)
            return
        gui = client.gui
        field = gui.add_text("Instructor token", "", hint="type the token, then press Drive")
        button = gui.add_button("Drive (instructor)")
        note = gui.add_markdown("You are watching: the instructor drives the lab.")
        self.fields[client.client_id] = (field, button, note)
        self.gate.own[client.client_id] = {handle_uuid(field): "text", handle_uuid(button): "button"}

        @button.on_click
        def _(event) -> None:
            result = self.gate.present_token(client.client_id, field.value)
            field.value = ""  # the typed token leaves the page, whatever the result
            if result == "accepted":
                field.visible = button.visible = False
                note.content = "**This browser drives the lab.**"
                self._connect_panel(client)
            elif result == "wrong":
                note.content = "Wrong token: this browser still watches."
            else:
                note.content = f"One try per {TOKEN_INTERVAL:g} s: wait a moment and press Drive again."

    def left(self, client_id: int) -> None:
        self.fields.pop(client_id, None)
        self.gate.forget(client_id)

    def _connect_panel(self, client) -> None:
        """The watchers' URLs and the first one's QR code, on this page only."""
        if not self.watch_urls:
            return
        with client.gui.add_folder("Students connect", expand_by_default=True):
            client.gui.add_markdown("Watch on any device of this network:  \n"
                                    + "  \n".join(literal(u) for u in self.watch_urls))
            client.gui.add_image(qr_image(self.watch_urls[0]), label=self.watch_urls[0], format="png")
