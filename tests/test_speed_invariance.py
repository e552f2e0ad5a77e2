"""Making the step faster changed no result: every cell of the ideal and sarcos tables at seed 0 (RMS position
and orientation error, saturated steps, divergence) equals the stored values of the code before the speed work
(tests/data/reference_tables.json, written by tests/data/make_reference_tables.py) within 1e-9. Cells changed on
purpose since are listed under "updated" in that file (controller 1 in sarcos: its eq. (13) as SL ran it)."""

import json
import math
from pathlib import Path

import pytest

from opspace_lab.control.catalog import CONTROLLERS
from opspace_lab.control.tasks import TASKS
from opspace_lab.run.parallel import grid_specs, run_all

REFERENCE = json.loads((Path(__file__).parent / "data" / "reference_tables.json").read_text())
TOL = 1e-9  # [m] for positions, the same for the orientation error |e_o| (unitless, eq. (72))


def _same(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return math.isclose(a, b, rel_tol=0.0, abs_tol=TOL)


@pytest.mark.parametrize("preset", ["ideal", "sarcos"])
def test_every_cell_of_the_tables_is_unchanged(preset):
    reference = {(r["task"], r["controller"]): r for r in REFERENCE["tables"][preset]}
    assert len(reference) == len(TASKS) * len(CONTROLLERS)
    rows = run_all(grid_specs(preset, list(CONTROLLERS), list(TASKS), [0]), workers=2, progress=False)
    changed = []
    for r in rows:
        ref = reference[(r["task"], r["controller"])]
        for key in ("rms_position_m", "rms_orientation"):
            if not _same(r[key], ref[key]):
                changed.append(f"{r['task']} c{r['controller']} {key}: {r[key]} (was {ref[key]})")
        for key in ("saturated", "diverged"):
            if r[key] != ref[key]:
                changed.append(f"{r['task']} c{r['controller']} {key}: {r[key]} (was {ref[key]})")
    assert changed == []
