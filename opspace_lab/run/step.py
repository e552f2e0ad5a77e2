"""The step this process runs, chosen once before its first run (prepare): the compiled step, loaded from numba's
cache, or, where a fresh install's cache lacks it, the reference step (model.compiled: the same functions as
Python) at once, or the build first. The build runs in a child process (Builder: `python -m opspace_lab.run.build`,
read line by line), so that a lab stepping the reference step meanwhile stays smooth; take_over() then puts the
compiled step in place, the runs going on from their state.

    OPSPACE_LAB_STEP   auto (the default): compiled if cached, else the reference step; compiled: build first;
                       reference: always the reference step
    `serve` runs the reference step while it builds (live/stepping.py); the grids (`bench`, `sweep`, ...) and
    `opspace-lab compile` build first; every other command runs the reference step where the cache is cold.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from ..control import numpy_forms  # noqa: F401 (the reference step's numpy forms, registered)
from . import kernel


def is_cached() -> bool:
    """Whether numba's cache holds all three stages: each is loaded (and installed) where it does, nothing is
    compiled."""
    for f, sig in zip(kernel.STAGES, kernel._SIGNATURES):
        if f.signatures:
            continue
        cres = f._cache.load_overload(sig, f.targetctx)
        if cres is None:
            return False
        f.targetctx.insert_user_function(cres.entry_point, cres.fndesc, [cres.library])  # as Dispatcher.compile
        f.add_overload(cres)
    return True


def bar(done: int, total: int, what: str, width: int = 20) -> str:
    """One line of progress: `[######......] 3 of 7: controller 3 (eqs. 32-35)`."""
    filled = round(width * done / total) if total else width
    where = f"{done} of {total}" + (f": {what}" if what else ": done")
    return f"[{'#' * filled}{'.' * (width - filled)}] {where}"


@dataclass
class Progress:
    done: int = 0
    total: int = 0  # (0 until the child's first line)
    what: str = ""


class Builder:
    """The build in a child process (its own process group, ended with the lab), its progress read from the
    child's lines `done total what`; `finished` is set when it ends (ok or not)."""

    def __init__(self, on_progress: Callable[[Progress], None] | None = None):
        self.progress, self.failed, self.seconds = Progress(), "", 0.0
        self.finished = threading.Event()
        self._on_progress = on_progress
        self._t0 = time.monotonic()
        self._proc = subprocess.Popen([sys.executable, "-m", "opspace_lab.run.build"], stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True, start_new_session=True,
                                      env={**os.environ, "PYTHONUNBUFFERED": "1"})  # one pipe, read to its end
        threading.Thread(target=self._read, name="opspace-lab build", daemon=True).start()

    @property
    def ok(self) -> bool:
        return self.finished.is_set() and not self.failed

    def _read(self) -> None:
        from collections import deque

        assert self._proc.stdout is not None
        said: deque[str] = deque(maxlen=3)  # the child's last lines that are not progress (a failure's message)
        for line in self._proc.stdout:
            done, total, what = (line.rstrip("\n").split(" ", 2) + ["", ""])[:3]
            if done.isdigit() and total.isdigit():
                self.progress = Progress(int(done), int(total), what)
                if self._on_progress is not None:
                    self._on_progress(self.progress)
            elif line.strip():
                said.append(line.strip())
        rc = self._proc.wait()
        if rc != 0:
            self.failed = f"the build exited {rc}: " + " | ".join(said)
        self.seconds = time.monotonic() - self._t0
        self.finished.set()

    def stop(self) -> None:
        """End the child (its whole group) if it still runs."""
        import signal

        if self._proc.poll() is None:
            try:
                os.killpg(self._proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            self._proc.wait(30)


# -- the step of this process ----------------------------------------------------------------------------------
first_use: dict | None = None  # the step this process chose (prepare): which, whether built here, the seconds
STEP_CHOICE = "OPSPACE_LAB_STEP"  # the environment's choice: auto (the default), compiled or reference
CHOICES = ("auto", "compiled", "reference")


def step_choice() -> str:
    """OPSPACE_LAB_STEP, checked: auto (compiled where numba's cache holds it, else the reference step), compiled
    (built first where the cache lacks it) or reference (the step as Python, model.compiled)."""
    choice = os.environ.get(STEP_CHOICE, "auto").strip().lower() or "auto"
    if choice not in CHOICES:
        raise ValueError(f"{STEP_CHOICE}={choice!r}: allowed {', '.join(CHOICES)}")
    return choice


def prepare(choice: str | None = None, say: bool = True) -> dict:
    """The step of this process, chosen once (at its first run, or by a command before its work): the compiled
    stages loaded from numba's cache; where the cache lacks them, the reference step (auto: said once on stderr
    if `say`; nothing waits) or the build first (compiled: Builder, its progress on stderr), then the compiled
    step. `first_use` keeps what was chosen and how long it took; logged at INFO."""
    global first_use
    if first_use is None:
        import logging

        from ..model import compiled

        choice = choice or step_choice()
        t0 = time.perf_counter()
        built = False
        if choice == "reference":
            compiled.use_reference()
        elif not is_cached():
            if choice == "auto":
                compiled.use_reference()
                if say:
                    print("opspace-lab: numba's cache has no compiled step yet, so this runs the reference step (the "
                          "same step as Python, 3-12x slower here); `opspace-lab compile` builds the compiled one "
                          "once (about 2 minutes)", file=sys.stderr)
            else:
                built = _build_and_wait()
        first_use = {"step": compiled.running(), "built": built, "seconds": time.perf_counter() - t0}
        logging.getLogger("opspace_lab").info("the closed-loop step: %s", describe_first_use())
    return first_use


def _build_and_wait() -> bool:
    """The build in a child (Builder), its progress a bar on stderr, waited for; then the stages loaded."""
    tty = sys.stderr.isatty()

    def said(p: Progress) -> None:
        print(f"opspace-lab: compiling the closed-loop step {bar(p.done, p.total, p.what)}", end="\r" if tty else "\n",
              file=sys.stderr, flush=True)

    b = Builder(on_progress=said)
    b.finished.wait()
    if tty:
        print(file=sys.stderr)
    if not b.ok or not is_cached():
        raise RuntimeError(f"the compiled step could not be built: {b.failed or 'not in the cache after the build'}")
    return True


def take_over() -> bool:
    """After a build elsewhere (Builder): the compiled stages loaded from numba's cache in place of the
    reference step; the runs go on from their state (model.compiled). False if the cache still lacks them."""
    from ..model import compiled

    if compiled.running() == compiled.COMPILED:
        return True
    if not is_cached():
        return False
    compiled.use_compiled()
    if first_use is not None:
        first_use.update(step=compiled.COMPILED, took_over=True)
    return True


def describe_first_use() -> str:
    """One line: the step this process runs, and whether it was built here and in how many seconds."""
    u = first_use
    if u is None:
        return "not bound yet"
    how = "built here" if u.get("built") else ("taken over after a build" if u.get("took_over") else "ready")
    return f"the {u['step']} step ({how}, {u['seconds']:.2f} s)"
