"""The page's live plots: one uPlot per quantity (hand position error, orientation error, how far a push moved
the elbow), each on its own axis, one line per arm in its controller's colour (record.palette: the same controller
the same colour in every view) named by its controller's number (one numbering: the label over the arm says the
same), the newest values in the legend.

Readable from the back of a room: each plot's y axis runs from 0 and spans at least its span (PLOTS' last column;
uPlot's own range config, y_range: a soft maximum), so a 0.05 mm ripple is drawn as the flat line it is, and a
push's size is read off uPlot's numbered ticks, labelled with their unit (y_axis); and under the plots, after each
push or drag, a readout per arm of the peak hand error and the peak elbow displacement it caused
(scoring.PushPeaks), which stays until the next push.

The range is fixed at the plot's creation and uPlot scales within it from the data: a plot's scale or axes set
anew throws off viser's client's x range (measured in Chromium: a 1 s window near t = 1 s at t = 100 s), and a plot
made anew for a new top while a page was still loading left that page's legend frozen (tests/test_browser.py:
t = 1.782 s read at t = 116 s)"""

from __future__ import annotations

import html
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
PAD = 0.1  # uPlot's padding of the range over the largest value drawn (a share of it)
# A plot made anew is hidden at once and removed this long [s] after: viser drops a pending create and its remove
# together but not a pending update (data, visibility), which then reaches a page that lags as an update of a
# component it never had (measured in Chromium: a lesson's step changing the arms' number; 5 s was too short for a
# page software-rendered beside another test, which lagged up to 48 s)
RETIRE_AFTER = 60.0
ASPECT = 4.5  # width / height of a plot: two plots, the push's readout and the demo's controls on one 1366x768
#              screen (4.2 put Push 19 px below it once the readout showed; 4.8 left a plot area 15 px tall with
#              eight arms' two-line legends: measured in Chromium)
# A live plot's legend shows its newest sample: uPlot's cursor starts far right of the plot (so on every data push
# the legend reads the last index), and the plot area takes no pointer events, since a hover would move the cursor
# and leaving the plot would blank the legend ("--") until the chart is made anew.
LIVE_CURSOR = {"left": 100_000, "top": 0}
LIVE_LEGEND_CSS = ("<style>.uplot .u-over { pointer-events: none; } "
                   ".uplot .u-legend .u-value { font-size: 14px; font-weight: 600; color: #222; }</style>")


def series_color(controller) -> tuple[int, int, int]:
    """A line's colour: its controller's (record.palette), whichever arm runs it."""
    return controller_color(controller)


def y_range(span: float) -> dict:
    """uPlot's y range config: from 0 (a soft minimum, always taken), to the larger of `span` and the largest value
    drawn plus PAD (a soft maximum, always taken: uPlot's mode 1)."""
    if not span > 0:
        raise ValueError(f"span must be > 0, got {span!r}")
    return {"min": {"soft": 0.0, "mode": 1, "pad": 0.0}, "max": {"soft": float(span), "mode": 1, "pad": PAD}}


# The y ticks: steps of 1, 2, 2.5 and 5 times a power of ten (each span among them), at least Y_TICK_SPACE apart, so
# that the highest number is at least half the plot's top whatever the data (no two steps more than 2x apart, and a
# plot area at least 2 * Y_TICK_SPACE tall: about 20 px at 1366x768 with eight arms), and the span itself at the
# top while nothing exceeds it. uPlot's default (1-2-5 steps, 30 px apart) numbered only the 0 of a 1 mm plot, and
# only the 0 of the elbow's after a 48 mm push (measured in Chromium).
Y_STEPS = tuple(m * 10.0**e for e in range(-2, 4) for m in (1.0, 2.0, 2.5, 5.0))
Y_TICK_SPACE = 10  # [px] the least distance between two y ticks (uPlot's axis space)
PADDING = (10, 12, 0, 0)  # [px] top, right, bottom, left around a plot: the top tick's number drawn whole


def y_axis(unit: str) -> tuple:
    """uPlot's axes: x as uPlot draws it; y numbered at Y_STEPS, its numbers labelled with their unit beside them
    (uPlot's axis label, 14 px across: "5" read beside "mm" from the back of a room, not only in the title)."""
    return ({}, {"label": unit, "labelSize": 14, "labelGap": 0, "space": Y_TICK_SPACE, "incrs": Y_STEPS,
                 "font": "11px system-ui, sans-serif"})  # a point under uPlot's 12 px: two numbers 10 px apart


def number(v: float) -> str:
    """A readout's number: at most three significant digits, no trailing zeros ("0.05", "2.5", "100")."""
    return f"{v:.3g}"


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
    return (f'<div class="opspace-readout" style="font-size:11px;line-height:1.15;padding:0 10px">Push at t = {t:.1f}'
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
        self.plots = [self._plot(i) for i in range(len(PLOTS))]
        self.readout = gui.add_html("")  # under the plots: the latest push's peaks (readout)
        self._t_last = -np.inf  # the newest time drawn
        self._retired: list = []  # (plot, when) made anew: removed RETIRE_AFTER later

    def _plot(self, i: int, order: float | None = None, title: str | None = None):
        return self.gui.add_uplot(
            data=tuple(np.zeros(2) for _ in range(self.arms + 1)), series=self._series(),
            scales={"x": viser.uplot.Scale(time=False, auto=True),
                    "y": viser.uplot.Scale(auto=True, range=y_range(PLOTS[i][4]))},
            axes=y_axis(PLOTS[i][3]), cursor=LIVE_CURSOR, title=title or PLOTS[i][0], aspect=ASPECT, order=order,
            padding=PADDING)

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
        for plot, lines in zip(self.plots, drawn):
            plot.data = (t, *lines)
        title = TWIN_TITLE if any(s.twin_gap is not None for s in arms) else PLOTS[2][0]
        if self.plots[2].title != title:
            self.plots[2].title = title
        orient = arms[0].status.orientation
        if self.plots[1].visible != orient:
            self.plots[1].visible = orient
