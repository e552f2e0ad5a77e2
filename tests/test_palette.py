"""One colour per controller (issue 40, item 3): the palette's eight are told apart and none is the pedestals' grey,
and every view reads the same colour for a controller whatever arm runs it: the lab's links and labels, the live
plots and leaderboard, and the recordings' compare view."""

import itertools

import numpy as np
import pytest

from opspace_lab.record import palette
from opspace_lab.record.compare import PALETTE as COMPARE_PALETTE
from opspace_lab.record.compare import controller_color as compare_color
from opspace_lab.record.palette import CONTROLLERS, LAWS, MIN_CHROMA, MIN_DELTA_E, PEDESTAL, controller_color, delta_e


def test_cielab_of_known_colours():
    """The conversion against CIELAB's own reference points (D65): white L* 100, black 0, sRGB red
    (53.24, 80.09, 67.20), a mid grey has no chroma."""
    np.testing.assert_allclose(palette.cielab((255, 255, 255)), (100.0, 0.0, 0.0), atol=0.05)
    np.testing.assert_allclose(palette.cielab((0, 0, 0)), (0.0, 0.0, 0.0), atol=1e-9)
    np.testing.assert_allclose(palette.cielab((255, 0, 0)), (53.24, 80.09, 67.20), atol=0.05)
    assert palette.chroma((128, 128, 128)) < 0.05
    assert delta_e((255, 255, 255), (0, 0, 0)) == pytest.approx(100.0, abs=0.05)


def test_the_eight_are_saturated_pairwise_distinct_and_none_is_the_pedestals_grey():
    """Every pair of the eight at least MIN_DELTA_E (CIE76) apart, each at least MIN_DELTA_E from the pedestal's grey
    and from white (a label's card), each of chroma at least MIN_CHROMA; the own laws' colours apart from them."""
    assert sorted(CONTROLLERS) == list(range(1, 9))
    pairs = {(a, b): delta_e(CONTROLLERS[a], CONTROLLERS[b]) for a, b in itertools.combinations(CONTROLLERS, 2)}
    worst = min(pairs, key=pairs.get)
    assert pairs[worst] >= MIN_DELTA_E, (worst, pairs[worst])
    for k, c in CONTROLLERS.items():
        assert delta_e(c, PEDESTAL) >= MIN_DELTA_E, k
        assert delta_e(c, (255, 255, 255)) >= 50.0, k  # readable on a label's white card (measured: 56.4, 6)
        assert palette.chroma(c) >= MIN_CHROMA, k
        for law in LAWS:
            assert delta_e(c, law) >= MIN_DELTA_E, (k, law)
    assert palette.chroma(PEDESTAL) < 5.0  # the pedestal is the grey the arms are not
    assert MIN_DELTA_E >= 20.0  # a difference seen at a glance (CIE76 2.3 is just noticeable)


def test_a_controller_has_one_colour_whatever_its_arm_and_an_own_law_a_stable_one():
    assert controller_color(5) == controller_color("5") == CONTROLLERS[5]
    assert controller_color("law:MyLaw") == controller_color("law:MyLaw") in LAWS
    assert controller_color(9) in LAWS  # a built-in beyond the paper's eight (tests/test_ninth_controller.py)
    with pytest.raises(ValueError, match="True"):
        controller_color(True)
    assert compare_color(5) == controller_color(5)  # compare reads the palette
    assert COMPARE_PALETTE[:8] == tuple(CONTROLLERS[k] for k in range(1, 9))


def test_the_lab_the_plots_and_the_leaderboard_colour_by_controller():
    """An arm's tint, label, plot line and leaderboard row follow its controller, not its place: a row of 1, 5, 6
    draws 5 in the eight-arm row's arm-5 colour; a switch recolours the arm."""
    from opspace_lab.server.panel import leaderboard
    from opspace_lab.server.plots import LivePlots, series_color
    from opspace_lab.server.scene import TINT, tint

    assert tint(5) == palette.lighten(CONTROLLERS[5], TINT)
    assert series_color(5) == CONTROLLERS[5]
    html = leaderboard(((1, 5, 0.001), (0, 1, 0.002)))
    assert "color:rgb({},{},{})".format(*CONTROLLERS[5]) in html and "color:rgb({},{},{})".format(*CONTROLLERS[1]) in html

    class Gui:
        def add_html(self, content):
            return type("Html", (), {"content": content})()

        def add_uplot(self, **kw):
            return type("Plot", (), dict(kw, visible=True, order=kw.get("order")))()

    plots = LivePlots(Gui(), 3, (1, 5, 6))
    strokes = [s["stroke"] for s in plots.plots[0].series[1:]]
    assert strokes == [palette.hex_color(CONTROLLERS[k]) for k in (1, 5, 6)]


def test_a_row_tints_and_labels_each_arm_in_its_controllers_colour_and_a_switch_recolours_it():
    """scene.ArmRow on a viser server (no browser): a lesson's row of 1, 5, 6 draws arm 2 (controller 5) in 5's
    colour, links and label; arm 1 switched to 6 is redrawn in 6's colour, label card and links."""
    import viser

    import opspace_lab as osl
    from opspace_lab.live import commands
    from opspace_lab.live.lab import Lab
    from opspace_lab.server.scene import ArmRow, instance_colors, tint
    from tests.support import Clock, free_port

    lab = Lab(osl.load_robot(), (1, 5, 6), recordings=None, clock=Clock())
    lab.tick(36)
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        row = ArmRow(server, [a.runner.sim for a in lab.arms], [1, 5, 6])
        assert [a.label.color for a in row.arms] == [CONTROLLERS[k] for k in (1, 5, 6)]
        link = next(iter(row.links.values()))
        want = np.concatenate([instance_colors(tint(k), 1) for k in (1, 5, 6)])
        np.testing.assert_array_equal(link.batched_colors, want)
        lab.post(commands.SetController(6, arm=0))
        lab.tick(36)
        row.update(lab.snapshot().arms)
        assert row.arms[0].label.color == CONTROLLERS[6] and row.arms[0].label.text.startswith("6 ")
        np.testing.assert_array_equal(link.batched_colors[0], instance_colors(tint(6), 1)[0])
    finally:
        server.stop()
