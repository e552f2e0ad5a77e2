"""Running many experiments: one row per run, on this process, a local process pool, or a Dask cluster.

A run is described by a plain dict of `run_experiment` keyword arguments (picklable, seeded), so every executor
returns identical rows for the same specs.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np

from ..plant.knobs import as_knobs
from ..plant.presets import Preset, get_preset

GAIN_NAMES = ("Kp", "Kd", "Ko", "Ka", "Kqp", "Kqd", "alpha", "KN")


def run_row(spec: dict) -> dict:
    """Run one spec; returns its row (the bench JSON schema) plus `trajectory` if spec["keep_trajectory"]."""
    from ..control.external import controller_key, gains_for
    from ..control.tasks import get_task
    from .experiment import run_experiment

    spec = dict(spec)
    keep = spec.pop("keep_trajectory", False)
    label = spec.pop("label", {})
    gain_changes = spec.pop("gain_changes", None)
    if gain_changes:
        setting = get_task(spec["task"]).setting
        spec["gains"] = gains_for(controller_key(spec["controller"]), setting).replace(**gain_changes)
    res = run_experiment(**spec)
    row = {
        "task": res.task, "controller": res.controller, "seed": res.seed,
        "rms_position_m": None if np.isnan(res.rms_position) else res.rms_position,
        "rms_orientation": None if res.rms_orientation is None or np.isnan(res.rms_orientation)
        else res.rms_orientation,
        "saturated": res.saturated, "diverged": res.diverged, "invalid": res.invalid, **label,
    }
    if keep:
        step = max(1, int(round(len(res.t) / (res.t[-1] * 100.0 + 1))))  # ~100 Hz
        row["trajectory"] = {"t": res.t[::step].tolist(), "p": res.p[::step].tolist(),
                             "p_target": res.p_target[::step].tolist()}
    return row


def grid_specs(preset: str | Preset, controllers, tasks, seeds, knobs=None, record=None,
               trajectory_tasks=()) -> list[dict]:
    """One run_experiment spec per (task, controller, seed), with the plant knobs (a Knobs or a dict) if any; the
    first seed's runs of `trajectory_tasks` keep their hand trajectories (for the bench's figures)."""
    knobs = as_knobs(knobs).set()
    get_preset(preset).with_knobs(**knobs)  # validate once, before any run
    specs = []
    for task in tasks:
        for c in controllers:
            for seed in seeds:
                spec = dict(task=task, controller=c, preset=preset, seed=seed)
                if knobs:
                    spec["knobs"] = dict(knobs)
                if record:
                    spec["record"] = record
                if seed == seeds[0] and task in trajectory_tasks:
                    spec["keep_trajectory"] = True
                specs.append(spec)
    return specs


class Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, total: int, label: str = "runs", stream=None, enabled: bool = True):
        self.total, self.label, self.done, self.t0 = total, label, 0, time.monotonic()
        self.stream = stream or sys.stderr
        self.enabled = enabled

    def update(self, k: int = 1) -> None:
        self.done += k
        if not self.enabled:
            return
        width = 30
        fill = int(width * self.done / max(self.total, 1))
        self.stream.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} {self.label}, "
                          f"{time.monotonic() - self.t0:.1f} s")
        if self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def run_all(specs: list[dict], workers: int | None = None, dask: str | None = None, progress: bool = True,
            fn=run_row) -> list[dict]:
    """fn(spec) for all specs (default: one experiment row each), in the specs' order. workers: processes
    (default: the cores; 1 = this process); dask: the address of an existing Dask scheduler (tcp://host:port),
    through distributed's Client. fn must be a module-level function (it is pickled)."""
    bar = Progress(len(specs), enabled=progress)
    rows: dict[int, dict] = {}  # spec index -> its row, as the runs finish

    def in_order() -> list[dict]:
        return [rows[i] for i in range(len(specs))]

    if dask:
        from distributed import Client
        from distributed import as_completed as dask_completed

        with Client(dask) as client:
            futures = client.map(fn, specs, pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            for fut in dask_completed(futures):
                rows[index[fut.key]] = fut.result()
                bar.update()
        return in_order()
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if workers == 1 or len(specs) == 1:
        for i, spec in enumerate(specs):
            rows[i] = fn(spec)
            bar.update()
        return in_order()
    # spawn, not fork: the parent may hold threads (rerun's, a server's) that a fork would copy mid-flight
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(fn, spec): i for i, spec in enumerate(specs)}
        for fut in as_completed(futures):
            rows[futures[fut]] = fut.result()
            bar.update()
    return in_order()
