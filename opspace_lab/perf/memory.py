"""Memory and threads over time: a long live session with recording on (`soak`) and many recorded runs in one
process (`recordings`)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from .procfs import rss_mb, threads


def soak(minutes: float = 10.0, switch_every: float = 60.0, sample_every: float = 10.0,
         task: str = "figure8_orient_slow") -> dict:
    """A live session with recording on for `minutes`: the lab serving (no browser) on `task` (an orientation
    task records the most), its controller switched every `switch_every` s (a new segment each time). RSS and
    threads sampled every `sample_every` s; the growth is the slope of a least-squares line through the samples
    after the first minute (warm-up)."""
    import socket

    import numpy as np

    from ..live.commands import EVERY_ARM, SetController, SetTask
    from ..server import serve, shutdown

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with tempfile.TemporaryDirectory() as tmp:
        app, lab, server = serve("127.0.0.1", port, recordings=tmp, block=False)
        lab.post(SetTask(task))
        samples = []  # (minutes, RSS MB, threads, bytes on disk)
        t0 = time.monotonic()
        next_switch, k = switch_every, 0
        try:
            while (now := time.monotonic() - t0) < 60.0 * minutes:
                if now >= next_switch:
                    k += 1
                    lab.post(SetController((1, 5, 2, 6)[k % 4], arm=EVERY_ARM))
                    next_switch += switch_every
                disk = sum(f.stat().st_size for f in Path(tmp).rglob("*.rrd"))
                samples.append((now / 60.0, rss_mb(), threads(), disk))
                time.sleep(sample_every)
            sim_t = lab.snapshot().t
        finally:
            shutdown(app, lab, server)
        segments = len(lab.session.segments)
    a = np.array(samples)
    late = a[a[:, 0] >= 1.0] if (a[:, 0] >= 1.0).sum() >= 3 else a
    slope = float(np.polyfit(late[:, 0], late[:, 1], 1)[0])
    disk_rate = float(np.polyfit(a[:, 0], a[:, 3], 1)[0])  # bytes per minute
    return {"minutes": minutes, "task": task, "sim_minutes": sim_t / 60.0, "segments": segments,
            "rss_MB": (a[0, 1], a[-1, 1]),
            "rss_MB_per_min": slope, "threads": (int(a[0, 2]), int(a[:, 2].max()), int(a[-1, 2])),
            "disk_GB_per_hour": disk_rate * 60 / 1e9}


def many_recordings(runs: int = 200) -> dict:
    """`runs` short recorded runs in one process: its threads and RSS after the first, the 20th and the last."""
    import os

    from ..run.experiment import run_experiment

    marks = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(runs):
            run_experiment("step", controller=5, duration=0.2, record=os.path.join(tmp, f"r{i}.rrd"))
            if i + 1 in (1, 20, runs):
                marks[i + 1] = (threads(), rss_mb())
    return {"runs": runs, "marks": marks}
