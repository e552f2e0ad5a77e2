"""control: the paper's eight operational space controllers (Section 3), their gains (Section 6.1), the Target
they track and the nine benchmark tasks as pure t -> Target functions.

Owns: catalog (one row per controller: number, name, the paper's name, family, equations, gains, lesson; light,
no numpy), law (the Controller base and `register`, which files each law class under its row), velocity /
acceleration / force (one module per family), kernels and linalg (the laws' per-step arithmetic, compiled with
numba, reading the packed gains and target by name), registry (LAWS, make_controller), gains (paper_gains from
the rows), target, tasks; external and law_state: your own law from a file named on the command line (LawSpec,
the contract's LawState and Law, the adapter that runs it on the same model pass: docs/own-controller.md);
inertia: the hand's task-space inertia (eq. (50)) and 5's null-space leak (eq. (48)), pure numpy and pinocchio.
May import: model. Never plant, record, run or above: a law sees only its own model and the measured state.
"""
