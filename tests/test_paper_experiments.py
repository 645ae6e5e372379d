"""The paper-fit and paper-quarter-car experiments: their machinery on tiny settings.

`paper-fit` runs `fit.run_fit` with a population of 8 over 3 generations on one reference
file (the flexible ring's 10 km/h, 5778 N cleat test when `data/flexring` holds it, else an
RRT10 trace that RRT8 is fitted to), and its outputs are checked; `paper-quarter-car`'s
comparison is run on a short cleat crossing. No timing assertions.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil

import numpy as np
import pytest

import jaxtyre  # noqa: F401  (float64)
from jaxtyre.cli import main, write_csv
from jaxtyre.experiments import DESCRIPTIONS, EXPERIMENTS
from jaxtyre.experiments import paper_fit as PF
from jaxtyre.experiments import paper_quarter_car as PQ
from jaxtyre.scenario import Scenario, simulate

REF_FILE = os.path.join(PF.REFERENCE_DIR, "cleat_10kmh_5778N.csv")


@pytest.fixture(scope="module")
def one_file_reference(tmp_path_factory):
    """A reference folder with one file and its index.csv."""
    d = tmp_path_factory.mktemp("ref")
    name = "cleat_10kmh_5778N.csv"
    if os.path.isfile(REF_FILE):
        shutil.copy(REF_FILE, d / name)
    else:  # no flexible ring set here: an RRT10 trace stands in (RRT8 differs from it)
        cols, _, _ = simulate(Scenario(model="rrt10", speed_kmh=10.0, load=5778.0))
        write_csv(str(d / name), {k: cols[k] for k in ("t_s", "Fx_N", "Fz_N")})
    (d / "index.csv").write_text(f"file,speed_kmh,load_N\n{name},10.0,5778.0\n")
    return str(d)


@pytest.fixture(scope="module")
def fit_out(one_file_reference, tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_fit")
    summary = PF.run(str(out), reference=one_file_reference, models="rrt8", population=8, generations=3,
                     refine_steps=0, fit_speeds="all")
    return str(out), summary


def test_registry_has_both_with_descriptions():
    assert EXPERIMENTS["paper-fit"] is PF.run and EXPERIMENTS["paper-quarter-car"] is PQ.run
    assert set(DESCRIPTIONS) == set(EXPERIMENTS)
    assert all(isinstance(v, str) and "\n" not in v and v for v in DESCRIPTIONS.values())


def test_paper_fit_writes_its_files_and_lowers_the_loss(fit_out):
    out, s = fit_out
    for f in ("paper_fit.csv", "paper_fit_models.csv", "paper_fit_params.csv", "paper_fit_traces.csv", "paper_fit.png",
              "summary.json",
              "fitted_rrt8.toml"):
        assert os.path.isfile(os.path.join(out, f)), f
    m = s["models"]["rrt8"]
    assert m["loss_final"] < m["loss_start"]
    assert s["settings"]["population"] == 8 and s["settings"]["generations"] == 3
    assert s["held_out_files"] == [] and s["fit_files"] == ["cleat_10kmh_5778N.csv"]
    assert math.isfinite(s["wall_s"]) and s["wall_s"] > 0
    with open(os.path.join(out, "summary.json")) as fh:
        assert json.load(fh)["experiment"] == "paper-fit"


def test_paper_fit_table_columns_and_values(fit_out):
    out, s = fit_out
    with open(os.path.join(out, "paper_fit.csv")) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 1
    r = rows[0]
    for f in PF.FEATURES:
        ref, fit, rel = float(r[f"{f}_ref_N"]), float(r[f"{f}_fit_N"]), float(r[f"{f}_rel_err"])
        assert rel == pytest.approx((fit - ref) / abs(ref), rel=1e-9, abs=1e-15)
    for k in ("nrmse_Fx", "nrmse_Fz", "nrmse_Fx_start", "nrmse_Fz_start"):
        assert 0 <= float(r[k]) < 1
    assert r["model"] == "rrt8" and r["role"] == "fit" and r["ok"] == "1"
    assert s["models"]["rrt8"]["per_file"][0]["nrmse_Fx"] == pytest.approx(float(r["nrmse_Fx"]), rel=1e-12)
    with open(os.path.join(out, "paper_fit_params.csv")) as fh:
        params = {row["parameter"]: row for row in csv.DictReader(fh)}
    assert params["k_theta"]["rrt8"] == "" and float(params["k_x"]["rrt8"]) > 0  # removed vs fitted
    # the fitted TOML gives back the fitted couplings
    c = PQ.load_couplings(out, "rrt8")
    assert c == pytest.approx(s["models"]["rrt8"]["fitted"], rel=1e-15)


def test_quarter_car_comparison_is_finite_and_consistent():
    s = PQ.settings(duration=0.45, models="rrt8")
    s = PQ.dataclasses.replace(s, t_obstacle=0.2, obstacles=("cleat",))
    from jaxtyre.tyres import tyre

    p = tyre("frey_ps2", PQ.LOAD_N)
    fits = {"rrt8": {n: float(getattr(p, n)) * 1.1 for n in PF.free_names("rrt8")}}
    c = PQ.compute(s, fits=fits)
    ob = c["obstacles"]["cleat"]
    ref = ob["reference"]
    assert c["labels"] == ["rrt8", "rrt10_start"]
    for m, comps in ob["comparisons"].items():
        assert [d["channel"] for d in comps] == [ch[0] for ch in PQ.CHANNELS]
        for d, (_, key, _) in zip(comps, PQ.CHANNELS):
            assert all(math.isfinite(v) for k, v in d.items() if k != "channel")
            assert d["ref_max"] == pytest.approx(float(np.max(ref[key])))
            assert d["model_max"] == pytest.approx(float(np.max(ob["runs"][m][key])))
            assert d["diff_max"] == pytest.approx(d["model_max"] - d["ref_max"])
            assert d["diff_min"] == pytest.approx(d["model_min"] - d["ref_min"])
            assert d["nrmse"] >= 0
    # the cleat raises Fz above the static load for every model
    assert all(comps[0]["model_max"] > float(ob["runs"][m]["Fz_N"][0]) for m, comps in ob["comparisons"].items())
    # compared with itself a trace has no differences
    window = np.asarray(ref["t_s"]) >= ob["event_window_s"][0]
    assert all(d["nrmse"] == 0 and d["diff_max"] == 0 for d in PQ.compare(ref, ref, window))
    header, rows = PQ.table(c)
    assert header[:4] == ["obstacle", "speed_kmh", "model", "channel"] and len(rows) == 2 * len(PQ.CHANNELS)


@pytest.mark.parametrize("args, word", [
    (["paper-fit", "--population", "1"], "--population"),
    (["paper-fit", "--fit-speeds", "33"], "33"),
    (["paper-fit", "--models", "rrt9"], "rrt9"),
    (["paper-fit", "--reference", "/nonexistent"], "index.csv"),
    (["paper-fit", "--speed", "20"], "does not apply"),
    (["paper-quarter-car", "--speed", "-1"], "--speed"),
    (["paper-quarter-car", "--models", "rrt7"], "rrt7"),
    (["paper-quarter-car", "--fit", "/nonexistent"], "fitted_rrt10.toml"),
    (["paper-reduction", "--population", "4"], "does not apply"),
])
def test_bad_options_exit_2_one_line_nothing_written(tmp_path, capsys, args, word):
    out = tmp_path / "never"
    code = main(["experiment", *args, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and word in err and "Traceback" not in err
    assert not out.exists()
