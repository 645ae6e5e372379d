"""Facts about `jaxtyre.sensitivity` and the `sensitivity` / `experiment` commands.

One short case serves every test (frey_ps2, fixed axle, 9.5 x 19 mm cleat, 10 km/h,
5778 N, 0.3 s with the cleat at 0.15 s, 2000 Hz): the Jacobian and the +50 % batch are
compiled once (module fixtures) and reused with other parameter values.
"""

import csv
import json
import math
import os

import numpy as np
import pytest

import jaxtyre  # noqa: F401  (float64)
from jaxtyre import sensitivity as S
from jaxtyre.cli import main
from jaxtyre.features import FEATURE_NAMES, exact_features
from jaxtyre.models.rigid_ring.equations import RRT8, RRT10, ROTATION
from jaxtyre.models.rigid_ring.params import COUPLING_NAMES
from jaxtyre.scenario import Scenario
from jaxtyre.models import build

SHORT = dict(duration=0.3, t_obstacle=0.15, sample_rate=2000.0)
CLI_SHORT = ["--duration", "0.3", "--t-obstacle", "0.15", "--sample-rate", "2000"]
NAMES = COUPLING_NAMES


@pytest.fixture(scope="module")
def case():
    b = build(Scenario(**SHORT))
    win = S.feature_windows(b)
    run_f = S.simulator(b, mode="forward")
    run_r = S.simulator(b, mode="reverse")
    return b, win, run_f, run_r


@pytest.fixture(scope="module")
def jac(case):
    b, win, run_f, _ = case
    return S.feature_jacobian(run_f, b.params, b.extra, b.road, NAMES, win, mode="forward")


@pytest.fixture(scope="module")
def pert(case):
    b, win, _, run_r = case
    return S.perturbation_study(run_r, b.params, b.extra, b.road, NAMES, win)


def _ranking(b, jac, pert):
    scales = S.feature_scales(jac.values, jac.static, b.scenario.load)
    return S.rank(NAMES, jac.J, pert.perturbed - pert.base, scales)


def test_dlog_matches_central_differences_all_ten(case, jac):
    """Every d f / d ln(param) within 1 % of a central difference (step 1e-4 in ln).

    Tolerance: |J - FD| <= 0.01 |FD| + 1e-3 N (the absolute floor, 1e-7 of the smallest
    feature scale, only matters for entries that are ~0).
    """
    b, win, _, run_r = case
    h = 1e-4
    base = np.asarray(S.log_values(b.params, NAMES))
    n = len(NAMES)
    # 2 x 10 rows in two batches of 11 (the +50 % batch's shape: no new compilation)
    rows = np.tile(base, (2 * n + 2, 1))
    rows[:n] += h * np.eye(n)
    rows[n + 1:2 * n + 1] -= h * np.eye(n)
    plus, ok_p, _ = S.features_at(run_r, b.params, b.extra, b.road, NAMES, win, rows[:n + 1])
    minus, ok_m, _ = S.features_at(run_r, b.params, b.extra, b.road, NAMES, win, rows[n + 1:])
    assert ok_p.all() and ok_m.all()
    fd = (plus[:n] - minus[:n]).T / (2 * h)  # (features, params)
    err = np.abs(jac.J - fd)
    assert np.all(err <= 0.01 * np.abs(fd) + 1e-3), (
        np.max(err / (np.abs(fd) + 1e-3)), np.unravel_index(np.argmax(err / (np.abs(fd) + 1e-3)), err.shape))
    assert np.max(np.abs(jac.J)) > 100.0  # the check is not vacuous: k_z moves Fz_max by > 100 N per unit ln


def test_perturbation_batch_equals_single_runs(case, jac, pert):
    b, win, _, run_r = case
    import jax

    one = jax.jit(run_r)
    np.testing.assert_allclose(pert.base, jac.values, rtol=1e-12)  # forward-mode primal = plain solve
    for i in (NAMES.index("k_z"), NAMES.index("c_theta"), NAMES.index("c_cr")):
        n = NAMES[i]
        p = b.params.replace(**{n: 1.5 * float(getattr(b.params, n))})
        tr = one(p, b.extra, b.road)
        vals, _ = exact_features(tr.t, tr.Fx, tr.Fz, win)
        np.testing.assert_allclose(pert.perturbed[i], np.asarray(vals), rtol=1e-10, atol=1e-8)
        np.testing.assert_allclose(pert.relative[i], (np.asarray(vals) - pert.base) / np.abs(pert.base),
                                   rtol=1e-8, atol=1e-12)


