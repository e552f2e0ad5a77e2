"""The page's live plots: one uPlot per quantity (hand position error, orientation error, how far a push moved
the elbow), each on its own axis, one line per arm in its controller's colour (record.palette: the same controller
the same colour in every view) named by its controller's number (one numbering: the label over the arm says the
same), the newest values in the legend.

Readable from the back of a room: each plot's y axis runs from 0 to a round top (top_of: 1, 2 or 5 times a power
of ten) at least its MIN_SPAN, ticked at 0 and the top, the top's number with its unit ("5 mm"), so a
0.05 mm ripple is drawn as the flat line it is and a push's size is read off the axis; and under the plots, after
each push or drag, a readout per arm of the peak hand error and the peak elbow displacement it caused
(scoring.PushPeaks), which stays until the next push.

A new top makes the plots anew (as a rename does: _anew), their y scale fixed at (0, top) from their start: a
plot's scale or axes set anew throws off viser's client's x range (measured in Chromium: a 1 s window near t = 1 s
at t = 100 s); the round tops change a few times a push (its rise and its leaving the plots' 10 s)."""

from __future__ import annotations

import html
import math
import time

import numpy as np
import viser
import viser.uplot

from ..control.external import display, is_law
from ..record.palette import controller_color, hex_color

# (title, History field, scale to the plotted unit (None: |e_o| to degrees), unit, MIN_SPAN: the least top)
PLOTS = (("hand position error [mm]", "position_error", 1000.0, "mm", 1.0),
         ("orientation error [deg]", "orientation_error", None, "deg", 1.0),
         ("elbow moved by the push [mm]", "elbow_displacement", 1000.0, "mm", 5.0))  # scoring.PushDisplacement
TWIN_TITLE = "elbow's distance from its twin [mm]"  # the elbow plot while the ghost twins are on (live/twin.py)
HEADROOM = 1.1  # the top is at least this much over the largest value drawn
FALL = 0.8  # a top comes down only with the lines this far under the lower one (next_top)
PADDING = (8, 24, 0, 0)  # [px] uPlot's padding (top, right, bottom, left): room for the top tick's number
AXIS_WIDTH = 62  # [px] the y axis's values ("12.5 mm" in 12 px type)
# A plot made anew is hidden at once and removed this long [s] after: viser drops a pending create and its remove
# together but not a pending update (data, visibility), which then reaches a page that lags as an update of a
# component it never had (measured in Chromium: a lesson's step changing the arms' number; 5 s was too short for a
# page software-rendered beside another test, which lagged up to 48 s)
RETIRE_AFTER = 60.0
ASPECT = 4.2  # width / height of a plot: two plots and the demo's controls on one 1366x768 screen (4.8 left a
#              plot area 15 px tall with eight arms' two-line legends: measured in Chromium)
# A live plot's legend shows its newest sample: uPlot's cursor starts far right of the plot (so on every data push
# the legend reads the last index), and the plot area takes no pointer events, since a hover would move the cursor
# and leaving the plot would blank the legend ("--") until the chart is made anew.
LIVE_CURSOR = {"left": 100_000, "top": 0}
LIVE_LEGEND_CSS = ("<style>.uplot .u-over { pointer-events: none; } "
                   ".uplot .u-legend .u-value { font-size: 14px; font-weight: 600; color: #222; }</style>")


def series_color(controller) -> tuple[int, int, int]:
    """A line's colour: its controller's (record.palette), whichever arm runs it."""
    return controller_color(controller)


def top_of(peak: float, span: float) -> float:
    """The y axis's top: the least of 1, 2, 5 x 10^k at or above HEADROOM x peak and at or above span (> 0)."""
    if not span > 0:
        raise ValueError(f"span must be > 0, got {span!r}")
    need = max(HEADROOM * float(peak), float(span)) if np.isfinite(peak) else float(span)
    k = math.floor(math.log10(need))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10.0 ** k >= need * (1 - 1e-12):
            return float(m * 10.0 ** k)
    return float(10.0 ** (k + 1))  # (not reached: 10 x 10^k >= need)


def next_top(top: float, peak: float, span: float) -> float:
    """The top after `top` for lines of largest value `peak`: up to top_of as soon as HEADROOM x peak passes it; down
    only once HEADROOM x peak is below FALL of the lower top (no top flickering between two at a boundary)."""
    new = top_of(peak, span)
    return new if new > top or (new < top and HEADROOM * peak <= FALL * new) else top


def number(v: float) -> str:
    """A tick's or readout's number: at most three significant digits, no trailing zeros ("0.05", "2.5", "100")."""
    return f"{v:.3g}"


def y_axis(top: float, unit: str) -> tuple:
    """uPlot's axes (x, y) for a y axis from 0 to `top`: ticks at 0 and the top, the top's number with its unit (a
    plot area about 30 px tall at 1366x768 holds two labels of 12 px type, not three)."""
    return ({}, {"size": AXIS_WIDTH, "splits": (0.0, top), "values": ("0", f"{number(top)} {unit}")})


