"""run: closing the loop. The one closed-loop step shared by batch runs and the live lab, run_experiment, and
running many experiments on a process pool or a Dask cluster.

Owns: runner (sensing -> target -> controller model -> law -> delay, actuator -> mj_step, divergence checks,
bumpless controller switches, starting from a recorded state), experiment (run_experiment, RunResult, the per-step
log; fork_start and push_replay: runs from a recorded state or with a recording's pushes), recording (the one
recording path of batch runs and live segments: settings, recorder, poses, rows, and the one RMS error), parallel
(picklable run specs, grids, executors).
May import: model, control, plant, record.
"""
