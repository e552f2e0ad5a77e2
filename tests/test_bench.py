"""The bench: the paper's tables verbatim beside ours, JSON schema, determinism, and identical executors."""

import json

import numpy as np
import pytest

from opspace_lab.cli import main
from opspace_lab.studies.bench import PAPER_CONTROLLERS, PAPER_TABLE1, PAPER_TABLE2, ranks, spearman


def test_spearman_and_ranks():
    assert spearman([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    np.testing.assert_array_equal(ranks([3.0, np.inf, 1.0, 3.0]), [2.5, 4, 1, 2.5])


def test_a_table_of_two_controllers_says_rho_is_not_defined():
    from opspace_lab.studies.bench import markdown_table

    two = markdown_table({"figure8_slow": {1: 0.005, 2: 0.004}}, PAPER_TABLE1, "task", [1, 2])
    assert two.splitlines()[-1].endswith("| n/a |") and "nan" not in two
    three = markdown_table({"figure8_slow": {1: 0.006, 2: 0.005, 5: 0.004}}, PAPER_TABLE1, "task", [1, 2, 5])
    assert three.splitlines()[-1].endswith("| +1.00 |")  # the paper's order: 1 > 2 > 5


def test_paper_tables_are_the_papers():
    """Keyed by the paper's controller numbers (not by position): a ninth built-in has no key."""
    assert list(PAPER_TABLE1["figure8_slow"].items()) == list(zip(range(1, 9), (
        0.0100, 0.0090, 0.0312, 0.0256, 0.0080, 0.0218, 0.0191, 0.0187)))
    assert PAPER_TABLE1["step"][1] == 0.0096 and PAPER_TABLE2["figure8_orient_fast"][3] == 0.0814
    assert len(PAPER_TABLE1) == 9 and all(list(v) == list(PAPER_CONTROLLERS) for v in PAPER_TABLE1.values())
    assert list(PAPER_TABLE2) == ["figure8_orient_slow", "figure8_orient_fast"]
    assert all(list(v) == list(PAPER_CONTROLLERS) for v in PAPER_TABLE2.values())


def test_bench_json_markdown_and_determinism(tmp_path, capsys):
    args = ["bench", "--preset", "sarcos", "--tasks", "step", "--controllers", "2", "5", "--seeds", "0", "1",
            "--workers", "2"]
    assert main(args + ["--json", str(tmp_path / "a.json")]) == 0
    md = capsys.readouterr().out
    assert "| Step response | " in md and "(*0.0105*)" in md and "(0.0123)" in md  # the paper's, verbatim
    assert main(args + ["--json", str(tmp_path / "b.json")]) == 0
    a = json.loads((tmp_path / "a.json").read_text())
    b = json.loads((tmp_path / "b.json").read_text())
    assert a["rows"] == b["rows"]  # deterministic for given seeds
    assert a["preset"] == "sarcos" and set(a) == {"preset", "settings", "rows", "paper", "evidence"}
    assert len(a["rows"]) == 4
    for row in a["rows"]:
        assert set(row) == {"task", "controller", "seed", "rms_position_m", "rms_orientation", "saturated", "invalid",
                            "diverged", "steady_offset_m"}  # a step row: its steady offset (Fig. 6)
        assert isinstance(row["steady_offset_m"], float)
        assert isinstance(row["rms_position_m"], float) and row["rms_orientation"] is None
        assert isinstance(row["saturated"], int) and isinstance(row["diverged"], bool)
    seeds = {r["seed"]: r["rms_position_m"] for r in a["rows"] if r["controller"] == 5}
    assert seeds[0] != seeds[1]  # the noise draws differ by seed
    assert a["paper"]["table1"]["step"]["1"] == 0.0096
    # beside the rank agreement, the paper's own predictors: the binary split and the figure8_slow column
    step = a["evidence"]["evidence"]["table1"]["tasks"]["step"]
    assert np.isnan(step["rho"]) and np.isnan(step["baseline_split"])  # over two controllers: not defined
    assert "| step | n/a | n/a | n/a |" in md
    assert set(a["evidence"]["fig6"]) == {"2", "5"} and a["evidence"]["members"] == {}


def test_sweep_is_identical_on_a_process_pool_and_a_dask_cluster():
    from distributed import LocalCluster

    from opspace_lab.studies.sweep import sweep

    kw = dict(param="model_error", values=[0.0, 0.3], controllers=[4, 6], tasks=["step"], seeds=[0], progress=False)
    pool = sweep(**kw, workers=2)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        on_dask = sweep(**kw, dask=cluster.scheduler_address)
    assert pool == on_dask
    assert [r["value"] for r in pool] == [0.0, 0.3, 0.0, 0.3]
    assert pool[0]["rms_position_m"] != pool[1]["rms_position_m"]


def test_sweep_of_a_gain_and_bad_parameters(capsys):
    assert main(["sweep", "--param", "Kp", "--values", "25", "50", "--tasks", "step", "--controllers", "6",
                 "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "| step | 6 | 25 |" in out and "| step | 6 | 50 |" in out
    assert main(["sweep", "--param", "gravity", "--values", "1"]) == 2
    assert "unknown sweep parameter 'gravity'" in capsys.readouterr().err


def test_bench_json_carries_every_baseline_and_the_margin_with_the_seed_spread(tmp_path, capsys):
    """Issue 39, item 2: beside each rho the split, the paper's figure8_slow column and the leave-one-out mean of
    its other tasks, margin = rho - max(baselines), and the per-seed rho's spread (docs/criteria.md)."""
    out = tmp_path / "m.json"
    assert main(["bench", "--preset", "sarcos", "--tasks", "figure8_fast", "step", "--controllers", "2", "4", "5",
                 "7", "--seeds", "0", "1", "--workers", "2", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "paper's other tasks' mean" in text and "margin > seed spread on" in text
    js = json.loads(out.read_text())["evidence"]
    for task in ("figure8_fast", "step"):
        e = js["evidence"]["table1"]["tasks"][task]
        base = [e["baseline_split"], e["baseline_f8"], e["baseline_loo"]]
        assert all(np.isfinite(base)) and e["margin"] == pytest.approx(e["rho"] - max(base))
        a = js["agreement"]["table1"]["tasks"][task]
        per_seed = js["per_seed_rho"]["table1"][task]
        assert len(per_seed) == 2 and a["seed_spread"] == pytest.approx(np.std(per_seed, ddof=1))
        assert a["counts"] == (e["margin"] > a["seed_spread"])
    assert js["agreement"]["table1"]["held_out"] == ["figure8_fast", "step"]


def test_fit_presets_held_out_report_carries_the_margins(monkeypatch):
    """fit-preset's held-out tasks: each rho beside the strongest trivial predictor and its margin. Rows equal to
    the paper's own columns give rho 1 and margin 1 - max(split, f8, loo) on every task."""
    from opspace_lab.studies import fit_preset
    from opspace_lab.studies.evidence import baselines

    def paper_rows(specs, **_):
        return [{"task": s["task"], "controller": s["controller"], "rms_position_m": PAPER_TABLE1[s["task"]][
            s["controller"]], "diverged": False} for s in specs]

    monkeypatch.setattr(fit_preset, "run_all", paper_rows)
    held = fit_preset.held_out(progress=False)
    for t, d in held["per_task"].items():
        assert d["rho"] == pytest.approx(1.0) and d["baselines"] == baselines(PAPER_TABLE1, t)
        assert d["margin"] == pytest.approx(1.0 - max(v for v in d["baselines"].values() if np.isfinite(v)))
    text = fit_preset.fit_report({"task": "figure8_slow", "table": [], "chosen": 0.15, "stored": 0.15}, held)
    assert "| star_fast_high | +1.00 | loo +0.98 | +0.02 |" in text and "mean margin over the strongest" in text
