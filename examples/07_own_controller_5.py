"""Your own controller: controller 5 in plain numpy

The paper's recommended law, the simplified acceleration controller of eqs. (43)-(46), written against the lab's
own-controller contract (docs/own-controller.md): a class whose `command(self, s)` returns the 7 joint torques
from `s`, the state the lab hands a law each control step (from the controller's own model). Run as a script, it
runs figure8_slow under this class and under the built-in controller 5 and prints how far apart the two hands
ever were (0 to rounding). The class alone is what the lab's commands take:

    python examples/07_own_controller_5.py
    opspace-lab check-law examples/07_own_controller_5.py:SimplifiedAcceleration
    opspace-lab serve --controllers 5 --law examples/07_own_controller_5.py:SimplifiedAcceleration
"""

from __future__ import annotations

import argparse

import numpy as np


class SimplifiedAcceleration:
    """Controller 5 in plain numpy: tau = M J^+ (x_r-ddot - J-dot q-dot) + C + g + (I - J^+ J) xi_2, eq. (43)."""

    gains_from = 5  # s.gains: Section 6.1's for controller 5 (Kp = 50, Kd = sqrt(Kp), Ko = 1000, a torque null space)
    null_space = "projected"  # eq. (46)'s (I - J^+ J) projection; check-law measures eq. (48)'s interference

    def command(self, s):
        m, g = s.m, s.gains  # m = 3 (position) or 6 (with orientation)
        J, Jdot_qd = s.J[:m], s.Jdot_qd[:m]
        xdd_r = s.xdd_d + g.Kd * (s.xd_d - s.xd) + g.Kp * (s.x_d - s.x)  # eq. (77)
        if m == 6:  # eq. (78), with eq. (72)'s orientation error e_o
            xdd_r = np.concatenate([xdd_r, s.omegadot_d + g.Ka * (s.omega_d - s.omega) - g.Ko * s.e_o])
        J_pinv = J.T @ np.linalg.inv(J @ J.T)  # J^+, the pseudo-inverse of Section 2
        qdd_r = J_pinv @ (xdd_r - Jdot_qd)  # eq. (45)
        xi_2 = -g.Kqd * s.qd - g.alpha * s.null_cost_grad  # eq. (46), the gradient of eq. (9)
        return s.M @ qdd_r + s.h + (np.eye(s.n) - J_pinv @ J) @ xi_2  # eq. (43)


def main(argv: list[str] | None = None) -> int:
    import opspace_lab as osl
    from opspace_lab.control.external import parse_law

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="figure8_slow", choices=list(osl.TASKS))
    parser.add_argument("--duration", type=float, default=None, help="sim time [s] (default: the task's)")
    args = parser.parse_args(argv)
    law = parse_law(f"{__file__}:SimplifiedAcceleration")  # as `--law FILE.py:ClassName` names it
    mine = osl.run_experiment(args.task, controller=law, duration=args.duration)
    built_in = osl.run_experiment(args.task, controller=5, duration=args.duration)
    apart = float(np.abs(mine.p - built_in.p).max())
    print(f"{args.task}, preset ideal, {mine.t[-1]:.2f} s of sim time")
    print(f"this file's law      RMS {1e3 * mine.rms_position:.6f} mm")
    print(f"built-in controller 5 RMS {1e3 * built_in.rms_position:.6f} mm")
    print(f"the two hands apart by at most {apart:.3g} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