def test_ranking_of_a_hand_made_case_and_order_free(case, jac, pert):
    """A Jacobian and perturbation table built by hand, whose scores are known in closed form;
    then the real ranking is unchanged by permuting the parameters.

    Three features with scales (10, 100, 1000) N and four parameters:
    - "a": |J| = (10, 100, 1000) -> s_j = 1;   |delta| = (2, 20, 200)  -> s_p = 0.2
    - "b": s_j = 0.5, s_p = 0.5 (each column/row is half the scale)
    - "c": s_j = 0.1, s_p = 1 (the perturbation's favourite, the Jacobian's least)
    - "d": s_j = 0,   s_p = 0.2 (no slope at the base point: the combined score is 0)
    Normalised by the largest (1 and 1): combined = sqrt(s_j s_p) = (0.447, 0.5, 0.316, 0):
    b, the best compromise, ranks first, ahead of a (first by the Jacobian) and c (first by the
    perturbation); d, flat at the base point, last.
    """
    scales = np.array([10.0, 100.0, 1000.0])
    sj = {"a": 1.0, "b": 0.5, "c": 0.1, "d": 0.0}
    sp = {"a": 0.2, "b": 0.5, "c": 1.0, "d": 0.2}
    names = ("a", "b", "c", "d")
    signs = np.array([1.0, -1.0, 1.0])  # the scores take magnitudes
    J = np.stack([signs * sj[n] * scales for n in names], axis=1)  # (features, params)
    delta = np.stack([-signs * sp[n] * scales for n in names])  # (params, features)
    r = S.rank(names, J, delta, scales)
    np.testing.assert_allclose(r.score_dlog, [sj[n] for n in names], rtol=1e-12)
    np.testing.assert_allclose(r.score_perturb, [sp[n] for n in names], rtol=1e-12)
    np.testing.assert_allclose(r.combined, [math.sqrt(sj[n] * sp[n]) for n in names], rtol=1e-12)
    assert r.ordered() == ("b", "a", "c", "d")
    assert list(r.rank) == [2, 1, 3, 4]
    # the scores are relative: every column x 7 changes nothing
    assert S.rank(names, 7 * J, 7 * delta, scales).ordered() == r.ordered()
    # the real case: permuting the parameters permutes nothing in the order
    r1 = _ranking(case[0], jac, pert)
    b = case[0]
    perm = np.random.default_rng(0).permutation(len(NAMES))
    scales = S.feature_scales(jac.values, jac.static, b.scenario.load)
    rp = S.rank([NAMES[i] for i in perm], jac.J[:, perm], (pert.perturbed - pert.base)[perm], scales)
    assert rp.ordered() == r1.ordered()
    assert sorted(r1.rank) == list(range(1, 11))
    # ties (no influence at all) keep the order of the names
    rz = S.rank(("a", "b", "c"), np.zeros((8, 3)), np.zeros((3, 8)), np.ones(8))
    assert rz.ordered() == ("a", "b", "c")


def test_least_sensitive_by_both_measures_share_two_names(case, jac, pert):
    r = _ranking(case[0], jac, pert)
    assert len(set(r.least_by("dlog")) & set(r.least_by("perturb"))) >= 2, (r.least_by("dlog"), r.least_by("perturb"))


def test_linear_limit_links_the_measures(case, jac, pert):
    """k_z is nearly linear over +50 %: the batch's Fz_max change is within 30 % of ln(1.5) J."""
    i, j = NAMES.index("k_z"), FEATURE_NAMES.index("Fz_max")
    lin = math.log(1.5) * jac.J[j, i]
    assert (pert.perturbed[i, j] - pert.base[j]) == pytest.approx(lin, rel=0.3)


