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


def _pose_times(path, entity: str) -> np.ndarray:
    """The sim times [s] of an entity's Transform3D rows (a link's pose), read straight from the file."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    t = [ch.to_record_batch().column("sim_time").cast("int64").to_numpy() * 1e-9
         for ch in reader.stream(store=reader.recordings()[0]).filter(content=[entity], has_timeline="sim_time")
         if "Transform3D:translation" in ch.to_record_batch().schema.names]
    return np.sort(np.concatenate(t))


def test_a_live_segment_holds_each_series_at_its_declared_rate_and_its_pushes_drags_and_switches():
    """A live segment read back (a push, a drag, then a controller switch): the settings declare the rates and
    every entity's rows are at them (the errors' blocks every 1/ERROR_RATE on the grid of sim time, and at each
    event; joints and hand at SERIES_RATE; link poses at POSE_RATE; the push's and the drag's forces at every
    control step they act); the push, the drag and the switch are events at their sim times, and the forces' rows
    begin there; the errors' blocks cover every control step of the segment."""
    from opspace_lab.record.reader import stats_key
    from opspace_lab.record.writer import ERROR_RATE, POSE_RATE, SERIES_RATE

    root = Path(__import__("tempfile").mkdtemp())
    try:
        clock = Clock()
        lab = Lab(osl.load_robot(), 1, recordings=root, clock=clock)
        tick(lab, clock, 1.0)
        t_push = lab.arm.runner.t
        lab.post(commands.Push(arm=0))
        tick(lab, clock, 1.0)
        sim = lab.arm.runner.sim
        grab = sim.data.xpos[sim.model.body("R_EB").id].copy()
        t_drag = lab.arm.runner.t
        lab.post(commands.DragStart(7, "R_EB", grab, grab + np.array([0.0, 0.0, 0.08]), 0))
        tick(lab, clock, 0.5)
        t_release = lab.arm.runner.t
        lab.post(commands.DragEnd(7))
        tick(lab, clock, 0.7)
        t_switch = lab.arm.runner.t
        lab.post(commands.SetController(6, arm=0))
        tick(lab, clock, 0.5)
        lab.stop()
        first, second = sorted(lab.session.dir.glob("*.rrd"))
        rec = read_recording(first, entities=("/errors/position", "/joints/q", "/hand/position",
                                              "/perturbation/force"))
        rates, control = rec.settings["series_rates"], rec.settings["control_rate"]
        assert (rates["errors"], rates["joints, hand, nullspace"], rates["world"]) == (ERROR_RATE, SERIES_RATE,
                                                                                       POSE_RATE)
        assert control / rates["errors"] == rates["error blocks"] == 18
        events = {text.split(":")[0].split(" (")[0]: t for t, _, text in rec.events}
        for name, at in (("push start", t_push), ("drag start", t_drag), ("drag end", t_release),
                         ("end", t_switch)):  # each at the sim time it was asked, within the tick that took it
            assert at - 1e-9 <= events[name] <= at + 0.1 + 1e-9, (name, events)
        assert "controller -> 6" in [text for _, _, text in rec.events][-1]
        t, _ = rec.series["/errors/position"]
        on_grid = np.isclose(np.rint(t * control) % rates["error blocks"], 0)
        cuts = [events[k] for k in ("push start", "drag start", "drag end")]
        assert all(np.isclose(cuts, x, atol=1e-9).any() for x in t[~on_grid]) and len(t[~on_grid]) <= 3
        grid = t[on_grid]
        assert len(grid) > 100 and np.allclose(np.diff(grid), 1.0 / rates["errors"], atol=1e-6)
        for c in cuts:  # a block starts at each event (so the RMS between events is exact)
            assert np.isclose(t, c, atol=1e-9).any(), (c, t[np.abs(t - c) < 0.05])
        span = rec.span()
        stats = rec.series[stats_key("/errors/position")][1]
        assert stats[:, 3].sum() == rec.steps() == round((span[1] - span[0]) * control) + 1
        for entity in ("/joints/q", "/hand/position"):
            tj = rec.series[entity][0]
            assert len(tj) > 50 and np.allclose(np.diff(tj), 1.0 / rates["joints, hand, nullspace"], atol=1e-6)
        tp = _pose_times(first, "/world/arm/R_EB")
        assert len(tp) > 50 and np.allclose(np.diff(tp), 1.0 / rates["world"], atol=1e-6), np.diff(tp)[:5]
        tf, force = rec.series["/perturbation/force"]
        for t0 in (events["push start"], events["drag start"]):  # the force's rows begin at the event ...
            k = int(np.searchsorted(tf, t0 - 1e-9))
            assert abs(tf[k] - t0) < 2.0 / control and np.linalg.norm(force[k]) > 0, (t0, tf[k])
        steps = np.diff(tf)  # ... and go on every control step while it acts
        assert np.isclose(steps, 1.0 / control, atol=1e-6).mean() > 0.95
        nxt = read_recording(second, entities=("/errors/position",))
        assert nxt.settings["controller"] == 6 and nxt.events[0][2].startswith("controller")
        assert nxt.span()[0] == pytest.approx(span[1] + 1.0 / control, abs=1e-9)  # bumpless: the next step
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
    from opspace_lab.record.reader import stats_key

    files, out = session
    series, _ = merged_series(out)
    for i, f in enumerate(files):
        rec = read_recording(f, entities=("/errors/position",), views=False, norms_only=True)
        t, v = rec.series["/errors/position"]
        stats = rec.series[stats_key("/errors/position")][1]  # each block's min, max, sum of squares, steps
        mt, mm = series[f"/position_error/run{i:02d}"]
        assert len(mt) <= PLOT_POINTS + 4
        assert np.isclose(mm.max(), 1e3 * stats[:, 1].max(), rtol=1e-12) and stats[:, 1].max() >= v[:, NORM].max()
        assert np.isclose(mm.min(), 1e3 * stats[:, 0].min(), rtol=1e-12)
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
            assert a.series.keys() == b.series.keys() and a.steps() > 1000 and "/errors/position:stats" in a.series
            for e in a.series:
                assert np.array_equal(a.series[e][0], b.series[e][0]) and np.array_equal(a.series[e][1],
                                                                                        b.series[e][1]), e
            assert np.array_equal(a.wall_time, b.wall_time) and a.events == b.events and a.metrics() == b.metrics()
        assert read_settings(f) == read_recording(f, entities=(), views=False).settings