def readout(arms) -> str:
    """HTML under the plots: per arm, the peak hand error and elbow displacement of its latest push or drag (its
    Snapshot's history.push: scoring.PushPeaks), in its controller's colour; "" before any push."""
    peaks = [(s.status.controller, s.history.push) for s in arms]
    if not any(p is not None for _, p in peaks):
        return ""
    t = max(p.t for _, p in peaks if p is not None)
    cells = []
    for c, p in peaks:
        value = "-" if p is None else f"{number(1000 * p.hand)} / {number(1000 * p.elbow)}"
        name = html.escape(series_name(c))
        cells.append(f'<span style="white-space:nowrap"><b style="color:{hex_color(series_color(c))}">&#9632; '
                     f'{name}</b> {value}</span>')
    return (f'<div class="opspace-readout" style="font-size:12px;line-height:1.3;padding:0 10px">Push at t = {t:.1f}'
            ' s, peak hand error / elbow moved [mm]: ' + " &nbsp;".join(cells) + "</div>")


def series_name(controller) -> str:
    """A line's name: its controller's number (an own law's class name)."""
    return display(controller) if is_law(controller) else str(controller)


class LivePlots:
    def __init__(self, gui, arms: int, controllers=()):
        gui.add_html(LIVE_LEGEND_CSS)
        self.gui, self.arms = gui, arms
        self.controllers = tuple(controllers) or tuple(range(1, arms + 1))
        self.names = tuple(series_name(c) for c in self.controllers)
        self.tops = [span for *_, span in PLOTS]  # each plot's y axis top, as drawn (top_of)
        self.plots = [self._plot(i) for i in range(len(PLOTS))]
        self.readout = gui.add_html("")  # under the plots: the latest push's peaks (readout)
        self._t_last = -np.inf  # the newest time drawn
        self._retired: list = []  # (plot, when) made anew: removed RETIRE_AFTER later

    def _plot(self, i: int, order: float | None = None, title: str | None = None):
        unit, top, title = PLOTS[i][3], self.tops[i], title or PLOTS[i][0]
        return self.gui.add_uplot(
            data=tuple(np.zeros(2) for _ in range(self.arms + 1)), series=self._series(),
            scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(auto=False, range=(0, top))},
            axes=y_axis(top, unit), cursor=LIVE_CURSOR, title=title, aspect=ASPECT, padding=PADDING, order=order)

    def _anew(self) -> None:
        """Every plot made anew in its place: the lab's clock went back (a rebuild starts at t = 0) or the lines were
        renamed (a switch), and viser's client keeps a plot's x range relative to its last data, which either
        throws off the plot (measured in Chromium: an empty plot over t = 9.2-10 s at t = 304 s)."""
        now = time.monotonic()
        for i, plot in enumerate(self.plots):
            order, visible = plot.order, plot.visible
            plot.visible = False
            self._retired.append((plot, now))
            self.plots[i] = self._plot(i, order, plot.title)
            self.plots[i].visible = visible
        self._t_last = -np.inf

    def _series(self) -> tuple:
        return (viser.uplot.Series(label="t [s]"),) + tuple(
            viser.uplot.Series(label=name, stroke=hex_color(series_color(c)), width=2.0)
            for c, name in zip(self.controllers, self.names))

    def name(self, arms) -> None:
        """Each line named and coloured by its arm's controller now (after a switch, or a lesson's step of another
        number of arms), from the arms' Snapshots."""
        controllers = tuple(s.status.controller for s in arms)
        if controllers != self.controllers:  # made anew: viser's client loses a live plot's x range when its
            self.controllers, self.arms = controllers, len(controllers)  # series change
            self.names = tuple(series_name(c) for c in controllers)
            self._anew()

    def _rescale(self, drawn) -> None:
        """Each plot's top to what its lines (drawn: one tuple of lines per plot) need (next_top); where one
        changes, the plots made anew with it."""
        tops = [next_top(top, max((float(np.max(y)) for y in lines if len(y)), default=0.0), plot[4])
                for top, plot, lines in zip(self.tops, PLOTS, drawn)]
        if tops != self.tops:
            self.tops = tops
            self._anew()

    def draw(self, arms) -> None:
        """The arms' histories (Snapshots) on the plots, on the first arm's sample times from the latest start of
        any arm's history (an arm that started over has no samples before it: nothing is drawn for it there, and
        the others are drawn from there too); the orientation plot only for an orientation task; the readout of
        the latest push under them."""
        while self._retired and time.monotonic() - self._retired[0][1] > RETIRE_AFTER:
            self._retired.pop(0)[0].remove()
        self.name(arms)  # one plot anew for a rename and a clock gone back in the same frame
        text = readout(arms)
        if self.readout is not None and text != self.readout.content:
            self.readout.content = text
        if not all(len(s.history) > 1 for s in arms):
            return
        t = arms[0].history.t
        t = t[t >= max(s.history.t[0] for s in arms)]
        if len(t) < 2:
            return
        if t[-1] < self._t_last:
            self._anew()
        self._t_last = t[-1]
        drawn = []
        for _, name, scale, _, _ in PLOTS:
            lines = []
            for s in arms:
                gap = s.twin_gap if name == "elbow_displacement" else None  # (2, H): the twin's, while it is on
                y = (np.interp(t, *gap) if gap is not None and gap.shape[1] else
                     np.interp(t, s.history.t, getattr(s.history, name)))
                lines.append(scale * y if scale else np.degrees(2 * np.arcsin(np.clip(y, 0.0, 1.0))))
            drawn.append(lines)
        self._rescale(drawn)
        for plot, lines in zip(self.plots, drawn):
            plot.data = (t, *lines)
        title = TWIN_TITLE if any(s.twin_gap is not None for s in arms) else PLOTS[2][0]
        if self.plots[2].title != title:
            self.plots[2].title = title
        orient = arms[0].status.orientation
        if self.plots[1].visible != orient:
            self.plots[1].visible = orient