def test_stiff_rotation_makes_theta_rigid(case):
    """Make the rim-ring rotation 1000x stiffer: k_theta and c_theta become the least
    influential and the suggestion is the RRT8 form (rigid theta)."""
    b, win, run_f, run_r = case
    p = b.params.replace(k_theta=1e3 * float(b.params.k_theta))
    # the wind-up mode now rings 30x faster: the solve's stages must hold it (RKC2's region is narrow
    # along the imaginary axis)
    run_f, run_r = (S.simulator(b, mode=m, params=p) for m in ("forward", "reverse"))
    j = S.feature_jacobian(run_f, p, b.extra, b.road, NAMES, win)
    pt = S.perturbation_study(run_r, p, b.extra, b.road, NAMES, win)
    r = S.rank(NAMES, j.J, pt.perturbed - pt.base, S.feature_scales(j.values, j.static, b.scenario.load))
    assert set(r.least(2)) == {"k_theta", "c_theta"}, r.ordered()
    red = S.suggest_reduction(r, RRT10, n_least=2)
    assert red.units == (("rigid theta", ("k_theta", "c_theta")),)
    assert red.final.rigid == frozenset({ROTATION}) and red.final.absent == frozenset()
    assert red.final.removed == RRT8.removed


def test_irrelevant_damper_becomes_absent(case):
    """c_theta at 1e-6 of its value has no influence left: first deletion = absent c_theta."""
    b, win, run_f, run_r = case
    p = b.params.replace(c_theta=1e-6 * float(b.params.c_theta))
    j = S.feature_jacobian(run_f, p, b.extra, b.road, NAMES, win)
    pt = S.perturbation_study(run_r, p, b.extra, b.road, NAMES, win)
    r = S.rank(NAMES, j.J, pt.perturbed - pt.base, S.feature_scales(j.values, j.static, b.scenario.load))
    assert r.least(1) == ("c_theta",)
    red = S.suggest_reduction(r, RRT10, n_least=1)
    assert red.units == (("absent c_theta", ("c_theta",)),)
    assert red.final.absent == frozenset({"c_theta"}) and not red.final.rigid


def _fake_ranking(order_most_first):
    n = len(order_most_first)
    comb = np.linspace(1.0, 0.1, n)
    return S.Ranking(tuple(order_most_first), comb, comb, comb, np.arange(1, n + 1))


def test_reduction_mapping_rules():
    r = _fake_ranking(["k_x", "k_vr", "c_vr", "k_cr", "c_cr", "k_z", "c_x", "k_theta", "c_z", "c_theta"])
    red = S.suggest_reduction(r, RRT10, n_least=3)  # least first: c_theta, c_z, k_theta
    assert red.considered == ("c_theta", "c_z", "k_theta")
    assert red.units == (("absent c_z", ("c_z",)), ("rigid theta", ("k_theta", "c_theta")))
    assert [s.removed for s in red.steps] == [("c_z",), ("c_theta", "c_z", "k_theta")]
    assert red.final.removed == ("c_theta", "c_z", "k_theta")  # = RRT7
    r = _fake_ranking(["k_x", "c_theta", "k_vr", "c_vr", "k_cr", "c_cr", "c_x", "c_z", "k_theta", "k_z"])
    red = S.suggest_reduction(r, RRT10, n_least=3)  # k_z, k_theta (alone), c_z
    assert set(red.skipped) == {"k_z", "k_theta"}
    assert red.units == (("absent c_z", ("c_z",)),)
    r = _fake_ranking(["k_z", "m_ring"])
    red = S.suggest_reduction(r, RRT10, n_least=1)
    assert red.steps == () and "not a coupling" in red.skipped["m_ring"]


def test_check_free_rules(case):
    b = case[0]
    assert S.parse_free(None, b.params, RRT10) == COUPLING_NAMES
    assert S.parse_free(None, b.params, RRT8) == tuple(n for n in COUPLING_NAMES if n not in ("k_theta", "c_theta"))
    assert S.parse_free("m_rim, k_contact,mu", b.params, RRT10) == ("m_rim", "k_contact", "mu")
    for text, word in (("foo", "not a tyre parameter"), ("r_eff", "cannot be free"), ("a_e", "cannot be free"),
                       ("k_x,k_x", "twice"), ("", "empty")):
        with pytest.raises(ValueError, match=word):
            S.parse_free(text, b.params, RRT10)
    with pytest.raises(ValueError, match="removes it"):
        S.parse_free("k_theta", b.params, RRT8)
    with pytest.raises(ValueError, match="must be > 0"):
        S.check_free(["c_x"], b.params.replace(c_x=0.0), RRT10)


