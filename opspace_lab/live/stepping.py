"""Which step the lab's arms run, said on the page: the compiled step, or the reference step (model.compiled)
while numba builds the compiled one in a child process (run.step.Builder) after a fresh install. When the build
is done, the simulation thread takes the compiled step over between two ticks (run.step.take_over): every arm
goes on from its state, only faster."""

from __future__ import annotations

import logging
from collections.abc import Callable

from ..model import compiled
from ..run import step
from ..run.step import Builder

log = logging.getLogger("opspace_lab.live")


class Stepping:
    """The build the lab waits for (None: none), checked once a tick; `text` for the page's status line."""

    def __init__(self, builder: Builder | None = None):
        self.builder = builder

    def check(self, notify: Callable[[str], None]) -> None:
        """In the simulation thread: take the compiled step over once the build is done (or say it failed)."""
        b = self.builder
        if b is None or not b.finished.is_set():
            return
        self.builder = None
        if b.ok and step.take_over():
            notify(f"Compiled: full speed (numba built the closed-loop step in {b.seconds:.0f} s).")
            log.info("the compiled step took over after a build of %.0f s", b.seconds)
        else:
            notify(f"The compiled step could not be built ({b.failed or 'not in the cache'}); the arms go on on "
                   "the reference step.")
            log.error("the build of the compiled step failed: %s", b.failed)

    def text(self) -> str:
        """'' on the compiled step; else the reference step and the build's progress."""
        if compiled.running() == compiled.COMPILED:
            return ""
        b = self.builder
        if b is None:
            return "Reference step (Python; compiled step not built)."
        p = b.progress
        part = f"{p.done} of {p.total}: {p.what}" if p.total else "starting"
        return f"Reference step (Python) while compiling {part}."

    def stop(self) -> None:
        if self.builder is not None:
            self.builder.stop()
