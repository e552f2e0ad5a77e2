"""`compare` at class scale: an eight-arm session of `minutes` (one segment per arm, written as the lab writes
them, synthetic rows: reading.hour_file) compared as a lecturer would after class, `opspace-lab compare SESSION
-o merged.rrd`, against reading its files once (every chunk of every file, nothing kept), each in a process of its
own (`class`): wall seconds, their ratio, and peak RSS."""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path
from typing import TypedDict

Run = tuple[float, float, int]  # wall seconds, peak RSS MB, exit code


class ClassCompareReport(TypedDict):
    """What `class` measures: the session (arms, minutes, GB, seconds to write it), reading its files once and
    compare -o on its folder (medians of `repeats` Runs), the median of their ratios, the merged file's MB."""

    arms: int
    minutes: float
    session_GB: float
    write_s: float
    runs: dict[str, Run]  # "read once", "compare"
    ratio: float
    merged_MB: float
    repeats: int
    GB_per_arm_hour: float  # the session's bytes per arm and hour of it
    shares: dict[str, float]  # each entity's share of a segment's bytes, largest first


READ_ONCE = """import sys
from rerun.chunk import RrdReader
for f in sys.argv[1:]:
    reader = RrdReader(f)
    for chunk in reader.stream(store=reader.recordings()[0]):
        chunk.to_record_batch()
rc = 0
"""
COMPARE = """import sys
from opspace_lab.cli import main
rc = main(sys.argv[1:])
"""
# the child's own peak: VmHWM of its process since its exec (ru_maxrss of a child forked from this process holds
# this process's size at the fork: Linux keeps it across exec; measured, 221 MB for a child that reads 110)
PEAK = """
print("peak", [line.split()[1] for line in open("/proc/self/status") if line.startswith("VmHWM")][0], rc)
"""


def _child(code: str, args: list[str]) -> Run:
    """(wall seconds, peak RSS MB, exit code) of `python -c code args`, its peak its own (PEAK)."""
    import subprocess

    t0 = time.monotonic()
    done = subprocess.run([sys.executable, "-c", code + PEAK, *args], capture_output=True, text=True)
    wall = time.monotonic() - t0
    tail = [line.split() for line in done.stdout.splitlines() if line.startswith("peak ")]
    if done.returncode != 0 or not tail:
        return wall, 0.0, done.returncode or 1
    return wall, int(tail[-1][1]) / 1024.0, int(tail[-1][2])


def write_session(folder: Path, minutes: float, arms: int = 8, workers: int = 2) -> float:
    """The segment files of an `arms`-arm session of `minutes` (arm k runs controller k, as `serve --controllers
    all`), `workers` at a time, each in a child; the seconds it took."""
    import subprocess

    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    running: list[subprocess.Popen] = []
    for k in range(1, arms + 1):
        path = folder / f"{k:03d}_a{k}_figure8_orient_slow_c{k}.rrd"
        code = (f"from opspace_lab.perf.reading import hour_file; "
                f"hour_file({str(path)!r}, {minutes!r}, controller={k}, arm={k}, seed={k})")
        running.append(subprocess.Popen([sys.executable, "-c", code]))
        if len(running) >= workers:
            if running.pop(0).wait() != 0:
                raise RuntimeError(f"writing a segment of the session failed ({path.name})")
    if any(p.wait() != 0 for p in running):
        raise RuntimeError("writing a segment of the session failed")
    return time.monotonic() - t0


def entity_bytes(path: str | Path) -> dict[str, int]:
    """The bytes each entity of a recording takes (its chunks' Arrow size; the file, with rerun's compression of
    the time columns, is about 0.7 of their sum), largest first."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    sizes: dict[str, int] = {}
    for chunk in reader.stream(store=reader.recordings()[0]):
        sizes[chunk.entity_path] = sizes.get(chunk.entity_path, 0) + chunk.to_record_batch().nbytes
    return dict(sorted(sizes.items(), key=lambda kv: -kv[1]))


def _median(runs: list[Run]) -> Run:
    """(median wall, median peak, the worst exit code) of runs of one kind."""
    import statistics

    return (statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs),
            max((r[2] for r in runs), key=abs))


def class_compare(minutes: float = 10.0, arms: int = 8, repeats: int = 3) -> ClassCompareReport:
    """compare -o of an `arms`-arm session of `minutes` against reading its files once: `repeats` interleaved
    pairs, the medians (a machine shared with other work slows both alike: their ratio holds)."""
    import statistics

    with tempfile.TemporaryDirectory() as tmp:
        session = Path(tmp) / "session"
        write_s = write_session(session, minutes, arms)
        files = sorted(str(f) for f in session.glob("*.rrd"))
        size = sum(Path(f).stat().st_size for f in files)
        shares = entity_bytes(files[0])
        merged = Path(tmp) / "merged.rrd"
        pairs = [(_child(READ_ONCE, files), _child(COMPARE, ["compare", str(session), "-o", str(merged)]))
                 for _ in range(repeats)]
        read_once, compare = (_median([run[k] for run in pairs]) for k in (0, 1))
        merged_MB = merged.stat().st_size / 1e6 if merged.exists() else 0.0
    return {"arms": arms, "minutes": minutes, "session_GB": size / 1e9, "write_s": write_s,
            "runs": {"read once": read_once, "compare": compare},
            "ratio": statistics.median(c[0] / r[0] for r, c in pairs), "merged_MB": merged_MB, "repeats": repeats,
            "GB_per_arm_hour": size / 1e9 / (arms * minutes / 60.0),
            "shares": {e: b / sum(shares.values()) for e, b in shares.items()}}
