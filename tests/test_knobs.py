"""The plant knobs as one dataclass (plant.knobs.Knobs) that run_experiment, the command line and the browser are
generated from, and the one recording path (run.recording) with the one RMS error of Tables 1 and 2."""

import argparse
import json
from dataclasses import dataclass

import numpy as np
import pytest

import opspace_lab as osl
from opspace_lab.cli import _add_knobs, _knobs, build_parser
from opspace_lab.plant.knobs import Knobs, knob, knob_fields
from opspace_lab.plant.presets import KNOBS, get_preset
from opspace_lab.record.metrics import RunningRms
from opspace_lab.run.recording import rms, run_settings, send_rows, target_path
from opspace_lab.run.runner import LOG_FIELDS, Runner, StepLog, decimation


def test_every_knob_is_one_field_with_its_unit_help_and_display():
    names = [f.name for f in knob_fields()]
    assert tuple(names) == KNOBS == ("model_error", "payload", "control_rate", "sensor_noise", "torque_bias",
                                     "coulomb", "actuator_lag", "mass_matrix_error", "gravity_error")
    assert Knobs().set() == {} and all(f.default is None for f in knob_fields())
    for f in knob_fields():
        assert f.metadata["unit"] and f.metadata["help"], f.name
    gui = {f.name: f.metadata["gui"] for f in knob_fields() if "gui" in f.metadata}
    assert gui == {"model_error": (0.0, 1.0, 0.001), "payload": (0.0, 5.0, 0.005), "sensor_noise": (0.0, 0.01, 1e-5)}
    choices = Knobs.__dataclass_fields__["control_rate"].metadata["choices"]
    assert choices == ("1080", "540", "360", "270", "216", "180", "120")
    assert [decimation(float(c), 1.0 / 1080) for c in choices] == [1, 2, 3, 4, 5, 6, 9]  # each divides 1080 Hz
    for name, (lo, hi, _) in gui.items():  # what the browser offers, the one validator takes
        assert getattr(get_preset("ideal").with_knobs(**{name: hi}), name) == hi
        get_preset("ideal").with_knobs(**{name: lo})


def test_set_gives_plain_values_and_from_dict_names_what_is_allowed():
    k = Knobs(torque_bias=np.array([0.0, 0.1]), model_error=np.float32(0.25), control_rate=540)
    assert k.set() == {"model_error": 0.25, "control_rate": 540, "torque_bias": [0.0, 0.1]}
    assert json.loads(json.dumps(k.set())) == k.set()
    assert Knobs.from_dict(k.set()).set() == k.set() and Knobs.from_dict({"payload": None}) == Knobs()
    with pytest.raises(ValueError, match=r"unknown knob\(s\) \['gravity'\]; allowed: model_error, payload"):
        Knobs.from_dict({"gravity": 1.0})
    pre = get_preset("sarcos").with_knobs(**k.set())  # the one validator takes what set() gives
    assert pre.torque_bias == (0.0, 0.1) and pre.control_rate == 540.0 and pre.model_error == 0.25
    with pytest.raises(ValueError, match="knob payload must be a finite number >= 0, got -1"):
        get_preset("ideal").with_knobs(**Knobs(payload=-1).set())


def test_the_command_line_flags_are_generated_from_the_fields():
    run = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices["run"]
    flags = {a.dest: a for a in run._actions}
    for f in knob_fields():
        assert flags[f.name].option_strings == [f"--{f.name.replace('_', '-')}"]
        assert flags[f.name].help == f.metadata["help"] and flags[f.name].default is None

    @dataclass(frozen=True)
    class MoreKnobs(Knobs):  # a new knob is one field
        stiction: float | None = knob("N m", "a test knob: static friction of the plant [N m]")

    assert [f.name for f in knob_fields(MoreKnobs)] == list(KNOBS) + ["stiction"]
    p = argparse.ArgumentParser()
    _add_knobs(p, MoreKnobs)
    args = p.parse_args(["--stiction", "0.3", "--torque-bias", "0.1", "--payload", "2"])
    assert _knobs(args, MoreKnobs) == {"payload": 2.0, "torque_bias": 0.1, "stiction": 0.3}
    assert "static friction of the plant" in p.format_help()
    assert _knobs(p.parse_args(["--torque-bias", "0", "0.1"]), MoreKnobs) == {"torque_bias": [0.0, 0.1]}


def test_run_experiment_takes_knobs_as_the_dataclass_or_a_dict():
    a = osl.run_experiment("step", 5, duration=0.3, knobs=Knobs(control_rate=540, payload=0.5))
    b = osl.run_experiment("step", 5, duration=0.3, knobs={"control_rate": 540, "payload": 0.5})
    np.testing.assert_array_equal(a.p, b.p)
    assert a.settings["knobs"] == {"control_rate": 540, "payload": 0.5} and a.settings["control_rate"] == 540
    assert a.settings["plant"]["payload"] == 0.5
    with pytest.raises(ValueError, match="unknown knob"):
        osl.run_experiment("step", 5, duration=0.3, knobs={"rate": 540})


