"""The enveloping geometry in MF-Swift's dimensionless form (`jaxtyre.models.rigid_ring.ratios`)
and the run-based cam kernel (`road.envelope.envelope_runs`).

Independent checks: the run kernel against the dense grid max of `road.envelope` on a cleat,
a step and a road with single-sample bumps (values and gradients); the ratio law against the
pressure rule of frey_ps2 away from the reference load and against MF-Swift's formula with
the deflection of the series springs worked out by hand for the TNO tyre; the derivative of
the fit's objective with respect to each ratio against central differences of separate
solves; `fitted.toml`'s `[geometry]` at another load; bad bounds refused with one line.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import cli

import jaxtyre as jt
from jaxtyre import road
from jaxtyre.constants import G
from jaxtyre.models.rigid_ring.ratios import RATIO_NAMES, apply_ratios, ratios_of
from jaxtyre.road.envelope import CamRuns, envelope_runs
from jaxtyre.models.rigid_ring.tyres import TNO, tyre


def _profiles():
    rng = np.random.default_rng(3)
    z = np.zeros(3000)
    z[1000:1040] = 0.01
    z[1500:1510] = rng.normal(0.0, 0.003, 10)  # single samples, not runs
    z[2000:] = 0.02  # a step up to the end
    return {"cleat": road.cleat(height=0.0095, length=0.019), "step": road.step(height=0.01),
            "mixed": road.Profile(-0.75, 0.5e-3, z)}


@pytest.mark.parametrize("name", ["cleat", "step", "mixed"])
def test_the_run_kernel_is_the_dense_grid_max(name):
    prof = _profiles()[name]
    runs = CamRuns.of(prof.z)
    assert runs.count < 30
    for a_e, l_s in ((0.2, 0.05), (0.49, 0.13)):
        K = int(math.ceil(a_e / prof.dx)) + 3
        dense = road.envelope(prof, a_e, 0.32, 1.5, l_s, max_half_window=K)
        fast = envelope_runs(prof, runs, a_e, 0.32, 1.5, l_s, K)
        for f in ("w", "tan_beta", "dwdx"):
            assert float(jnp.max(jnp.abs(getattr(dense, f) - getattr(fast, f)))) < 1e-12, (name, f)

    def total(fn):
        return jax.grad(lambda a, b, c, ls: fn(a, b, c, ls).w.sum() + fn(a, b, c, ls).tan_beta.sum(),
                        argnums=(0, 1, 2, 3))(0.15, 0.1, 1.6, 0.09)

    g_dense = total(lambda a, b, c, ls: road.envelope(prof, a, b, c, ls, max_half_window=320))
    g_fast = total(lambda a, b, c, ls: envelope_runs(prof, runs, a, b, c, ls, 320))
    np.testing.assert_allclose(np.array(g_fast), np.array(g_dense), rtol=1e-10, atol=1e-12)


def test_frey_ratio_law_follows_the_pressure_rule_away_from_the_reference_load():
    """frey's half length is load / (2 p w) (linear in the load); its ratios, taken at 5778 N, are
    linear in the model's deflection, which has offsets: gravity, and the tread's compression
    (seed 002 Eq. 3 over a patch that grows with the load: p h / (P E), 0.6 mm at any load). At
    3000 and 7000 N they agree with the pressure rule to 2.4 % and 0.5 % (measured; asserted 3 %)."""
    p0 = tyre("frey_ps2", 5778.0)
    r = ratios_of(p0, 5778.0, "frey_ps2")
    assert r["q_ra1"] == 0.0
    for load in (3000.0, 7000.0):
        p = tyre("frey_ps2", load)
        q = apply_ratios(p, load, r)
        assert float(q.a_half) == pytest.approx(float(p.a_half), rel=3e-2)
        assert float(q.l_s) == pytest.approx(r["ellips_shift"] * float(q.a_half), rel=1e-12)
        assert float(q.a_e) == pytest.approx(TNO.ELLIPS_LENGTH * float(p.r_free), rel=1e-12)


def test_tno_ratio_law_is_mfswift_with_the_series_deflection():
    load = 3500.0
    p = tyre("tno_205_60r15", load)
    r = ratios_of(p, load, "tno_205_60r15")
    assert (r["q_ra1"], r["q_ra2"]) == (TNO.Q_RA1, TNO.Q_RA2)
    k_z, k_vr, k_c = float(p.k_z), float(p.k_vr), float(p.k_contact)
    rho = load / k_z + (load + float(p.m_ring) * G) / k_vr + (load + (float(p.m_ring) + float(p.m_tread)) * G) / k_c
    r0 = float(p.r_free)
    a = r0 * (TNO.Q_RA2 * rho / r0 + TNO.Q_RA1 * math.sqrt(rho / r0))
    q = apply_ratios(p, load, r)
    assert float(q.a_half) == pytest.approx(a, rel=1e-12)
    assert float(q.a_half) == pytest.approx(float(p.a_half), rel=0.03)  # .tir's F/Cz deflection: 1-2 % shorter


SCN = jt.Scenario(duration=0.3, sample_rate=1000.0)


def test_objective_gradient_in_each_ratio_against_central_differences():
    from jaxtyre.fit import build_for_fit
    from jaxtyre.identify import Space, build_test, make_objective
    from jaxtyre.models.rigid_ring.ratios import tyre_ratios

    free = ("k_z",) + RATIO_NAMES
    b = build_for_fit(SCN, free)
    ratios = tyre_ratios(SCN, b.params)
    ratios["q_ra1"] = 0.3  # both terms of the law present (frey has none of the square-root one)
    other = {**ratios, "ellips_shift": 1.6, "ellips_length": 1.2}
    tr = b(apply_ratios(b.params, SCN.load, other))
    test = build_test("wide cams", b, np.asarray(tr.t), np.asarray(tr.Fx), np.asarray(tr.Fz))
    space = Space.make(b.params, free, dict((n, (lo, hi)) for n, lo, hi in b.model.geometry), bounds_of=b.model.default_bounds,
                       check=b.model.check_free, ratios=ratios)
    f = jax.jit(make_objective([test], space, b.params, "trace", forward_mode=True))
    u = jnp.asarray(space.from_params(b.params))
    g = np.asarray(jax.jacfwd(f)(u))
    h = 1e-5
    for j, n in enumerate(free):
        e = np.zeros(len(free))
        e[j] = h
        fd = (float(f(u + e)) - float(f(u - e))) / (2 * h)
        assert abs(fd) > 1e-4, (n, fd)  # each ratio moves the loss
        assert g[j] == pytest.approx(fd, rel=2e-3), n


def test_fitted_geometry_is_used_at_another_load(tmp_path):
    """A parameter file's [geometry] rebuilds the cams and the contact half length at the run's load
    (over the file's flat lengths), and reads back exactly."""
    from jaxtyre.models.rigid_ring.paramfile import load_params_file, write_params_file
    from jaxtyre.models.rigid_ring.load import load_tyre

    p = tyre("frey_ps2", 5778.0)
    geo = {**ratios_of(p, 5778.0, "frey_ps2"), "ellips_shift": 1.7, "q_ra1": 0.25, "ellips_order": 1.9}
    path = tmp_path / "fitted.toml"
    write_params_file(path, p, None, "a test", geometry=geo)
    d = load_params_file(path)
    assert {n: d[n] for n in RATIO_NAMES} == geo
    q, _ = load_tyre("frey_ps2", 4000.0, str(path))
    r0 = float(p.r_free)
    from jaxtyre.models.rigid_ring.equations import static_deflection

    rho = float(static_deflection(q, 4000.0))
    a = r0 * (geo["q_ra2"] * rho / r0 + geo["q_ra1"] * math.sqrt(rho / r0))
    assert float(q.a_half) == pytest.approx(a, rel=1e-12)
    assert float(q.l_s) == pytest.approx(1.7 * a, rel=1e-12)
    assert float(q.c_e) == 1.9
    rc, out, err = cli("simulate", "--params", path, "--load", 4000, "--speed", 30, "--duration", 0.2,
                       "--out", tmp_path / "sim")
    assert rc == 0, err
    import json

    s = json.loads((tmp_path / "sim" / "summary.json").read_text())
    assert s["params"]["l_s"] == pytest.approx(float(q.l_s), rel=1e-12)


@pytest.mark.parametrize("text, word", [
    ("[geometry]\nellips_order = 1.0\n", "must be > 1"),
    ("[geometry]\nellips_length = -0.5\n", "unloaded radii"),
    ("[geometry]\nellips_length = 4.0\n", "unloaded radii"),
    ("[geometry]\nellips_shift = 0\n", "must be > 0"),
    ("[geometry]\nq_ra1 = -0.1\n", ">= 0"),
    ("[geometry]\nellips_lenght = 1.2\n", "unknown parameter 'ellips_lenght'"),
])
def test_bad_geometry_in_a_parameter_file(tmp_path, text, word):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    rc, out, err = cli("simulate", "--params", path, "--out", tmp_path / "o", "--duration", 0.1)
    assert rc == 2
    assert word in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("bounds, word", [
    ({"ellips_order": (0.8, 3.0)}, "must be > 1"),
    ({"ellips_length": (0.5, 3.5)}, "unloaded radii"),
    ({"ellips_height": (-0.1, 1.0)}, "must be > 0"),
    ({"ellips_shift": (1.0, 0.5)}, "lower < upper"),
    ({"ellips_shift": (0.5, 2.0), "l_s": (0.03, 0.2)}, "not both"),
])
def test_bad_geometry_bounds(bounds, word):
    from jaxtyre.models.rigid_ring.equations import RRT10
    from jaxtyre.models.rigid_ring.model import RigidRingModel

    with pytest.raises(ValueError, match=word):
        RigidRingModel(RRT10).build(SCN, geometry=bounds)


@pytest.mark.parametrize("extra, word", [
    (["--free", "k_z,ellips_order", "--bounds", "B:ellips_order = [0.8, 3.0]"], "must be > 1"),
    (["--free", "k_z,ellips_length", "--bounds", "B:ellips_length = [0.5, 3.5]"], "unloaded radii"),
    (["--free", "k_z,ellips_shift", "--bounds", "B:ellips_shift = [-1.0, 2.0]"], "lower"),
    (["--free", "k_z,ellips_lenght"], "ellips_lenght"),
])
def test_fit_refuses_bad_geometry_with_one_line(tmp_path, extra, word):
    from helpers import synthetic_rrt7_test

    meas = synthetic_rrt7_test(tmp_path)
    args = []
    for a in extra:
        if a.startswith("B:"):
            (tmp_path / "b.toml").write_text(a[2:] + "\n")
            a = tmp_path / "b.toml"
        args.append(a)
    rc, out, err = cli("fit", "--measured", meas, *args, "--population", 4, "--generations", 1,
                       "--out", tmp_path / "fit", "--no-progress")
    assert rc == 2, err
    assert word in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "fit").exists()
