"""A naive law and what its report card shows

The controller a first attempt often is: a spring-damper on the hand through the Jacobian's transpose, plus the
gravity torques, tau = J^T (K (x_d - x) + D (xd_d - xd)) + g. No model of the arm's inertia M or of C, and
nothing in the null space: the paper's laws have both (Section 3). Run as a script, it prints the lab's report
card of it (what `opspace-lab check-law` prints): it holds the arm against gravity, but it trails the figure 8 by
centimetres and, pushed at the elbow, the elbow never comes back.

    python examples/08_naive_law.py
    opspace-lab check-law examples/08_naive_law.py:NaiveJacobianTranspose
"""

from __future__ import annotations

import argparse


class NaiveJacobianTranspose:
    """J^T PD plus gravity: a hand spring of K [N/m] and damper D [N s/m], no M, no C, no null space."""

    K = 300.0  # [N/m]
    D = 30.0  # [N s/m]

    def command(self, s):
        F = self.K * (s.x_d - s.x) + self.D * (s.xd_d - s.xd)  # a force on the hand [N]
        return s.J[:3].T @ F + s.g  # through J^T (eq. (3)'s Jacobian), plus g(q) of eq. (1)


def main(argv: list[str] | None = None) -> int:
    import opspace_lab as osl
    from opspace_lab.control.external import parse_law
    from opspace_lab.studies.law_card import card, card_text

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=None,
                        help="sim time [s] of the first comparison (default: figure8_slow's); the card runs its own")
    args = parser.parse_args(argv)
    law = parse_law(f"{__file__}:NaiveJacobianTranspose")  # as `--law FILE.py:ClassName` names it
    for who in (law, 5):
        res = osl.run_experiment("figure8_slow", controller=who, duration=args.duration)
        print(f"figure8_slow under {str(res.controller):<28} RMS {1e3 * res.rms_position:7.2f} mm")
    print(card_text(law, card(law)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