def test_rms_is_the_tables_measure_batched_or_not():
    rng = np.random.default_rng(0)
    e = rng.normal(0.0, 0.01, (1000, 3))
    assert rms(e) == pytest.approx(np.sqrt(np.mean(np.linalg.norm(e, axis=1) ** 2)), rel=1e-14)
    assert rms(np.tile([3.0, 4.0, 0.0], (7, 1))) == 5.0  # a constant error: its norm
    assert np.isnan(rms(np.zeros((0, 3))))
    run = RunningRms()
    for part in np.array_split(e, 7):
        run.add(part)
    assert run.count == 1000 and run.value == pytest.approx(rms(e), rel=1e-14)
    res = osl.run_experiment("figure8_orient_fast", 5, duration=1.0)
    assert res.rms_position == rms((res.p_target - res.p)[res.window])


class _Rows:
    """A recorder that keeps what it is sent: every column of the log (RunRecorder.FIELDS names those it reads)."""

    FIELDS = tuple(name for name, _ in LOG_FIELDS)

    def __init__(self):
        self.sent = []

    def send(self, t, wall, rows):
        self.sent.append((np.asarray(t), np.asarray(wall), {k: np.array(v) for k, v in rows.items()}))


def test_send_rows_sends_the_same_control_steps_from_a_batch_log_and_a_ring():
    """Steps k0 <= k < k1 (those on the control rate), from a batch log (row k - k0) and from a ring log (row
    k % ring): the same times, walls and rows."""
    n, dt, decim, k0, k1, ring = 7, 1.0 / 1080, 2, 5001, 5400, 256
    batch, live = StepLog(k1 - k0, n), StepLog(ring, n)
    wall_b, wall_r = np.zeros(k1 - k0), np.zeros(ring)
    rng = np.random.default_rng(1)
    a, b = _Rows(), _Rows()
    k_sent_b = k_sent_r = k0
    for k in range(k0, k1):
        row = rng.normal(size=batch.rows.shape[1])
        batch.rows[k - k0], live.rows[k % ring], wall_b[k - k0], wall_r[k % ring] = row, row, k, k
        if (k + 1) % 100 == 0 or k == k1 - 1:  # the ring holds the rows since the last send
            k_sent_b = send_rows(a, batch, wall_b, dt=dt, decim=decim, k_from=k_sent_b, k_to=k + 1, k0=k0)
            k_sent_r = send_rows(b, live, wall_r, dt=dt, decim=decim, k_from=k_sent_r, k_to=k + 1, ring=ring)
    assert k_sent_b == k_sent_r == k1
    t_a, t_b = np.concatenate([s[0] for s in a.sent]), np.concatenate([s[0] for s in b.sent])
    np.testing.assert_array_equal(t_a, t_b)
    np.testing.assert_array_equal(t_a, np.arange(5002, k1, 2) * dt)  # every other step, from the first even one
    np.testing.assert_array_equal(np.concatenate([s[1] for s in a.sent]), np.arange(5002, k1, 2))
    for name, _ in LOG_FIELDS:
        np.testing.assert_array_equal(np.concatenate([s[2][name] for s in a.sent]),
                                      np.concatenate([s[2][name] for s in b.sent]))


def test_run_settings_say_what_ran_and_the_callers_fields_go_last():
    robot = osl.load_robot()
    task = osl.get_task("figure8_orient_slow")
    pre = get_preset("sarcos").with_knobs(control_rate=360)
    r = Runner(robot, pre, 6, osl.paper_gains(6, "high", robot), task)
    s = run_settings(r, preset="sarcos", seed=3, setting="high", knobs={"control_rate": 360}, window=(2.0, 1e9),
                     extra={"live": True, "segment": "x/001", "window": [4.0, 1e9]})
    assert s["task"] == "figure8_orient_slow" and s["controller"] == 6 and s["controller_name"] and s["seed"] == 3
    assert s["control_rate"] == 360.0 and s["physics_rate"] == 1080.0 and s["params"] == "sl_identified"
    assert s["window"] == [4.0, 1e9] and s["live"] and s["setting"] == "high" and s["knobs"] == {"control_rate": 360}
    assert s["task_center"] == r.center.tolist() and s["gains"]["Kp"] == list(osl.paper_gains(6).Kp)
    assert json.loads(json.dumps(s)) == s
    path = target_path(r, 2.0)
    assert path.shape == (200, 3) and np.allclose(path[0], r.center + task.offset(0.0)[0])
    assert target_path(r, 0.0).shape == (0, 3)