def test_the_rms_read_back_from_the_blocks_is_the_rms_of_every_control_step(tmp_path, capsys):
    """Unchanged information (issue 43): a batch run with a push, its errors recorded as blocks at ERROR_RATE,
    gives back the RMS of every control step: over the run's window and over each interval between its events
    (the push's start and end: a block starts at each) to 1e-12, as inspect and compare print them (the
    control-rate samples are the run's own, res); over an arbitrary [lo, hi] within the stated tolerance, its two
    boundary blocks at their mean square: the sum of squares is off by at most those two blocks' own (17 steps
    each, 1/60 s). compare's peak is the run's largest error exactly."""
    from opspace_lab.cli import main
    from opspace_lab.plant.presets import Push
    from opspace_lab.record.compare import compare
    from opspace_lab.record.metrics import rms
    from opspace_lab.record.reader import stats_key

    push = Push("R_WAA", (0.0, 0.0, 0.0), (0.0, 0.0, 15.0), 0.7, 0.2)
    res = osl.run_experiment("figure8_orient_fast", controller=5, duration=2.0, push=push, record=tmp_path / "p.rrd")
    rec = read_recording(res.recording)
    m = rec.metrics()
    assert m["rms_position_m"] == pytest.approx(res.rms_position, rel=1e-12)
    assert m["rms_orientation"] == pytest.approx(res.rms_orientation, rel=1e-12)
    spans = rec.intervals()
    assert [text.split(":")[0] for _, _, text in spans] == ["start", "push start", "push end"], spans
    norm_o = np.linalg.norm(res.orientation_error, axis=1)
    for a, b, _ in spans:
        w = (res.t >= a - 1e-9) & (res.t <= b + 1e-9)
        mi = rec.metrics(a, b)
        assert mi["samples"] == w.sum() and mi["rms_position_m"] == pytest.approx(rms(res.position_error[w]),
                                                                                 rel=1e-12)
        assert mi["rms_orientation"] == pytest.approx(rms(norm_o[w]), rel=1e-12)
    t_blocks, stats = rec.series[stats_key("/errors/position")]
    for lo, hi in ((0.3037, 0.8111), (0.05, 1.91)):  # bounds inside blocks
        w = (res.t >= lo - 1e-9) & (res.t <= hi + 1e-9)
        mi = rec.metrics(lo, hi)
        exact = np.sum(res.position_error[w] ** 2)
        cut = [int(np.searchsorted(t_blocks, x, "right")) - 1 for x in (lo, hi)]  # the blocks a bound cuts
        k0 = [int(np.searchsorted(res.t, t_blocks[j] - 1e-9)) for j in cut]
        bound = sum(np.sum(res.position_error[k:k + int(stats[j, 3])] ** 2) for j, k in zip(cut, k0))
        print(f"[{lo}, {hi}]: RMS {mi['rms_position_m']:.6g} read back, {rms(res.position_error[w]):.6g} of every "
              f"step; sums of squares differ by {abs(mi['rms_position_m'] ** 2 * w.sum() - exact) / exact:.2%}, "
              f"the cut blocks hold {bound / exact:.2%}")
        assert mi["samples"] == w.sum() and abs(mi["rms_position_m"] ** 2 * w.sum() - exact) <= bound
    assert main(["inspect", str(res.recording)]) == 0
    assert f"RMS position error     {res.rms_position:.6f} m" in capsys.readouterr().out
    out = tmp_path / "m.rrd"
    table, _ = compare([res.recording], out)
    assert f"| {1e3 * res.rms_position:.3f} | {res.rms_orientation:.6f} |" in table
    series, _ = merged_series(out)
    assert series["/position_error/run00"][1].max() == pytest.approx(1e3 * res.position_error.max(), rel=1e-12)


