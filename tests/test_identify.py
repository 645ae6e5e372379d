"""Identification: loss facts, the search's robustness and reproducibility, and `jaxtyre fit`.

A short cleat test (0.3 s, 1 kHz, dt 1e-4) keeps the compiled functions small; the
synthetic 'measurement' is made here from a known parameter set.
"""

import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtyre  # noqa: F401
from jaxtyre.cli import main
from jaxtyre.fit import FitOptions, build_tests
from jaxtyre.models import get_model
from jaxtyre.identify import PENALTY, Space, make_objective, population_evaluator, search
from jaxtyre.scenario import Scenario
from jaxtyre.simulate import simulate
from jaxtyre.models.rigid_ring.tyres import tyre

SHORT = dict(duration=0.3, t_obstacle=0.15, sample_rate=1000.0, dt=1e-4)
TRUTH = {"k_x": 1.2, "c_z": 1.3, "k_vr": 0.9, "c_cr": 0.8}  # factors on frey_ps2

RRT10_BOUNDS = get_model("rrt10").default_bounds  # the seed paper's coupling bounds


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    """Clean and noisy synthetic tests and the truth parameter file."""
    d = tmp_path_factory.mktemp("meas")
    from jaxtyre.models.rigid_ring.tyres import tyre

    base = tyre("frey_ps2", 5778.0)
    truth = d / "truth.toml"
    truth.write_text("".join(f"{n} = {float(getattr(base, n)) * f!r}\n" for n, f in TRUTH.items()))
    cols, _, _ = simulate(Scenario(params_file=str(truth), **SHORT))
    rng = np.random.default_rng(1)
    out = {}
    for name, noise in (("clean", 0.0), ("noisy", 0.01)):
        fx = cols["Fx_N"] + noise * np.ptp(cols["Fx_N"]) * rng.standard_normal(cols["t_s"].size)
        fz = cols["Fz_N"] + noise * np.ptp(cols["Fz_N"]) * rng.standard_normal(cols["t_s"].size)
        path = d / f"{name}.csv"
        np.savetxt(path, np.column_stack([cols["t_s"], fx, fz]), delimiter=",", header="t_s,Fx_N,Fz_N", comments="")
        out[name] = str(path)
    out["truth"] = str(truth)
    out["dir"] = d
    return out


def _problem(path, free=("k_x", "c_z", "k_vr", "c_cr"), bounds=None):
    opts = FitOptions(measured=(path,), scenario=Scenario(**{k: v for k, v in SHORT.items() if k != "duration"}))
    tests = build_tests(opts)
    base = tests[0].built.params
    return tests, base, Space.make(base, free, bounds, bounds_of=RRT10_BOUNDS)


def _u_truth(space, base):
    return space.from_params(base.replace(**{n: float(getattr(base, n)) * TRUTH[n] for n in space.names}))


def test_loss_vanishes_at_the_truth_on_clean_data(measured):
    tests, base, space = _problem(measured["clean"])
    u_true = _u_truth(space, base)
    for kind in ("peaks", "trace", "both"):
        f = jax.jit(make_objective(tests, space, base, kind))
        assert float(f(u_true)) < 1e-12, kind
        assert float(f(space.from_params(base))) > 1e-5, kind  # the start is not the truth


def test_smooth_loss_tends_to_the_exact_loss(measured):
    tests, base, space = _problem(measured["noisy"])
    u = space.from_params(base)
    exact = float(jax.jit(make_objective(tests, space, base, "peaks"))(u))
    gaps = [abs(float(jax.jit(make_objective(tests, space, base, "peaks", smooth_tau=tau))(u)) - exact)
            for tau in (1e-2, 1e-3, 1e-4)]  # (near 3e-2 the bias changes sign: measured +3 %, -11 % at 1e-2)
    assert gaps[0] > gaps[1] > gaps[2]
    assert gaps[2] < 0.05 * exact


def test_diverging_members_get_a_finite_penalty(measured):
    # k_vr up to 1e11 N/m: a 0.15 kg tread mass on it cannot survive dt = 1e-4 s
    tests, base, space = _problem(measured["noisy"], bounds={"k_vr": (1e5, 1e11)})
    evaluate = population_evaluator(make_objective(tests, space, base), 10)
    u = np.tile(space.from_params(base), (10, 1))
    u[:3, space.names.index("k_vr")] = 1.0  # 30 % of the population explodes
    losses = np.asarray(evaluate(u))
    assert np.all(losses[:3] == PENALTY)
    assert np.all(np.isfinite(losses)) and np.all(losses[3:] < 1.0)
    res = search(evaluate, u[5], 10, 2, seed=0, std0=0.3, progress=False)
    assert np.isfinite(res.best_loss) and res.best_loss < PENALTY


