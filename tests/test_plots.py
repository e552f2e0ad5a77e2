"""Plots a room can read (issue 40, item 4), on synthetic histories: each plot's y axis from 0 and at least its
minimum span (hand error 1 mm, orientation 1 deg, elbow 5 mm), so a 0.007-0.06 mm ripple is drawn near the bottom
and never at full height; and after a push a readout per arm of
the peak hand error and elbow displacement it caused, which stays until the next push."""

from types import SimpleNamespace

import numpy as np
import pytest

from opspace_lab.control.tasks import get_task
from opspace_lab.live.scoring import SETTLE, History, PushDisplacement, PushPeaks
from opspace_lab.server.plots import PLOTS, LivePlots, readout, y_range

SPANS = {"position_error": 1.0, "orientation_error": 1.0, "elbow_displacement": 5.0}  # [mm], [deg], [mm]


class Gui:
    """viser's GUI as LivePlots uses it: handles that hold what was set."""

    def __init__(self):
        self.made = []

    def add_html(self, content):
        return SimpleNamespace(content=content)

    def add_uplot(self, **kw):
        plot = SimpleNamespace(visible=True, removed=False, **kw)
        plot.remove = lambda: setattr(plot, "removed", True)
        self.made.append(plot)
        return plot


def snap(controller, t, hand, elbow, push=None):
    """A Snapshot as the plots read it: status, history (metres), no twin."""
    h = History(t, hand, np.zeros_like(t), elbow, push)
    return SimpleNamespace(status=SimpleNamespace(controller=controller, orientation=False), history=h,
                           twin_gap=None)


def test_the_spans_are_the_stated_ones():
    assert {name: span for _, name, _, _, span in PLOTS} == SPANS


def test_each_y_range_starts_at_0_and_spans_at_least_its_span():
    assert y_range(5.0) == {"min": {"soft": 0.0, "mode": 1, "pad": 0.0}, "max": {"soft": 5.0, "mode": 1, "pad": 0.1}}
    with pytest.raises(ValueError, match="span"):
        y_range(0.0)


def test_a_ripple_is_drawn_near_the_bottom_and_a_push_makes_no_plot_anew():
    """The elbow's 0.007-0.06 mm ripple before a push: every plot's y range from 0 to at least its span (the elbow
    5 mm: the ripple at most 1.2 % of its height, the hand's 0.05 mm at most 5 % of 1 mm); a 37 mm push changes the
    data only (uPlot ranges over it): no plot made anew, no scale set anew (either lost a page's x range or legend)."""
    t = np.linspace(0.0, 10.0, 301)
    ripple = 1e-3 * (0.007 + 0.053 * (0.5 + 0.5 * np.sin(2 * np.pi * t)))  # [m]
    gui = Gui()
    plots = LivePlots(gui, 2, (1, 5))
    plots.draw([snap(1, t, 5e-5 * np.ones_like(t), ripple), snap(5, t, 5e-5 * np.ones_like(t), ripple)])
    hand, _, elbow = plots.plots
    assert elbow.scales["y"]["range"] == y_range(5.0) and hand.scales["y"]["range"] == y_range(1.0)
    assert [p.axes[1]["label"] for p in plots.plots] == ["mm", "deg", "mm"]  # the ticks' unit beside them
    assert max(np.max(y) for y in elbow.data[1:]) / 5.0 <= 0.012
    assert max(np.max(y) for y in hand.data[1:]) / 1.0 <= 0.05
    made = len(gui.made)
    pushed = ripple + 0.037 * np.exp(-((t - 8.0) / 0.3) ** 2)
    plots.draw([snap(1, t, 5e-5 * np.ones_like(t), ripple), snap(5, t, 2e-3 * np.ones_like(t), pushed)])
    assert len(gui.made) == made and plots.plots[2] is elbow and elbow.visible
    assert np.max(elbow.data[2]) == pytest.approx(37.0 + 1e3 * ripple[np.argmin(abs(t - 8.0))], rel=0.01)


def _push_run(starts, duration=0.5, rate=30.0, until=12.0):
    """PushDisplacement sampled on `hold` (the elbow's unpushed motion is rest) with pushes at `starts` [s]: the
    elbow moved 20 mm x (1 - exp) over each push and back after; the hand error 1 mm under a push, 0.1 mm else."""
    task = get_task("hold")
    d, rows = PushDisplacement(), []
    for t in np.arange(0.0, until, 1.0 / rate):
        on = any(s <= t < s + duration for s in starts)
        since = [t - s for s in starts if t >= s]
        dx = 0.02 * (1 - np.exp(-since[-1] / 0.2)) if since and since[-1] < duration else (
            0.02 * (1 - np.exp(-duration / 0.2)) * np.exp(-(since[-1] - duration) / 0.3) if since else 0.0)
        hand = 1e-3 if on else 1e-4
        rows.append((t, d.sample(t, np.array([dx, 0.0, 0.0]), on, task, 0.0, hand), hand))
        yield t, d, rows


def test_a_push_leaves_a_readout_of_its_peaks_until_the_next_push():
    """From its first sample under a force to SETTLE after its last: the peak hand error and the elbow's peak
    displacement, final after that, kept through quiet seconds, replaced at the next push; a change clears it."""
    peaks_seen = {}
    for t, d, rows in _push_run([2.0, 8.0]):
        if abs(t - 5.0) < 1e-6 or abs(t - 7.9) < 0.02:
            peaks_seen[round(t, 1)] = d.peaks
    first = peaks_seen[5.0]
    a = np.array(rows)
    window = (a[:, 0] >= 2.0) & (a[:, 0] <= 2.5 + SETTLE)
    assert first is not None and first.done and first.t == pytest.approx(2.0, abs=1 / 30)
    assert first.elbow == pytest.approx(a[window, 1].max()) and first.hand == pytest.approx(1e-3)
    assert first.elbow > 0.017  # 20 mm x (1 - e^-2.5)
    assert peaks_seen[7.9] == first  # kept, unchanged, until the next push
    last = d.peaks
    assert last.t == pytest.approx(8.0, abs=1 / 30) and last.done
    d.changed()
    assert d.peaks is None  # another law's answer: not shown under the new one


def test_the_readout_names_each_arm_by_its_controller_with_its_peaks_in_mm():
    t = np.linspace(0.0, 1.0, 31)
    zero = np.zeros_like(t)
    assert readout([snap(1, t, zero, zero), snap(5, t, zero, zero)]) == ""  # before any push: nothing
    arms = [snap(1, t, zero, zero, PushPeaks(9.0, 0.00041, 0.0123, True)), snap(5, t, zero, zero),
            snap("law:My<b>", t, zero, zero, PushPeaks(9.0, 0.0021, 0.0381))]
    text = readout(arms)
    assert "t = 9.0 s" in text and "0.41 / 12.3" in text and "2.1 / 38.1" in text
    assert "&#9632; 5</b> -" in text  # an arm with no push since its change
    assert "My&lt;b&gt;" in text and "<b>" not in text.replace("<b style", "")  # a law's name is text
    gui = Gui()
    plots = LivePlots(gui, 3, (1, 5, "law:My<b>"))
    plots.draw(arms)
    assert plots.readout.content == text
