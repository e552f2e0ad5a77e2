"""Writes reference_tables.json: every cell of the ideal and sarcos tables at seed 0 (RMS position and
orientation errors, saturation, divergence), from the code as it stood before the step was made faster
(issue "Speed: the closed-loop step within 4x a bare mj_step"). tests/test_speed_invariance.py compares against
it; regenerate only for a change that is meant to change results, and say so in its commit.

    python tests/data/make_reference_tables.py
"""

import json
import subprocess
from pathlib import Path

from opspace_lab.control.catalog import CONTROLLERS
from opspace_lab.control.tasks import TASKS
from opspace_lab.run.parallel import grid_specs, run_all

KEYS = ("task", "controller", "seed", "rms_position_m", "rms_orientation", "saturated", "diverged")


def main() -> None:
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    out = {"commit": commit, "tables": {}}
    for preset in ("ideal", "sarcos"):
        rows = run_all(grid_specs(preset, list(CONTROLLERS), list(TASKS), [0]), workers=2)
        out["tables"][preset] = sorted(({k: r[k] for k in KEYS} for r in rows),
                                       key=lambda r: (r["task"], r["controller"]))
    path = Path(__file__).with_name("reference_tables.json")
    path.write_text(json.dumps(out, indent=1))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
