"""Where the arms stand in the scene and where the camera looks from: readable at a distance.

Up to four arms stand in one row; five to eight in two rows of four (the second under the first, arm 5 under arm
1), so that eight arms on a 1366x768 projector are each about 260 px tall (pedestal to shoulder) in place of 80 in
one row of eight. The first arm is on the left as the camera sees it. The camera at load frames every arm left of
the GUI panel (which covers the right 400 px of the window) at the smallest window the lab is tested at, with the
vertical field of view viser opens with.

Each arm's plant is its own: an offset moves only what is drawn (and a drag's scene positions back to the arm's
frame: app.py).
"""

from __future__ import annotations

import math

import numpy as np

ROW = 4  # arms in a row
SPACING = 1.2  # [m] between two arms' bases along x
ROW_HEIGHT = 1.8  # [m] between two rows' bases along z: an arm (1.35 m, pedestal foot to shoulder) and its label
# The drawn arm in its own frame at the default posture and on its tasks [m]: the pedestal's foot at z = -1, the
# shoulder's top at 0.33, the hand's figure 8 out to x = 0.52 and its frame (robots/sarcos_master_arm; control.tasks)
ARM_X, ARM_Z = (-0.16, 0.58), (-1.0, 0.35)
LABEL_Z = 0.5  # [m] above the base: the label's foot, over the shoulder and the figure 8's top (0.12)
LABEL_X = 0.5 * (ARM_X[0] + ARM_X[1])  # the label stands centred over the arm's drawn width
MID_Y = 0.2  # [m] the arms' middle depth (bases at 0, hands at 0.36-0.45): the labels stand there, centred in view
FOV = 75.0  # [deg] viser's vertical field of view at load
PANEL = 400.0 / 1366.0  # the share of a 1366 px wide window the GUI panel covers (control_width "large")
ASPECT = 1366.0 / 768.0
FILL = 0.85  # of the window's height or of its width left of the panel: the box and a margin (the hands, nearer
#              the camera than the bases, are drawn larger)


def offsets(n: int) -> np.ndarray:
    """(n, 3) [m]: each arm's base in the scene; rows of ROW, the first row on top, arm 1 on the left (+x: the
    camera looks along -y with z up, so +x is its left)."""
    if n == 1:
        return np.zeros((1, 3))
    cols = min(n, ROW)
    rows = (n + ROW - 1) // ROW
    return np.array([(((cols - 1) / 2 - i % ROW) * SPACING, 0.0, (rows - 1 - i // ROW) * ROW_HEIGHT)
                     for i in range(n)])


def bounds(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The drawn arms' and labels' box in the scene's x-z plane: (lo, hi), each (x, z) [m]."""
    o = offsets(n)
    lo = np.array([o[:, 0].min() + ARM_X[0], ARM_Z[0]])
    hi = np.array([o[:, 0].max() + ARM_X[1], o[:, 2].max() + LABEL_Z + 0.2])
    return lo, hi


def camera(n: int) -> tuple[tuple, tuple]:
    """(position, look_at) of the camera at load. One arm: close beside its task plane. Several: straight in front
    of the rows (along +y), far enough that the box of `bounds` fills FILL of the window's height or of its width
    left of the panel, the view's centre shifted right so that the box sits left of the panel."""
    if n == 1:  # the arm and its task plane fill the view left of the panel
        return (0.5, 1.2, 0.18), (0.12, 0.3, -0.15)
    (x0, z0), (x1, z1) = bounds(n)
    half = math.tan(math.radians(FOV) / 2)
    d = max((z1 - z0) / (FILL * 2 * half), (x1 - x0) / (FILL * 2 * half * ASPECT * (1 - PANEL)))
    width = 2 * half * ASPECT * d  # [m] the window's width at the arms
    cx = 0.5 * (x0 + x1) - 0.5 * PANEL * width  # the view's centre right of the box (-x is right)
    cz = 0.5 * (z0 + z1)
    return (cx, MID_Y + d, cz), (cx, MID_Y, cz)
