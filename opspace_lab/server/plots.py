"""The page's live plots: one uPlot per quantity (hand position error, orientation error, elbow displacement),
each on its own axis, one line per arm in that arm's colour, the newest values in the legend."""

from __future__ import annotations

import numpy as np
import viser
import viser.uplot

from ..record.compare import PALETTE

PLOTS = (("hand position error [mm]", "position_error", 1000.0), ("orientation error [deg]", "orientation_error", None),
         ("elbow displacement [mm] from the start of this task cycle", "elbow_displacement", 1000.0))
# A live plot's legend shows its newest sample: uPlot's cursor starts far right of the plot (so on every data push
# the legend reads the last index), and the plot area takes no pointer events, since a hover would move the cursor
# and leaving the plot would blank the legend ("--") until the chart is made anew.
LIVE_CURSOR = {"left": 100_000, "top": 0}
LIVE_LEGEND_CSS = ("<style>.uplot .u-over { pointer-events: none; } "
                   ".uplot .u-legend .u-value { font-size: 15px; font-weight: 600; color: #222; }</style>")


def arm_color(arm: int) -> tuple[int, int, int]:
    return PALETTE[arm % len(PALETTE)]


class LivePlots:
    def __init__(self, gui, arms: int):
        gui.add_html(LIVE_LEGEND_CSS)
        self.plots = []
        for title, _, _ in PLOTS:
            series = (viser.uplot.Series(label="t [s]"),) + tuple(
                viser.uplot.Series(label=f"arm {i + 1}", stroke="#%02x%02x%02x" % arm_color(i), width=2.0)
                for i in range(arms))
            self.plots.append(gui.add_uplot(
                data=tuple(np.zeros(2) for _ in range(arms + 1)), series=series,
                scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(auto=True)},
                cursor=LIVE_CURSOR, title=title, aspect=3.0))

    def draw(self, arms) -> None:
        """The arms' histories (Snapshots) on the plots, on the first arm's sample times; the orientation plot
        only for an orientation task."""
        if not all(len(s.history) > 1 for s in arms):
            return
        t = arms[0].history.t
        for (_, name, scale), plot in zip(PLOTS, self.plots):
            lines = []
            for s in arms:
                y = np.interp(t, s.history.t, getattr(s.history, name))
                lines.append(scale * y if scale else np.degrees(2 * np.arcsin(np.clip(y, 0.0, 1.0))))
            plot.data = (t, *lines)
        orient = arms[0].status["orientation"]
        if self.plots[1].visible != orient:
            self.plots[1].visible = orient
