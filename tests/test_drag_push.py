"""A casual drag gives a push of the paper's size (issue 40, item 3): a 50 px drag on the elbow, scaled as the page
scales it (server.pointer: 2/3 mm of spring a pixel, 0.2 N at the default 300 N/m), pulls about the lab's 10 N
elbow push (plant.presets.PUSH, the paper's Extension 5) on a headless Lab of controllers 1 and 5 on the slow
figure 8 (ideal plant, mirrored: the same force on both). What the README's first "try this" says is measured here:
under 5 the elbow gives way, 3x or more as far as under 1 (2-8 cm against 4-9 mm), the hand is knocked off the
figure 8 too (5's null-space torque leaks into the task, eq. (48): 1-6 cm) and is back on it within a second of
the release, where it tracks as before."""

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.live import commands
from opspace_lab.live.arm import ArmSettings
from opspace_lab.live.lab import Lab
from opspace_lab.server.controls import BY_KEY
from opspace_lab.server.panel import INTRO
from opspace_lab.server.pointer import DEFAULT_STIFFNESS, M_PER_PX, N_PER_PX
from tests.support import Clock

PIXELS = 50.0
QUIET = 14.0  # [s] a whole quiet cycle of the slow figure 8 seen before the drag (scoring.PushDisplacement)
HOLD = 1.0  # [s] the drag held
AFTER = 4.0  # [s] watched after the drag began


def test_the_pixel_is_stated_against_the_labs_own_default_stiffness():
    assert ArmSettings().drag_stiffness == DEFAULT_STIFFNESS == BY_KEY["drag_k"].initial == 300.0
    assert PIXELS * N_PER_PX == pytest.approx(10.0)  # the lab's elbow push
    push = osl.load_robot().push_force
    assert np.linalg.norm(push) == pytest.approx(10.0)
    assert "a pixel of drag pulls 0.2 N at 300 N/m, 50 px the 10 N" in INTRO  # the panel's help line says so


def _drag(direction) -> dict:
    lab = Lab(osl.load_robot(), (1, 5), recordings=None, clock=Clock())
    while lab.t < QUIET:
        lab.tick(108)
    before = [float(s.history.position_error.max()) for s in lab.snapshot().arms]  # the last 10 s's tracking
    sim = lab.arms[0].runner.sim
    grab = sim.data.xpos[sim.model.body("R_EB").id].copy()  # the elbow joint
    pointer = grab + PIXELS * M_PER_PX * np.asarray(direction, float)  # the pointer chain: test_classroom
    lab.post(commands.DragStart(1, "R_EB", tuple(grab), tuple(pointer), 0))
    t0, force = lab.t, 0.0
    while lab.t < t0 + HOLD:
        lab.tick(36)
        force = max(force, float(np.linalg.norm(sim.push_state()[0])))
    lab.post(commands.DragEnd(1))
    released = lab.t
    while lab.t < t0 + AFTER:
        lab.tick(108)
    out = {"force": force}
    for c, before_c, s in zip((1, 5), before, lab.snapshot().arms):
        h = s.history
        out[c] = {"hand": h.push.hand, "elbow": h.push.elbow, "before": before_c,
                  "later": float(h.position_error[h.t > released + 1.0].max())}
    return out


@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (-1.0, 0.0, 0.0)], ids=["push_direction", "against_it"])
def test_a_50_px_drag_on_the_elbow_is_the_labs_push_and_does_what_the_readme_says(direction):
    """Measured (ideal, seed-free): +x, the push's direction: 12.7 N peak; 1: elbow 6.4 mm, hand 5.4 mm; 5: elbow
    33.9 mm, hand 16.3 mm. -x: 16.2 N peak; 1: 8.0 and 7.7 mm; 5: 71.2 and 54.0 mm. Back within 2 mm of the
    tracking before (0.08 mm under 1, 2.7 under 5) 0.3-0.5 s after the release. The spring's stretch pulls 10 N;
    its damping (2 sqrt(k x 1 kg) N s/m, live.arm) adds up to 6 N as the elbow moves along the figure 8."""
    m = _drag(direction)
    assert 8.0 <= m["force"] <= 20.0, m  # 10 N of stretch, 13-16 N with the spring's damping as the link moves
    one, five = m[1], m[5]
    assert one["elbow"] <= 0.010 and one["hand"] <= 0.010, one  # 1: stiff, the elbow springs back
    assert 0.020 <= five["elbow"] <= 0.080 and five["elbow"] >= 3 * one["elbow"], (one, five)  # 5 gives way
    assert five["hand"] <= 0.060, five  # knocked off by centimetres, not decimetres
    for c in (1, 5):
        assert m[c]["later"] <= m[c]["before"] + 0.002, (c, m[c])  # back on the figure 8 a second after
