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
from jaxtyre.scenario import Scenario
from jaxtyre.simulate import simulate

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


def test_paper_fit_table_against_its_written_traces(fit_out):
    """`paper_fit.csv`'s numbers against what `paper_fit_traces.csv` (another file, written from
    the simulated and reference traces) gives when computed here in NumPy:
    - NRMSE = RMS(fit - ref) / peak-to-peak(ref) over the whole trace, Fx and Fz;
    - the test window is the whole trace: Fx_max, Fx_min, Fz_max of reference and fit are the
      traces' extremes; the impact window's lie inside them, and the cleat makes the peak
      load, so Fz_max_imp is Fz_max;
    - rel_err carries the sign of fit - ref.
    Read back as written (repr floats): agreement to 1e-12.
    """
    out, s = fit_out
    with open(os.path.join(out, "paper_fit.csv")) as fh:
        rows = list(csv.DictReader(fh))
    with open(os.path.join(out, "paper_fit_traces.csv")) as fh:
        tr = list(csv.DictReader(fh))
    assert len(rows) == 1
    r = rows[0]
    assert r["model"] == "rrt8" and r["role"] == "fit" and r["ok"] == "1"
    col = {k: np.array([float(x[k]) for x in tr if x["file"] == r["file"]]) for k in
           ("t_s", "Fx_ref_N", "Fz_ref_N", "Fx_rrt8_N", "Fz_rrt8_N")}
    assert len(col["t_s"]) > 100
    for ch in ("Fx", "Fz"):
        ref, fit = col[f"{ch}_ref_N"], col[f"{ch}_rrt8_N"]
        by_hand = math.sqrt(float(np.mean((fit - ref) ** 2))) / float(ref.max() - ref.min())
        assert float(r[f"nrmse_{ch}"]) == pytest.approx(by_hand, rel=1e-12)
        assert 0 < by_hand < 1
    for who, sfx in (("ref", "ref"), ("fit", "rrt8")):
        fx, fz = col[f"Fx_{sfx}_N"], col[f"Fz_{sfx}_N"]
        v = {f: float(r[f"{f}_{who}_N"]) for f in PF.FEATURES}
        assert v["Fx_max"] == fx.max() and v["Fx_min"] == fx.min() and v["Fz_max"] == fz.max()
        assert v["Fx_min"] <= v["Fx_min_imp"] < 0 < v["Fx_max_imp"] <= v["Fx_max"]
        assert v["Fz_max_imp"] == v["Fz_max"] > fz[0]  # the cleat's peak lies in the impact window
    for f in PF.FEATURES:
        ref, fit, rel = float(r[f"{f}_ref_N"]), float(r[f"{f}_fit_N"]), float(r[f"{f}_rel_err"])
        assert rel == 0 or np.sign(rel) == np.sign(fit - ref)
    with open(os.path.join(out, "paper_fit_params.csv")) as fh:
        params = {row["parameter"]: row for row in csv.DictReader(fh)}
    assert params["k_theta"]["rrt8"] == "" and float(params["k_x"]["rrt8"]) > 0  # removed vs fitted
    # the fitted TOML gives back the fitted couplings
    c = PQ.load_couplings(out, "rrt8")
    assert c == pytest.approx(s["models"]["rrt8"]["fitted"], rel=1e-15)


def _channels(t, y):
    """Trace columns with every compared channel equal to y."""
    return {"t_s": t, **{key: y for _, key, _ in PQ.CHANNELS}}


def test_comparison_metric_against_a_shifted_sine():
    """`compare` against closed forms: reference sin(theta), model A sin(theta + phi) + c over
    whole periods (theta = 2 pi 5 t, t in 0 .. 1 s at 4000 Hz: the peaks are samples).
    Mean square difference over whole periods: (A^2 + 1 - 2 A cos phi) / 2 + c^2; the
    reference's peak-to-peak is 2; max / min differences A + c - 1 and 1 - A + c; the peaks
    at theta = pi/2 and pi/2 - phi. The window [0.4, 1.0) is 3 whole periods too."""
    t = np.arange(4001) / 4000.0
    th = 2 * np.pi * 5 * t
    amp, phi, c = 1.3, np.pi / 5, 0.1  # phi: 20 ms at 5 Hz, a whole number of samples
    ref = _channels(t, np.sin(th))
    mod = _channels(t, amp * np.sin(th + phi) + c)
    window = t >= 0.4
    window[-1] = False
    nrmse = math.sqrt((amp**2 + 1 - 2 * amp * math.cos(phi)) / 2 + c**2) / 2
    for d in PQ.compare(ref, mod, window):
        assert d["nrmse"] == pytest.approx(nrmse, rel=1e-9)
        assert d["diff_max"] == pytest.approx(amp + c - 1, abs=1e-12)
        assert d["diff_min"] == pytest.approx(1 - amp + c, abs=1e-12)
        assert d["diff_max_over_ref_range"] == pytest.approx((amp + c - 1) / 2, abs=1e-12)
        assert d["t_max_ref_s"] == pytest.approx(0.05, abs=1e-9)  # theta = pi / 2
        assert d["t_max_model_s"] == pytest.approx(0.05 - 0.02, abs=1e-9)  # theta = pi / 2 - phi
    # a pure phase shift: the same peaks, NRMSE = sin(phi / 2) / sqrt(2)
    for d in PQ.compare(ref, _channels(t, np.sin(th + phi)), window):
        assert d["nrmse"] == pytest.approx(math.sin(phi / 2) / math.sqrt(2), rel=1e-9)
        assert abs(d["diff_max"]) < 1e-12 and abs(d["diff_min"]) < 1e-12


def test_quarter_car_comparison_on_a_cleat_is_physical():
    """The comparison's runs on the quarter car over the cleat (flexible ring and the rigid
    rings): the cleat raises the wheel load above its static value, the unsprung axle
    shakes far more than the sprung body, and the table holds one row per model and channel."""
    s = PQ.settings(duration=0.45, models="rrt8")
    s = PQ.dataclasses.replace(s, t_obstacle=0.2, obstacles=("cleat",))
    from jaxtyre.models.rigid_ring.tyres import tyre

    from jaxtyre.models.rigid_ring.ratios import ratios_of

    p = tyre("frey_ps2", PQ.LOAD_N)
    values = {**p.to_dict(), **ratios_of(p, PQ.LOAD_N, "frey_ps2"), "q_ra1": 0.5}  # couplings and geometry
    fits = {"rrt8": {n: float(values[n]) * 1.1 for n in PF.free_names("rrt8")}}
    c = PQ.compute(s, fits=fits)
    ob = c["obstacles"]["cleat"]
    assert c["labels"] == ["rrt8", "rrt10_start"]
    for name, cols in {"flexring": ob["reference"], **ob["runs"]}.items():
        fz = np.asarray(cols["Fz_N"])
        assert fz.max() > 1.05 * fz[0], name
        assert np.max(np.abs(cols["az_axle_ms2"])) > 3 * np.max(np.abs(cols["az_body_ms2"])), name
    for comps in ob["comparisons"].values():
        assert [d["channel"] for d in comps] == [ch[0] for ch in PQ.CHANNELS]
        assert all(math.isfinite(d["nrmse"]) and d["nrmse"] > 0 for d in comps)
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
