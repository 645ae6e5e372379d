"""The uncertainty of a fit (`jaxtyre.uncertainty`, `fit.uncertainty_at`): the closed-form linear
case, a recovery with a hidden truth and 1 % noise, a parameter pinned at its bound, and what
`jaxtyre fit` writes (summary.json, the fitted.toml comments)."""

import json

import numpy as np
import pytest

import jaxtyre as jt
from jaxtyre import uncertainty as unc
from jaxtyre.models.rigid_ring.paramfile import load_params_file, write_params_file

TRUTH = {"k_vr": 1.2, "c_z": 0.8, "k_x": 1.15}  # factors on frey_ps2; m_tread stays: the test hardly sees it
FREE = ("k_vr", "c_z", "k_x", "m_tread")


# ----------------------------------------------------------------------------- closed form

def _linear_problem(seed=0, n=(300, 200), sigma=(0.5, 2.0)):
    """r(u) = A u - y, two groups with their own noise; returns A, y, groups and the OLS optimum."""
    rng = np.random.default_rng(seed)
    N = sum(n)
    A = rng.standard_normal((N, 3)) * np.array([1.0, 3.0, 0.2])
    A[:, 1] += 0.5 * A[:, 0]  # correlated columns
    groups = np.repeat(np.arange(len(n)), n)
    y = A @ np.array([0.3, -0.2, 0.7]) + np.asarray(sigma)[groups] * rng.standard_normal(N)
    return A, y, groups


def test_noise_estimate_shares_the_degrees_of_freedom():
    r = np.array([1.0, -1.0, 2.0, 0.0, 2.0, -2.0])
    groups = np.array([0, 0, 1, 1, 1, 1])
    sigma, n, dof = unc.noise(r, groups, 3)
    np.testing.assert_array_equal(n, [2, 4])
    np.testing.assert_allclose(dof, [2 - 3 * 2 / 6, 4 - 3 * 4 / 6])
    np.testing.assert_allclose(sigma, np.sqrt([2.0 / 1.0, 12.0 / 2.0]))