def test_kill_and_resume_gives_the_same_search(measured, tmp_path):
    tests, base, space = _problem(measured["noisy"])
    evaluate = population_evaluator(make_objective(tests, space, base), 8)
    u0 = space.from_params(base)
    whole = search(evaluate, u0, 8, 4, seed=3, progress=False)
    ck = str(tmp_path / "ck.npz")
    search(evaluate, u0, 8, 2, seed=3, checkpoint=ck, progress=False, meta={"run": 1})
    resumed = search(evaluate, u0, 8, 4, seed=3, checkpoint=ck, resume=True, progress=False, meta={"run": 1})
    np.testing.assert_array_equal(resumed.best_u, whole.best_u)
    np.testing.assert_array_equal(np.asarray(resumed.history)[:, :4], np.asarray(whole.history)[:, :4])
    with pytest.raises(ValueError, match="other settings"):
        search(evaluate, u0, 8, 4, seed=4, checkpoint=ck, resume=True, progress=False, meta={"run": 1})


def _fit_args(meas, out, *extra):
    return ["fit", "--measured", meas, "--free", "k_x,c_z,k_vr,c_cr", "--population", "8", "--generations", "2",
            "--refine-steps", "3", "--t-obstacle", "0.15", "--sample-rate", "1000", "--dt", "1e-4",
            "--no-progress", "--out", str(out), *extra]


def test_fit_command_lowers_the_loss_and_writes_a_loadable_file(measured, tmp_path):
    out = tmp_path / "fit"
    # the fitted test again as a held-out one: one plain simulation of the result (not the
    # population evaluator) must give the same NRMSE
    assert main(_fit_args(measured["noisy"], out, "--validate", measured["noisy"])) == 0
    for f in ("fitted.toml", "history.csv", "summary.json", "fit.png"):
        assert (out / f).is_file(), f
    s = json.loads((out / "summary.json").read_text())
    assert s["loss_final"] < s["loss_initial"]
    assert s["evaluations"] >= 8 * 2
    assert {"loss_initial", "loss_final", "evaluations", "wall_s"} <= set(s)
    assert s["tests"][0]["features_measured"]["Fz_max"] > 5778
    (v,) = s["validation"]
    assert v["nrmse_Fz"] == pytest.approx(s["tests"][0]["nrmse_Fz"], rel=1e-9)
    assert v["nrmse_Fx"] == pytest.approx(s["tests"][0]["nrmse_Fx"], rel=1e-9)
    # the fitted file is a complete tyre: simulate can run it as --tyre FILE
    sim = tmp_path / "sim"
    assert main(["simulate", "--tyre", str(out / "fitted.toml"), "--out", str(sim), "--duration", "0.3",
                 "--t-obstacle", "0.15", "--sample-rate", "1000"]) == 0
    # resuming a finished run reproduces its fitted parameters exactly
    before = (out / "fitted.toml").read_text().splitlines()[1:]
    assert main(_fit_args(measured["noisy"], out, "--resume")) == 0
    assert (out / "fitted.toml").read_text().splitlines()[1:] == before


