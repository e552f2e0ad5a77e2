"""Recordings at class scale (issue 43): what a live segment holds and at which rates, and the compare view a
lecturer reads after an eight-arm session (one colour per controller, the lab's; one error plot per controller;
the pushes marked), read back from the files and, in rerun's web viewer, looked at in Chromium at 1366x768."""

import io
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.live import commands
from opspace_lab.live.lab import Lab
from opspace_lab.record.compare import PLOT_POINTS, compare, controller_color, envelope
from opspace_lab.record.reader import NORM, read_recording
from tests.support import Clock, merged_series, rerun_web, tick

CHROMIUM = "/usr/bin/chromium"
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"
PUSH_AT = 1.5  # [s] sim time of the push on every arm


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """An eight-arm live session (`serve --controllers all`): a push on every arm at 1.5 s, then arm 8 switched
    to controller 6 (nine segments), and its compare: (segment files, merged file)."""
    root = tmp_path_factory.mktemp("class")
    clock = Clock()
    lab = Lab(osl.load_robot(), "all", recordings=root / "rec", clock=clock)
    tick(lab, clock, PUSH_AT)
    lab.post(commands.Push(arm=commands.EVERY_ARM))
    tick(lab, clock, 1.5)
    lab.post(commands.SelectArm(7))
    lab.post(commands.SetController(6, arm=7))
    tick(lab, clock, 1.0)
    lab.stop()
    files = sorted(lab.session.dir.glob("*.rrd"))
    out = root / "compare.rrd"
    compare([lab.session.dir], out)
    return files, out


def _views(path):
    from rerun.chunk import RrdReader

    from opspace_lab.record.reader import _views

    reader = RrdReader(str(path))
    return _views(reader, reader.blueprints()[0])


def test_a_live_segment_holds_its_errors_at_the_control_rate_its_series_at_theirs_and_its_push():
    """A live segment read back: its settings declare the rates, and its rows are at them (the errors every
    control step, joints and hand at the series rate, link poses at the pose rate); the push is an event at its
    sim time, and its force rows begin there."""
    root = Path(__import__("tempfile").mkdtemp())
    try:
        clock = Clock()
        lab = Lab(osl.load_robot(), 1, recordings=root, clock=clock)
        tick(lab, clock, 1.0)
        lab.post(commands.Push(arm=0))
        tick(lab, clock, 1.0)
        lab.stop()
        (f,) = sorted(lab.session.dir.glob("*.rrd"))
        rec = read_recording(f, entities=("/errors/position", "/joints/q", "/hand/position", "/perturbation/force",
                                          "/world/arm/R_EB"))
        rates = rec.settings["series_rates"]
        for entity, rate in (("/errors/position", rates["errors"]), ("/joints/q", rates["joints, hand, nullspace"]),
                             ("/hand/position", rates["joints, hand, nullspace"])):
            t = rec.series[entity][0]
            assert len(t) > 10 and np.allclose(np.diff(t), 1.0 / rate, atol=1e-6), (entity, rate, np.diff(t)[:5])
        assert rates["errors"] == rec.settings["control_rate"]
        pushes = [t for t, _, text in rec.events if str(text).startswith("push start")]
        assert len(pushes) == 1 and abs(pushes[0] - 1.0) < 0.1 + 1e-9, rec.events
        tf = rec.series["/perturbation/force"][0]
        assert abs(tf[0] - pushes[0]) < 2.0 / rates["errors"], (tf[0], pushes[0])
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_compare_colours_each_run_by_its_controller_as_the_lab_colours_its_arm(session):
    """In the merged file each line has its controller's colour: the colour the lab gives the arm that runs that
    controller in the eight-arm row (arm k, controller k), so controller 6 on arm 8 after the switch is drawn in
    arm 6's colour, not in a colour of its run's index."""
    from opspace_lab.server.plots import series_color

    files, out = session
    _, styles = merged_series(out)
    controllers = [read_recording(f, entities=(), views=False).settings["controller"] for f in files]
    assert controllers == [1, 2, 3, 4, 5, 6, 7, 8, 6]
    for i, c in enumerate(controllers):
        rgba = styles[f"/position_error/run{i:02d}"][1]  # 0xRRGGBBAA
        colour = (rgba >> 24 & 255, rgba >> 16 & 255, rgba >> 8 & 255)
        assert colour == controller_color(c) == series_color(c), (i, c, colour)
    assert len({controller_color(c) for c in range(1, 9)}) == 8  # eight controllers, eight colours