def test_modal_sensitivity_of_single_spring_modes(case):
    """A mode on one spring: f = sqrt(k/m)/2pi, so d f / d ln k = f / 2."""
    b = case[0]
    rows = S.modal_sensitivity(b.params, RRT10, b.scenario.load, ("k_z", "k_theta", "c_z"))
    by = {(r["condition"], r["mode"]): r for r in rows}
    vert = by[("unloaded", "belt vertical (ring z)")]
    wind = by[("unloaded", "belt windup (ring rotation)")]
    assert vert["dlog"]["k_z"] == pytest.approx(vert["frequency_hz"] / 2, rel=0.02)
    assert wind["dlog"]["k_theta"] == pytest.approx(wind["frequency_hz"] / 2, rel=0.02)
    assert vert["dlog"]["c_z"] == 0.0  # undamped natural frequency
    assert vert["dlog_zeta"]["c_z"] == pytest.approx(vert["damping_ratio"], rel=0.02)  # zeta is linear in c


def _run_cli(args, capsys):
    code = main(args)
    return code, capsys.readouterr()


def test_sensitivity_command_writes_files(tmp_path, capsys):
    out = tmp_path / "sens"
    code, cap = _run_cli(["sensitivity", *CLI_SHORT, "--free", "k_z,c_theta,c_cr", "--n-least", "1",
                          "--out", str(out)], capsys)
    assert code == 0, cap.err
    for f in ("sensitivity.csv", "summary.json", "sensitivity.png", "modal_sensitivity.csv"):
        assert (out / f).is_file(), f
    with open(out / "sensitivity.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == (["param", "value"] + [f"dlog_{f}" for f in FEATURE_NAMES]
                       + [f"perturb50_{f}" for f in FEATURE_NAMES]
                       + ["score_dlog", "score_perturb50", "score_combined", "rank"])
    assert sorted(r[0] for r in rows[1:]) == ["c_cr", "c_theta", "k_z"]
    assert [int(r[-1]) for r in rows[1:]] == [1, 2, 3]
    s = json.loads((out / "summary.json").read_text())
    assert s["wall_s"] > 0 and s["ranking"]["order"][0] == "k_z"
    assert s["reduction"]["check"] and "accepted" in s["reduction"]["check"][0]
    assert not any(n.startswith(".") for n in os.listdir(out))  # no temporary files left


@pytest.mark.parametrize("args, word", [
    (["--free", "k_x,foo"], "'foo' is not a tyre parameter"),
    (["--free", "r_free"], "cannot be free"),
    (["--free", "k_x,k_x"], "twice"),
    (["--model", "rrt8", "--free", "c_theta"], "removes it"),
    (["--n-least", "0"], "--n-least"),
    (["--load", "-5"], "--load"),
])
def test_sensitivity_bad_input_exit_2_one_line_nothing_written(tmp_path, capsys, args, word):
    out = tmp_path / "never"
    code, cap = _run_cli(["sensitivity", *CLI_SHORT, *args, "--out", str(out)], capsys)
    assert code == 2
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and word in lines[0] and "Traceback" not in cap.err
    assert not out.exists()


def test_experiment_unknown_name_exit_2(tmp_path, capsys):
    out = tmp_path / "never"
    code, cap = _run_cli(["experiment", "no-such", "--out", str(out)], capsys)
    assert code == 2 and "'no-such' is unknown" in cap.err and len(cap.err.strip().splitlines()) == 1
    assert not out.exists()


def test_experiment_registry():
    from jaxtyre.experiments import EXPERIMENTS
    from jaxtyre.experiments import paper_reduction

    assert EXPERIMENTS["paper-reduction"] is paper_reduction.run
