"""The page's live plots: one uPlot per quantity (hand position error, orientation error, how far a push moved
the elbow), each on its own axis, one line per arm in that arm's colour named by its controller's number (one
numbering: the label over the arm says the same), the newest values in the legend."""

from __future__ import annotations

import time

import numpy as np
import viser
import viser.uplot

from ..control.external import display, is_law
from ..record.compare import PALETTE

PLOTS = (("hand position error [mm]", "position_error", 1000.0), ("orientation error [deg]", "orientation_error", None),
         ("elbow moved by the push [mm]", "elbow_displacement", 1000.0))  # scoring.PushDisplacement
# A plot made anew is hidden at once and removed this long [s] after: viser drops a pending create and its remove
# together but not a pending update (data, visibility), which then reaches a page that lags as an update of a
# component it never had (measured in Chromium: a lesson's step changing the arms' number; 5 s was too short for a
# page software-rendered beside another test, which lagged up to 48 s)
RETIRE_AFTER = 60.0
ASPECT = 4.2  # width / height of a plot: two plots and the demo's controls on one 1366x768 screen
# A live plot's legend shows its newest sample: uPlot's cursor starts far right of the plot (so on every data push
# the legend reads the last index), and the plot area takes no pointer events, since a hover would move the cursor
# and leaving the plot would blank the legend ("--") until the chart is made anew.
LIVE_CURSOR = {"left": 100_000, "top": 0}
LIVE_LEGEND_CSS = ("<style>.uplot .u-over { pointer-events: none; } "
                   ".uplot .u-legend .u-value { font-size: 14px; font-weight: 600; color: #222; }</style>")


def arm_color(arm: int) -> tuple[int, int, int]:
    return PALETTE[arm % len(PALETTE)]


def series_name(controller) -> str:
    """A line's name: its controller's number (an own law's class name)."""
    return display(controller) if is_law(controller) else str(controller)


class LivePlots:
    def __init__(self, gui, arms: int, controllers=()):
        gui.add_html(LIVE_LEGEND_CSS)
        self.gui, self.arms = gui, arms
        self.names = tuple(series_name(c) for c in controllers) or tuple(str(i + 1) for i in range(arms))
        self.plots = [self._plot(title) for title, _, _ in PLOTS]
        self._t_last = -np.inf  # the newest time drawn
        self._retired: list = []  # (plot, when) made anew: removed RETIRE_AFTER later

    def _plot(self, title: str, order: float | None = None):
        return self.gui.add_uplot(
            data=tuple(np.zeros(2) for _ in range(self.arms + 1)), series=self._series(),
            scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(auto=True)},
            cursor=LIVE_CURSOR, title=title, aspect=ASPECT, order=order)

    def _anew(self) -> None:
        """Every plot made anew in its place: the lab's clock went back (a rebuild starts at t = 0) or the lines were
        renamed (a switch), and viser's client keeps a plot's x range relative to its last data, which either
        throws off the plot (measured in Chromium: an empty plot over t = 9.2-10 s at t = 304 s)."""
        now = time.monotonic()
        for i, ((title, _, _), plot) in enumerate(zip(PLOTS, self.plots)):
            order, visible = plot.order, plot.visible
            plot.visible = False
            self._retired.append((plot, now))
            self.plots[i] = self._plot(title, order)
            self.plots[i].visible = visible
        self._t_last = -np.inf

    def _series(self) -> tuple:
        return (viser.uplot.Series(label="t [s]"),) + tuple(
            viser.uplot.Series(label=name, stroke="#{:02x}{:02x}{:02x}".format(*arm_color(i)), width=2.0)
            for i, name in enumerate(self.names))

    def name(self, arms) -> None:
        """Each line named by its arm's controller now (after a switch, or a lesson's step of another number of
        arms), from the arms' Snapshots."""
        names = tuple(series_name(s.status.controller) for s in arms)
        if names != self.names:  # made anew: viser's client loses a live plot's x range when its series change
            self.names, self.arms = names, len(names)
            self._anew()

    def draw(self, arms) -> None:
        """The arms' histories (Snapshots) on the plots, on the first arm's sample times from the latest start of
        any arm's history (an arm that started over has no samples before it: nothing is drawn for it there, and
        the others are drawn from there too); the orientation plot only for an orientation task."""
        while self._retired and time.monotonic() - self._retired[0][1] > RETIRE_AFTER:
            self._retired.pop(0)[0].remove()
        self.name(arms)  # one plot anew for a rename and a clock gone back in the same frame
        if not all(len(s.history) > 1 for s in arms):
            return
        t = arms[0].history.t
        t = t[t >= max(s.history.t[0] for s in arms)]
        if len(t) < 2:
            return
        if t[-1] < self._t_last:
            self._anew()
        self._t_last = t[-1]
        for (_, name, scale), plot in zip(PLOTS, self.plots):
            lines = []
            for s in arms:
                y = np.interp(t, s.history.t, getattr(s.history, name))
                lines.append(scale * y if scale else np.degrees(2 * np.arcsin(np.clip(y, 0.0, 1.0))))
            plot.data = (t, *lines)
        orient = arms[0].status.orientation
        if self.plots[1].visible != orient:
            self.plots[1].visible = orient