def test_the_default_budget_holds_a_two_hour_lecture_of_eight_arms(tmp_path):
    """A live segment on an orientation task (a push in it) written at the lab's rates: its bytes per arm-hour
    (the file over its sim time, the statics counted in: an overestimate) are at most a third of the 0.70 GB the
    errors at the control rate took (issue 43), and times eight arms and two hours fit under the default
    --max-recording-gb."""
    from opspace_lab.record.writer import MAX_RECORDING_GB

    clock = Clock()
    lab = Lab(osl.load_robot(), 1, recordings=tmp_path, clock=clock)
    lab.post(commands.SetTask("figure8_orient_slow"))
    tick(lab, clock, 1.0)
    lab.post(commands.Push(arm=0))
    tick(lab, clock, 29.0)
    lab.stop()
    f = max(lab.session.dir.glob("*.rrd"), key=lambda p: p.stat().st_size)
    rec = read_recording(f, entities=("/errors/position",), views=False, norms_only=True)
    assert rec.settings["task"] == "figure8_orient_slow" and rec.settings["orientation"]
    t0, t1 = rec.span()
    per_arm_hour = f.stat().st_size / (t1 - t0) * 3600.0 / 1e9
    print(f"{per_arm_hour:.3f} GB per arm-hour ({f.stat().st_size} bytes over {t1 - t0:.1f} s of sim time)")
    assert 0.05 < per_arm_hour <= 0.70 / 3 and 8 * 2 * per_arm_hour <= MAX_RECORDING_GB, per_arm_hour