def test_linear_least_squares_gives_the_textbook_covariance():
    A, y, groups = _linear_problem()
    d = np.array([2.0, 5.0, 0.5])  # dx/du: a log coordinate's (hi - lo)
    u_hat = np.linalg.lstsq(A, y, rcond=None)[0]  # u in [0, 1]: shift it there, the residuals do not care
    r = A @ u_hat - y
    u = np.full(3, 0.5)
    s = unc.summarise(A, r, groups, ("a", "b", "c"), np.array([1.0, 2.0, 3.0]), u, np.diag(d))
    # expected: sigma_g^2 = RSS_g / (n_g - p n_g / N); C_u = (A^T W A)^-1; C_x = D C_u D
    N, p = r.size, 3
    sig2 = np.array([np.sum(r[groups == g] ** 2) / (np.sum(groups == g) * (1 - p / N)) for g in (0, 1)])
    Aw = A / np.sqrt(sig2[groups])[:, None]
    C = np.diag(d) @ np.linalg.inv(Aw.T @ Aw) @ np.diag(d)
    std = np.sqrt(np.diag(C))
    got = [s["parameters"][n]["std_log"] for n in "abc"]
    np.testing.assert_allclose(got, std, rtol=1e-10)
    corr = C / np.outer(std, std)
    np.testing.assert_allclose(np.array(s["correlation"]["matrix"], float), corr, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose([x["sigma"] for x in s["noise"]], np.sqrt(sig2), rtol=1e-12)
    e = s["parameters"]["b"]
    assert e["ci95"] == pytest.approx([2.0 * np.exp(-unc.Z95 * std[1]), 2.0 * np.exp(unc.Z95 * std[1])])
    assert s["free_directions"] == []  # every direction well determined (std < 1)
    # a linear coordinate gets a linear interval
    lin = unc.summarise(A, r, groups, ("a", "b", "c"), np.array([1.0, 2.0, 3.0]), u, np.diag(d),
                        linear=[False, True, False])
    assert lin["parameters"]["b"]["ci95"] == pytest.approx([2.0 - unc.Z95 * std[1], 2.0 + unc.Z95 * std[1]])


def test_undetermined_directions_are_named_in_parameter_terms():
    A, y, groups = _linear_problem(seed=1)
    # columns: a, b where only ln a + ln b matters, c without any effect, d well determined
    J = np.column_stack([A[:, 0], A[:, 0], np.zeros(len(y)), A[:, 2]])
    r = 0.01 * np.random.default_rng(2).standard_normal(len(y))
    s = unc.summarise(J, r, groups, ("k_a", "k_b", "k_c", "k_d"), np.ones(4), np.full(4, 0.5), np.eye(4))
    texts = sorted(d["text"] for d in s["free_directions"])
    assert texts == ["k_a and k_b: only ln k_a + ln k_b is determined", "k_c: not determined"]
    for n in ("k_a", "k_b", "k_c"):
        e = s["parameters"][n]
        assert not e["determined"] and not e["identifiable"] and e["std_log"] is None and e["ci95"] is None
    assert s["parameters"]["k_d"]["identifiable"]
    assert s["correlation"]["matrix"][0][3] is None and s["correlation"]["matrix"][3][3] == 1.0
    assert unc.comment(s["parameters"]["k_c"]) == "not determined by these tests"


def test_a_parameter_at_its_bound_is_not_identifiable():
    A, y, groups = _linear_problem()
    r = A @ np.linalg.lstsq(A, y, rcond=None)[0] - y
    s = unc.summarise(A, r, groups, ("a", "b", "c"), np.ones(3), np.array([0.0, 0.5, 1.0 - 1e-4]), np.eye(3))
    a, b, c = (s["parameters"][n] for n in "abc")
    assert a["at_bound"] and a["bound"] == "lower" and not a["identifiable"]
    assert c["at_bound"] and c["bound"] == "upper" and not c["identifiable"]
    assert not b["at_bound"] and b["identifiable"]
    assert unc.comment(c) == "at the upper bound"


# ----------------------------------------------------------------------------- rigid ring recovery

@pytest.fixture(scope="module")
def hidden(tmp_path_factory):
    """One 0.3 s RRT10 cleat test of frey_ps2 with a hidden truth and 1 % noise (seed 7), and its CSV."""
    b = jt.build(jt.Scenario(model="rrt10", tyre="frey_ps2", speed_kmh=10, load=5778, duration=0.3))
    truth = b.params.replace(**{n: float(getattr(b.params, n)) * f for n, f in TRUTH.items()})
    tr = b(truth)
    t, fx, fz = (np.asarray(x) for x in (tr.t, tr.Fx, tr.Fz))
    rng = np.random.default_rng(7)
    fx = fx + 0.01 * np.ptp(fx) * rng.standard_normal(t.size)
    fz = fz + 0.01 * np.ptp(fz) * rng.standard_normal(t.size)
    path = tmp_path_factory.mktemp("hidden") / "hidden.csv"
    np.savetxt(path, np.column_stack([t, fx, fz]), delimiter=",", header="t_s,Fx_N,Fz_N", comments="")
    return b, truth, jt.Measurement(t, fx, fz, name="hidden"), str(path)


def test_recovery_truth_within_three_sigma_and_the_unseen_parameter_flagged(hidden):
    b, truth, m, _ = hidden
    bounds = {n: (0.5 * float(getattr(b.params, n)), 2.0 * float(getattr(b.params, n))) for n in TRUTH}
    r = jt.fit(b, [m], free=list(FREE), population=16, generations=6, std0=0.1, refine="lm", refine_steps=40,
               loss="trace", bounds=bounds, seed=0)
    assert r.summary["refine"] == "lm"
    called = [n for n in FREE if r.identifiable[n]]
    assert set(TRUTH) <= set(called), (r.std_log, r.summary["uncertainty"])
    for n in called:
        z = abs(np.log(float(getattr(r.params, n)) / float(getattr(truth, n)))) / r.std_log[n]
        assert z < 3.0, (n, z, r.std_log[n])
        lo, hi = r.ci95[n]
        assert lo < float(getattr(r.params, n)) < hi
    assert not r.identifiable["m_tread"]  # the cleat test hardly sees the tread mass
    assert r.correlation.shape == (4, 4) and np.allclose(np.diag(r.correlation)[[0, 1, 2]], 1.0)
    assert isinstance(r.free_directions, list)


# ----------------------------------------------------------------------------- pinned at a bound (toy model)

@pytest.fixture(scope="module")
def toy():
    import jaxtyre.models as registry
    from toy_model import ToyModel

    registry.register("toy", ToyModel)
    yield ToyModel
    registry.MODELS.pop("toy")


def test_a_parameter_pinned_at_its_bound_is_reported_so(toy):
    b = jt.build(jt.Scenario(model="toy", road="cleat", speed_kmh=10.0, load=4000.0, duration=0.3))
    tr = b(b.params.replace(k=2.6e5))
    m = jt.Measurement(np.asarray(tr.t), np.asarray(tr.Fx), np.asarray(tr.Fz), name="hidden")
    # the truth (2.6e5) lies above k's upper bound: the fit ends on it
    r = jt.fit(b, [m], free=["k", "c"], population=8, generations=10, refine="none", seed=0,
               bounds={"k": (1.0e5, 2.2e5)})
    u = r.summary["uncertainty"]
    assert u["k"]["at_bound"] and u["k"]["bound"] == "upper" and not r.identifiable["k"]
    assert float(r.params.k) == pytest.approx(2.2e5, rel=1e-3)
    assert not u["c"]["at_bound"]


# ----------------------------------------------------------------------------- the command line

def test_fit_command_writes_the_uncertainty(hidden, tmp_path):
    from helpers import cli

    _, _, _, path = hidden
    out = tmp_path / "fit"
    rc, stdout, err = cli("fit", "--measured", path, "--free", ",".join(FREE), "--population", "8",
                          "--generations", "2", "--refine", "none", "--duration", "0.3", "--no-progress",
                          "--out", out)
    assert rc == 0, err
    s = json.loads((out / "summary.json").read_text())
    assert s["refine"] == "none"
    assert set(s["uncertainty"]) == set(FREE)
    for n, e in s["uncertainty"].items():
        assert {"value", "std_log", "ci95", "identifiable", "at_bound"} <= set(e), n
        assert e["value"] == pytest.approx(s["fitted"][n], rel=1e-12)
    assert s["correlation"]["names"] == list(FREE) and len(s["correlation"]["matrix"]) == 4
    assert isinstance(s["free_directions"], list)
    assert set(s["tests"][0]["noise_sigma_N"]) == {"Fx", "Fz"}
    assert "uncertainty (1 sigma" in stdout
    text = (out / "fitted.toml").read_text()
    notes = {ln.split(" = ")[0]: ln.split("  # ", 1)[1] for ln in text.splitlines() if "  # " in ln}
    assert set(notes) == set(FREE)
    for n, note in notes.items():
        e = s["uncertainty"][n]
        assert note == unc.comment(e), n
    assert notes["k_x"].startswith("+- ") and notes["k_x"].endswith(" % (1 sigma)")
    back = load_params_file(out / "fitted.toml")  # the comments are TOML comments
    assert back["k_x"] == s["fitted"]["k_x"]


def test_params_file_comments_change_nothing_else(tmp_path):
    from jaxtyre.models.rigid_ring.tyres import tyre

    p = tyre("frey_ps2", 5778.0)
    plain, none, noted = tmp_path / "a.toml", tmp_path / "b.toml", tmp_path / "c.toml"
    write_params_file(plain, p, None, "head")
    write_params_file(none, p, None, "head", comments={})
    write_params_file(noted, p, None, "head", comments={"k_x": "+- 3.1 % (1 sigma)", "c_cr": "at the upper bound"})
    assert plain.read_bytes() == none.read_bytes()
    a, c = plain.read_text().splitlines(), noted.read_text().splitlines()
    assert [ln.split("  # ")[0] for ln in c] == a
    assert "k_x = 1354447.0  # +- 3.1 % (1 sigma)" in c or any(ln.endswith("# +- 3.1 % (1 sigma)") for ln in c)
    assert load_params_file(noted) == load_params_file(plain)
