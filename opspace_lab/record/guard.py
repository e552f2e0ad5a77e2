"""What a session's index and a recording may be trusted for: an index names files inside its session folder only
(an absolute path, a `..` or a symlink leading out is a bad index), and a recording that is not whole (cut inside
a message, or without its footer) says so, with the sim time it reads up to: inspect's and compare's figures are
then of that part only."""

from __future__ import annotations

from pathlib import Path


def segment_file(folder: Path, index: Path, entry) -> Path:
    """The file an index entry names: a name inside `folder` that stays inside it once symlinks are followed; else
    a ValueError naming the entry and the folder (a bad index, never read)."""
    if not _inside(folder, entry):
        raise ValueError(f"{index}: a bad session index: its entry {entry!r} is outside the session folder "
                         f"{folder} (an index names the folder's own files only)")
    return folder / entry


def _inside(folder: Path, entry) -> bool:
    if not isinstance(entry, str) or not entry or "\0" in entry or Path(entry).is_absolute() \
            or ".." in Path(entry).parts:
        return False
    try:
        return (folder / entry).resolve().is_relative_to(folder.resolve())
    except (OSError, RuntimeError, ValueError):  # a symlink loop, a name the system refuses
        return False


def reads_to(rec) -> float | None:
    """The sim time [s] of a recording's last control step read (its position errors); None: none read."""
    span = rec.span()
    return None if span is None else span[1]


def cut_short(rec, end: float | None = None) -> str:
    """"" for a whole recording (finalised, nothing cut off); else one sentence: truncated (its last message cut
    off: torn) or not finalised (no footer: its writer never closed it), the sim time it reads up to and, where
    known, the end it should have (`end`: the session index's; a batch run's from its duration)."""
    if rec.finalised and not rec.extra.get("torn"):
        return ""
    last = reads_to(rec)
    if end is None and not rec.settings.get("live") and last is not None and "duration" in rec.settings:
        first = rec.span()[0]
        end = first + float(rec.settings["duration"])
    upto = "no control step" if last is None else f"{last:.3f} s of sim time"
    step = 0.5 / float(rec.settings.get("control_rate") or 1080.0)  # [s] half a control step: the same time
    of = f" (the run went to {end:.3f} s)" if end is not None and (last is None or end > last + step) else ""
    if rec.extra.get("torn"):
        what = ("torn: its last write was cut off, e.g. by a full disk or a copy that stopped: the file is "
                "truncated")
    else:
        what = "not finalised: no footer (the run was killed, or the file is truncated)"
    return f"{what}; it reads up to {upto}{of}, and its figures are of that part"