def _write(path, text):
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("case", ["missing", "unsorted", "nan", "bounds", "free", "free_cam", "precision"])
def test_fit_bad_input(measured, tmp_path, capsys, case):
    good = measured["noisy"]
    extra = []
    meas = good
    if case == "missing":
        meas = _write(tmp_path / "m.csv", "t_s,Fx_N\n0,1\n0.001,2\n")
    elif case == "unsorted":
        meas = _write(tmp_path / "m.csv", "t_s,Fx_N,Fz_N\n" + "".join(f"{t},0,5778\n" for t in [0, 0.1, 0.05] + list(np.arange(0.2, 1, 0.1))))
    elif case == "nan":
        meas = _write(tmp_path / "m.csv", "t_s,Fx_N,Fz_N\n" + "".join(f"{t / 100},0,{'nan' if t == 5 else 5778}\n" for t in range(20)))
    elif case == "bounds":
        extra = ["--bounds", _write(tmp_path / "b.toml", "k_x = [1e7, 1e6]\n")]
    elif case == "precision":
        extra = ["--search-precision", "float16"]
    elif case in ("free", "free_cam"):
        bad = {"free": "kz", "free_cam": "a_half"}[case]  # unknown; used only by the tyre derivation
        args = _fit_args(good, tmp_path / "out")
        args[args.index("--free") + 1] = f"k_x,{bad}"
        assert main(args) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and bad in err[0]
        assert not (tmp_path / "out").exists()
        return
    capsys.readouterr()
    assert main(_fit_args(meas, tmp_path / "out", *extra)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    word = {"missing": "Fz_N", "unsorted": "increase", "nan": "finite", "bounds": "k_x",
            "precision": "float16"}[case]
    assert word in err[0]
    assert not (tmp_path / "out").exists()


def test_two_cpu_devices_give_the_same_fit(measured, tmp_path):
    """The population sharded over 2 CPU devices: same fitted parameters as on 1."""
    results = []
    for n in (1, 2):
        out = tmp_path / f"d{n}"
        env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={n}")
        code = ("import sys; from jaxtyre.cli import main; sys.exit(main(sys.argv[1:]))")
        args = _fit_args(measured["noisy"], out)
        args[args.index("--refine-steps") + 1] = "0"  # the search is what is sharded
        r = subprocess.run([sys.executable, "-c", code, *args], env=env,
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        s = json.loads((out / "summary.json").read_text())
        assert s["devices"] == n
        results.append(s)
    for name, v in results[0]["fitted"].items():
        assert results[1]["fitted"][name] == pytest.approx(v, rel=1e-9), name
    assert results[1]["loss_final"] == pytest.approx(results[0]["loss_final"], rel=1e-9)


def test_tests_at_two_loads_keep_their_own_load_dependent_parameters(tmp_path):
    """Each test's free parameters go onto its own tyre: traces made by frey_ps2 itself at
    4000 and 5778 N give zero loss at the start (the contact half length, cam spacing and
    tread mass differ between the two loads)."""
    kw = {k: v for k, v in SHORT.items() if k not in ("load", "duration")}
    paths = []
    for load in (5778.0, 4000.0):
        cols, _, _ = simulate(Scenario(load=load, duration=SHORT["duration"], **kw))
        path = tmp_path / f"t{load:g}.csv"
        np.savetxt(path, np.column_stack([cols["t_s"], cols["Fx_N"], cols["Fz_N"]]), delimiter=",",
                   header="t_s,Fx_N,Fz_N", comments="")
        paths.append(f"{path}@load={load:g}")
    opts = FitOptions(measured=tuple(paths), scenario=Scenario(**kw))
    tests = build_tests(opts)
    base = tests[0].built.params
    assert float(tests[1].built.params.a_half) < 0.8 * float(base.a_half)
    space = Space.make(base, ("k_x", "k_z"), bounds_of=RRT10_BOUNDS)
    f = jax.jit(make_objective(tests, space, base, "both"))
    assert float(f(space.from_params(base))) < 1e-12


@pytest.mark.parametrize("bounds, word", [
    ("c_e = [0.9, 3.0]", "order must be > 1"),
    ("a_e = [0.1, 5.0]", "unloaded radii"),
    ("l_s = [-0.1, 0.2]", "0 < lower"),
    ("l_s = [0.05, 2.0]", "diameter"),
], ids=["order", "too-long", "negative", "spacing"])
def test_fit_cam_bounds_outside_their_physical_range(measured, tmp_path, capsys, bounds, word):
    args = _fit_args(measured["noisy"], tmp_path / "out")
    args[args.index("--free") + 1] = "k_x,l_s,a_e,c_e"
    capsys.readouterr()
    assert main(args + ["--bounds", _write(tmp_path / "b.toml", bounds + "\n")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and word in err[0] and "Traceback" not in err[0], err
    assert not (tmp_path / "out").exists()


def test_steady_offsets_move_the_lead_in_to_the_free_rolling_state():
    """A record whose lead-in sits at Fx = -60 N and Fz = load + 30 N (rolling resistance and the
    rolling load of a rig), with a pulse after it: the shifts are +60 N and -30 N exactly, and the
    pulse is untouched by the choice of the lead-in's end."""
    from jaxtyre.measurement import steady_offsets

    t = np.arange(0, 0.5, 5e-4)
    pulse = np.where((t > 0.2) & (t < 0.3), 1000.0 * np.sin(np.pi * (t - 0.2) / 0.1), 0.0)
    fx, fz = -60.0 + pulse, 5808.0 + pulse
    for end in (0.1, 0.15, 0.2):
        assert steady_offsets(t, fx, fz, end, 5778.0, "t") == pytest.approx((60.0, -30.0), abs=1e-9)
    with pytest.raises(ValueError, match="inside the record"):
        steady_offsets(t, fx, fz, 0.6, 5778.0, "t")
    with pytest.raises(ValueError, match="at least 10"):
        steady_offsets(t, fx, fz, 0.002, 5778.0, "t")


def test_series_pair_coordinates_hold_the_series_stiffness_along_the_ratio():
    """Series coordinates: (ln K, ln r) with K the springs in series; moving r keeps 1/k_z + 1/k_vr."""
    base = tyre("frey_ps2", 5778.0)
    names = ("k_x", "k_z", "c_z", "k_vr", "k_cr")
    space = Space.make(base, names, bounds_of=RRT10_BOUNDS, series=(("k_z", "k_vr"), ("k_x", "k_cr")))
    u0 = space.from_params(base)
    back = space.values(jnp.asarray(u0))
    for n in names:
        assert float(back[n]) == pytest.approx(float(getattr(base, n)), rel=1e-12)
    compliance = 1 / float(base.k_z) + 1 / float(base.k_vr)
    for du in (-0.05, 0.08):
        v = space.values(jnp.asarray(u0).at[names.index("k_vr")].add(du))  # the ratio coordinate
        assert 1 / float(v["k_z"]) + 1 / float(v["k_vr"]) == pytest.approx(compliance, rel=1e-12)
        assert float(v["k_z"]) / float(v["k_vr"]) != pytest.approx(float(base.k_z) / float(base.k_vr), rel=1e-3)
        assert float(v["c_z"]) == pytest.approx(float(base.c_z), rel=1e-12)  # not in a pair
    with pytest.raises(ValueError, match="c_q is not free"):
        Space.make(base, names, bounds_of=RRT10_BOUNDS, series=(("k_z", "c_q"),))
    with pytest.raises(ValueError, match="more than one pair"):
        Space.make(base, names, bounds_of=RRT10_BOUNDS, series=(("k_z", "k_vr"), ("k_vr", "k_x")))


def test_float32_search_ranks_like_float64(measured):
    """The float32 objective (`--search-precision float32`) runs the solves in float32 and gives the
    float64 loss to within float32's rounding: forces good to ~1e-5 of their range against residuals
    of ~1 % make the loss good to a few 1e-3; the ranking of a population whose losses differ by
    more than that is the same."""
    from jaxtyre.identify import in_precision

    tests, base, space = _problem(measured["noisy"])
    b32 = in_precision(tests[0].built, "float32")
    assert b32.road.w.dtype == jnp.float32 and tests[0].built.road.w.dtype == jnp.float64
    u0 = space.from_params(base)
    U = np.clip(u0 + 0.1 * np.random.default_rng(3).standard_normal((6, u0.size)), 0, 1)
    f64 = jax.jit(jax.vmap(make_objective(tests, space, base, "both")))
    f32 = jax.jit(jax.vmap(make_objective(tests, space, base, "both", with_forces=True, precision="float32")))
    l64 = np.asarray(f64(U))
    l32, _ = f32(U)
    tr = b32(in_precision(base, "float32"))
    assert tr.Fx.dtype == jnp.float32 and tr.Fz.dtype == jnp.float32  # the solve runs in float32
    rel = np.abs(np.asarray(l32) / l64 - 1)
    assert np.all(rel > 0) and np.all(rel < 1e-2), rel  # not the float64 numbers, but close to them
    assert np.array_equal(np.argsort(np.asarray(l32)), np.argsort(l64))


def test_compile_ahead_gives_the_jitted_function_and_its_errors():
    """`CompileAhead` (the fit compiles the refinement's step while the search runs): the compiled
    function computes what the jitted one does, and an error in tracing reaches the caller."""
    from jaxtyre.identify import CompileAhead

    f = jax.jit(lambda x: jnp.cumsum(jnp.sin(x) ** 2, axis=-1))
    x = jnp.linspace(0.0, 3.0, 12).reshape(3, 4)
    ahead = CompileAhead(f, jax.ShapeDtypeStruct(x.shape, x.dtype))
    assert np.array_equal(np.asarray(ahead.result()(x)), np.asarray(f(x)))

    def bad(x):
        raise ValueError("rule broken in the trace")

    with pytest.raises(ValueError, match="rule broken in the trace"):
        CompileAhead(jax.jit(bad), jax.ShapeDtypeStruct((2,), jnp.float64)).result()