def test_compare_of_eight_controllers_gives_one_error_plot_each_with_the_pushes_marked(session):
    """Eight controllers: one position-error plot per controller (its runs, both of controller 6's segments in
    its plot), each titled by its controller and listing the push mark; the push is marked once at 1.5 s."""
    files, out = session
    plots = [name for kind, name, origin in _views(out) if kind == "TimeSeries" and origin == "/position_error"]
    names = {1: "velocity_integrated", 6: "gauss", 8: "dyn_decoupling_m"}
    assert len(plots) == 8, plots
    for k, name in names.items():
        assert f"c{k} {name}: |p_d - p| [mm]" in plots, plots
    series, _ = merged_series(out)
    assert np.allclose(series["/position_error/push"][0], [PUSH_AT])


def test_the_merged_errors_are_a_screens_envelope_that_keeps_every_peak(session):
    """Each run's error line in the merged file is at most PLOT_POINTS samples (a screen's worth, not the control
    rate's), of the recording's own samples, and keeps the run's largest error exactly (the push's peak)."""
    files, out = session
    series, _ = merged_series(out)
    for i, f in enumerate(files):
        rec = read_recording(f, entities=("/errors/position",), views=False, norms_only=True)
        t, v = rec.series["/errors/position"]
        mt, mm = series[f"/position_error/run{i:02d}"]
        assert len(mt) <= PLOT_POINTS + 4
        assert np.isclose(mm.max(), 1e3 * v[:, NORM].max(), rtol=1e-12)
        assert np.all(np.isin(np.round(mt + rec.t_origin, 6), np.round(t, 6)))


def test_envelope_keeps_each_bins_extremes_in_time_order():
    """envelope: a long series becomes at most `points` of its own samples, in time order, with its first,
    last, largest and smallest; a short one is kept whole."""
    rng = np.random.default_rng(1)
    t = np.arange(100_003) / 1080.0
    y = rng.normal(size=len(t))
    y[77_777] = 50.0
    et, ey = envelope(t, y, 1000)
    assert len(et) <= 1004 and np.all(np.diff(et) > 0)
    assert et[0] == t[0] and et[-1] == t[-1] and ey.max() == 50.0 and ey.min() == y.min()
    idx = np.searchsorted(t, et)
    assert np.array_equal(y[idx], ey)
    short = envelope(t[:500], y[:500], 1000)
    assert np.array_equal(short[1], y[:500])


# -- rerun's web viewer, in Chromium ------------------------------------------------------------------------


def _colour_pixels(img: np.ndarray, colour, box) -> int:
    x0, y0, x1, y1 = box
    return int((np.abs(img[y0:y1, x0:x1] - np.array(colour)).sum(axis=2) < 60).sum())


@pytest.mark.skipif(not (shutil.which(CHROMIUM) and __import__("importlib").util.find_spec("playwright")),
                    reason=f"no {CHROMIUM} or playwright here (CI installs both)")
