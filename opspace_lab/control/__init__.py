"""control: the paper's eight operational space controllers (Section 3), their gains (Section 6.1), the Target
they track and the nine benchmark tasks as pure t -> Target functions.

Owns: catalog (the eight by number and name), law (the shared math: references of eqs. (11)-(13), (32), (79),
pseudo-inverses, the cost gradient of eq. (9)), velocity / acceleration / force (one module per family),
kernels (the laws' per-step arithmetic, compiled with numba), registry (make_controller), gains, target,
tasks.
May import: model. Never plant, record, run or above: a law sees only its own model and the measured state.
"""
