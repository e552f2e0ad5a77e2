"""identify: physically consistent parameter identification (Appendix B).

Owns: excitation (exciting motion on a preset's plant, its log, offline derivatives), regression (the regressor
of eq. (80), QR compression, OLS with identifiability), consistent (the virtual parameters of eqs. (81)-(89),
NLS, the convex projection onto the consistent set), fit (the three estimates as parameter files), report
(held-out torques, parameter error, M(q), validity, a bench subset).
May import: model, control, plant, record, run. Never studies (a sibling), server or cli.
"""
