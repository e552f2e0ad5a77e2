"""Every use of rerun's private internals, in one place: written against rerun-sdk 0.41.0 (pyproject pins
rerun-sdk~=0.41.0).

Three things the lab needs that rerun has no public way for:
    a file with its blueprint, whose blueprint stream is then let go (`rec.save(path, default_blueprint=...)`
        keeps that stream, and its two OS threads, for the life of the process)
    a failed stream set aside for good: a writer wedged on a dead disk is never waited on again, not by a
        stream's __del__ (which sweeps every orphaned stream, waiting without a limit) nor at the exit
    a torn file (the disk filled while a message was written) read up to its last whole message: the length of
        that prefix is in the text of the error rerun's reader raises; and a file without footer (never closed)
        is told by the text of the warning it gives
Nothing else in the lab touches a private attribute of rerun (tests/test_layout.py checks it), and
tests/test_compat.py fails on the installed version differing from RERUN_VERSION, on any name in PRIVATE gone or
on the texts parsed here changed: an upgrade of rerun fails there, loudly, instead of in a recording.
"""

from __future__ import annotations

import ctypes
import re
from pathlib import Path

import rerun as rr
from rerun import bindings
from rerun.recording_stream import RecordingStream

RERUN_VERSION = "0.41.0"  # the version this module was written against (pyproject: rerun-sdk~=0.41.0)

# What this module relies on: (where, attribute). tests/test_compat.py checks that each exists.
PRIVATE = (
    ("rerun.recording_stream.RecordingStream", "_from_native"),  # a Python stream around a native one
    ("rerun.recording_stream.RecordingStream", "__del__"),  # replaced once a stream failed (set_aside)
    ("rerun.blueprint.Blueprint", "_log_to_stream"),  # a blueprint's content into a stream
    ("rerun", "unregister_shutdown"),  # drop the exit flush
    ("rerun.bindings", "new_blueprint"),
    ("rerun.bindings", "save"),  # a file with a default blueprint
    ("rerun.bindings", "flush_and_cleanup_orphaned_recordings"),  # the sweep of orphaned streams
)

FRAME_HEADER = 16  # bytes before each message of an .rrd (its kind and length, two u64)
TORN = re.compile(r"Message payload \(start (\d+), length \d+\) exceeds file size")  # RrdReader's error text
NO_FOOTER = "no footer"  # in the warning RrdReader gives on a file its writer never closed


def save_with_blueprint(rec: rr.RecordingStream, path: str | Path, app_id: str, blueprint) -> None:
    """Save `rec` to `path` with `blueprint` (an rrb.Blueprint) as the file's default layout, then disconnect the
    blueprint's own stream once its content is taken."""
    bp = RecordingStream._from_native(bindings.new_blueprint(application_id=app_id, make_default=False,
                                                             make_thread_default=False, default_enabled=True))
    bp.set_time("blueprint", sequence=0)
    blueprint.to_blueprint()._log_to_stream(bp)
    memory = bp.memory_recording()
    bindings.save(path=str(path), default_blueprint=memory.storage, recording=rec.to_native(), write_footer=True)
    bp.disconnect()
    del memory, bp


FAILED_STREAMS: list = []  # streams whose file failed (disk full, gone), set aside, never waited on


def set_aside(stream: rr.RecordingStream) -> None:
    """Never wait on a failed stream again (its writer may be wedged on a dead disk): keep it with one reference
    that is never released, so that not even the interpreter's teardown frees it; drop rerun's exit flush; and
    from now on let no stream's __del__ sweep (rerun's RecordingStream.__del__ sweeps the orphaned streams, and
    the sweep waits on every writer without a limit: the test suite hung at exit on exactly this, after its
    full-disk tests). The replacement is process-wide, on purpose: any stream's __del__ would sweep."""
    FAILED_STREAMS.append(stream)
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(stream))
    rr.unregister_shutdown()
    # a deliberate process-wide replacement of rerun's method (mypy flags every assignment to a method)
    RecordingStream.__del__ = _no_sweep  # type: ignore[method-assign]


def _no_sweep(self) -> None:
    """RecordingStream.__del__ once a stream has failed: no flush, no sweep."""


def sweep_orphaned_streams() -> bool:
    """Destroy the orphaned streams (closed, unreferenced: two OS threads each until then), as `rr.init` does;
    not once a stream was set aside (the sweep flushes every stream without a time limit). Whether it swept."""
    if FAILED_STREAMS:
        return False
    bindings.flush_and_cleanup_orphaned_recordings()
    return True


def torn_prefix(err: BaseException) -> int | None:
    """The bytes of a torn file's whole messages, from the error rerun's reader raised on it; None where the
    error says nothing of a cut-off message (some other damage)."""
    torn = TORN.search(str(err))
    return None if torn is None else int(torn.group(1)) - FRAME_HEADER


def warned_no_footer(caught) -> bool:
    """Whether the warnings caught while opening a file (warnings.catch_warnings(record=True)) say it has no
    footer: its writer never closed it (killed, or still writing)."""
    return any(NO_FOOTER in str(w.message) for w in caught)