def test_the_compare_view_at_1366x768_shows_each_controller_in_its_plot_and_colour(session, spawn):
    """rerun's web viewer on the eight-arm compare at 1366x768: each of the grid's eight plots (two columns,
    four rows, the right 3/5 of the window) draws a line in its controller's colour, and none of the other
    controllers' colours (the lines do not tangle); the screenshot is kept in test-artifacts/ to be looked at."""
    from PIL import Image
    from playwright.sync_api import sync_playwright

    _, out = session
    url = rerun_web(spawn, out)
    w, h = 1366, 768
    x0, y0, y1 = int(0.4 * w) + 4, 60, h - 40
    dx, dy = (w - x0) // 2, (y1 - y0) // 4
    cells = [(x0 + c * dx, y0 + r * dy, x0 + (c + 1) * dx - 90, y0 + (r + 1) * dy - 10)  # less the legend
             for r in range(4) for c in range(2)]

    def counts(png):
        img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
        return [[_colour_pixels(img, controller_color(k), box) for k in range(1, 9)] for box in cells]

    def shown(png):
        return all(row[k] > 60 for k, row in enumerate(counts(png)) if k != 7)

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=[
            "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--no-first-run"])
        try:
            page = browser.new_page(viewport={"width": w, "height": h})
            page.goto(url)
            deadline = time.monotonic() + 240
            while not shown(png := page.screenshot()) and time.monotonic() < deadline:
                page.wait_for_timeout(1000)
        finally:
            browser.close()
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / "compare_eight_controllers_1366x768.png").write_bytes(png)
    found = counts(png)
    grey = 7  # controller 8's colour, the lab's eighth (127, 127, 127), is also the grey of the axes and ticks:
    #           its line is what its plot has more of than any other plot
    for k, row in enumerate(found):
        if k == grey:
            base = max(other[grey] for other in found[:grey])
            assert row[k] > base + 60, f"plot of c8: grey pixels {row[k]}, in the other plots at most {base}"
            continue
        assert row[k] > 60, f"plot of c{k + 1}: pixels of each controller's colour {row}"
        others = [n for j, n in enumerate(row) if j not in (k, grey)]
        assert max(others) < row[k] / 4, f"plot of c{k + 1}: other controllers' colours drawn there {row}"


def test_compare_reads_a_file_in_one_pass_what_the_two_pass_reader_reads(session):
    """read_recording(one_pass=True), what compare reads each file with, gives the same series (times, values,
    the errors' wall clock), events and RMS errors as the two-pass reader; read_settings, the file's start alone,
    the same settings."""
    from opspace_lab.record.reader import METRICS, read_settings

    files, _ = session
    for f in (files[0], files[-1]):
        entities = METRICS + ("/hand/position", "/world/target_path", "/joints/q")
        for kw in ({"norms_only": True}, {"wall": True}):
            a = read_recording(f, entities=entities, **kw)
            b = read_recording(f, entities=entities, one_pass=True, **kw)
            assert a.series.keys() == b.series.keys() and len(a.series["/errors/position"][0]) > 1000
            for e in a.series:
                assert np.array_equal(a.series[e][0], b.series[e][0]) and np.array_equal(a.series[e][1],
                                                                                        b.series[e][1]), e
            assert np.array_equal(a.wall_time, b.wall_time) and a.events == b.events and a.metrics() == b.metrics()
        assert read_settings(f) == read_recording(f, entities=(), views=False).settings


def test_the_default_budget_holds_a_two_hour_lecture_of_eight_arms(tmp_path):
    """A live segment on an orientation task (a push in it) written at the lab's rates: its bytes per arm-hour
    (the file over its sim time, the statics counted in: an overestimate) times eight arms and two hours fit
    under the default --max-recording-gb."""
    from opspace_lab.record.writer import MAX_RECORDING_GB

    clock = Clock()
    lab = Lab(osl.load_robot(), 1, recordings=tmp_path, clock=clock)
    lab.post(commands.SetTask("figure8_orient_slow"))
    tick(lab, clock, 1.0)
    lab.post(commands.Push(arm=0))
    tick(lab, clock, 9.0)
    lab.stop()
    f = max(lab.session.dir.glob("*.rrd"), key=lambda p: p.stat().st_size)
    rec = read_recording(f, entities=("/errors/position",), views=False, norms_only=True)
    assert rec.settings["task"] == "figure8_orient_slow" and rec.settings["orientation"]
    t = rec.series["/errors/position"][0]
    per_arm_hour = f.stat().st_size / (t[-1] - t[0]) * 3600.0 / 1e9
    assert 0.2 < per_arm_hour and 8 * 2 * per_arm_hour <= MAX_RECORDING_GB, per_arm_hour
