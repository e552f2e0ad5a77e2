"""What a watching page shows of the lab's controls: nothing. viser's controls on server.gui are every page's (one
handle for all), so a page that only watches hides them with a style of its own (client-scoped: that page only),
added while it watches and removed when it takes over with the token (server.vote.ClassVote keeps it so).

viser 1.1.1 draws a folder as a bordered Paper (`data-with-border="true"`) and names a labelled control (a menu,
slider, number, checkbox, button group) only by its label's `for` (its uuid); a folder is hidden by the innermost
Paper that holds one of the lab's controls' labels (tests/test_vote_browser.py checks it in Chromium)."""

from __future__ import annotations


def hide_controls(uuids) -> str:
    """HTML whose style hides every folder that holds one of the controls `uuids` (the innermost such folder:
    the panel's other parts, its status, plots and lesson card, stay)."""
    rules = []
    for uuid in uuids:
        has = f'label[for="{uuid}"]'
        rules.append(f'div[data-with-border="true"]:has({has}):not(:has(div[data-with-border="true"] {has}))')
    if not rules:
        return ""
    return "<style>" + ", ".join(rules) + " { display: none !important; }</style>"
