"""One colour per controller, everywhere: the lab's arms (their tint and label), a lesson's arms, the static scenes,
the live plots and leaderboard, and the recordings' compare view all read `controller_color`, keyed by the
controller (1-8, or an own law's tag "law:ClassName"), never by an arm's place in the row. So controller 5 is the
same purple in the eight-arm lab, in a three-arm lesson of 1, 5 and 6 and in a comparison of recordings.

The eight are saturated and told apart at a glance: every pair at least MIN_DELTA_E apart in CIE76 (delta E of
CIELAB, D65), each at least MIN_DELTA_E from the pedestal's grey (PEDESTAL) and of chroma at least MIN_CHROMA, so
none reads as grey; tests/test_palette.py measures them. Pure numpy."""

from __future__ import annotations

import numpy as np

CONTROLLERS = {  # sRGB 0-255
    1: (0, 90, 220),  # blue
    2: (235, 125, 0),  # orange
    3: (0, 145, 50),  # green
    4: (210, 25, 35),  # red
    5: (130, 40, 200),  # purple
    6: (0, 140, 170),  # teal
    7: (215, 0, 140),  # magenta
    8: (130, 85, 20),  # brown
}
LAWS = ((40, 40, 40), (120, 125, 0))  # an own law (a tag, not a number): near black or olive, by its name
PEDESTAL = (175, 175, 180)  # the fixed parts (pedestal, shoulder strut): neutral, never an arm's colour
MIN_DELTA_E = 30.0  # CIE76 between any two of the eight (measured: 35.2 at least, 1 and 5) and from PEDESTAL (35.7, 6)
MIN_CHROMA = 30.0  # CIELAB chroma of each of the eight (measured: 32.2 at least, controller 6)
# Every colour a run may take, the eight first (compare's legend reads them in this order)
PALETTE = (*CONTROLLERS.values(), *LAWS)


def controller_color(controller) -> tuple[int, int, int]:
    """A controller's colour: 1-8 (an int or its digits) their own; an own law's tag (or a built-in beyond the
    paper's eight) one of LAWS, the same for the same name in every process (the sum of its characters' codes, not
    Python's salted hash)."""
    if isinstance(controller, bool):
        raise ValueError(f"controller {controller!r}: allowed a number (1-8 the paper's) or a law's tag")
    try:
        k = int(controller)
    except (TypeError, ValueError):
        k = None
    if k in CONTROLLERS:
        return CONTROLLERS[k]
    return LAWS[sum(map(ord, str(controller))) % len(LAWS)]


def hex_color(rgb) -> str:
    """"#rrggbb" of an sRGB 0-255 triple (the plots' strokes)."""
    return "#{:02x}{:02x}{:02x}".format(*(int(c) for c in rgb))


def lighten(rgb, share: float) -> tuple[int, int, int]:
    """`share` of the colour, the rest white (0 <= share <= 1)."""
    if not 0.0 <= share <= 1.0:
        raise ValueError(f"share must be in [0, 1], got {share!r}")
    r, g, b = (int(round(share * c + (1 - share) * 255)) for c in rgb)
    return r, g, b


def cielab(rgb) -> np.ndarray:
    """CIELAB (L*, a*, b*) of sRGB 0-255 colours (..., 3), D65 white (IEC 61966-2-1, CIE 15)."""
    c = np.asarray(rgb, float) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    m = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
    xyz = lin @ m.T / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])], axis=-1)


def delta_e(a, b) -> float:
    """CIE76 colour difference of two sRGB 0-255 colours: the distance of their CIELAB points."""
    return float(np.linalg.norm(cielab(a) - cielab(b)))


def chroma(rgb) -> float:
    """CIELAB chroma sqrt(a*^2 + b*^2) of an sRGB 0-255 colour (0: a grey)."""
    _, a, b = cielab(rgb)
    return float(np.hypot(a, b))
