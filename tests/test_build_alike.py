"""Tests built alike (`AbstractTyreModel.build_alike`) and solved as one (`model.solve_stacked`).

A fit over several speeds and loads builds them on one road grid, with one cam window and
one start, so that one vmapped solve runs them all. Each check is against something
computed another way: the alike builds against the tests built apart (their own grid,
window and start: starting earlier on the flat lead-in and rebuilding the cams over more
flat road must change nothing but rounding), the stacked solve against the builds called
one by one, and the fit's stacked objective against the objective of the tests built apart.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtyre as jt
from jaxtyre.fit import build_for_fit, build_for_fit_alike
from jaxtyre.identify import Space, build_test, make_objective
from jaxtyre.model import solve_stacked, stack_groups

BASE = jt.Scenario(model="rrt10", duration=0.25, sample_rate=1000.0)
POINTS = ((10.0, 5778.0), (30.0, 4000.0), (20.0, 4900.0))
FREE = ("k_vr", "c_vr", "k_z", "ellips_length", "q_ra1")


@pytest.fixture(scope="module")
def scenarios():
    return [dataclasses.replace(BASE, speed_kmh=v, load=w) for v, w in POINTS]


@pytest.fixture(scope="module")
def alike(scenarios):
    return build_for_fit_alike(scenarios, FREE)


@pytest.fixture(scope="module")
def apart(scenarios):
    return [build_for_fit(s, FREE) for s in scenarios]


def rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(np.asarray(b))))


def test_alike_builds_share_one_solver_and_start(alike, apart):
    assert stack_groups(alike) == [[0, 1, 2]]
    assert stack_groups(apart) == [[0], [1], [2]]
    # the common start is the earliest of the tests' own, and it is later than t = 0
    assert alike[0].t_start == pytest.approx(min(b.t_start for b in apart), abs=1e-12) and alike[0].t_start > 0.0
    assert len({b.t_start for b in apart}) == 3  # the speeds reach the cleat's window at different times


def test_alike_builds_reproduce_the_tests_built_apart(alike, apart):
    for a, b in zip(alike, apart):
        ta, tb = a(), b()
        assert bool(ta.ok) and bool(tb.ok)
        assert a.profile.z.shape[0] >= b.profile.z.shape[0]
        # a longer grid, a wider cam window, an earlier start: the same forces but for rounding
        assert rel(ta.Fz, tb.Fz) < 1e-9
        assert rel(ta.Fx, tb.Fx) < 1e-9
        assert float(np.ptp(np.asarray(tb.Fx))) > 100.0  # the cleat is in the trace


def test_solve_stacked_matches_the_builds_one_by_one(alike):
    ps = [dataclasses.replace(b.params, k_vr=b.params.k_vr * (1.2 + 0.1 * i)) for i, b in enumerate(alike)]
    stacked = solve_stacked(alike, jax.tree_util.tree_map(lambda *x: jnp.stack([jnp.asarray(v) for v in x]), *ps))
    for k, (b, p) in enumerate(zip(alike, ps)):
        one = b(p)
        assert rel(stacked.Fz[k], one.Fz) < 1e-12
        assert rel(stacked.Fx[k], one.Fx) < 1e-12


def test_stacked_objective_matches_the_tests_built_apart(alike, apart):
    def tests(builts):
        out = []
        for b in builts:  # a synthetic measurement: the tyre's own trace, the features' windows from it
            tr = b()
            out.append(build_test(f"{b.scenario.speed_kmh:g} km/h", b, np.asarray(tr.t), np.asarray(tr.Fx) + 5.0,
                                  np.asarray(tr.Fz) - 20.0))
        return out

    base = alike[0].params
    geometry = dict((n, (lo, hi)) for n, lo, hi in alike[0].model.geometry)
    from jaxtyre.models.rigid_ring.ratios import tyre_ratios

    space = Space.make(base, FREE, geometry, check=alike[0].model.check_free, bounds_of=alike[0].model.default_bounds,
                       ratios=tyre_ratios(alike[0].scenario, base))
    u = np.clip(space.from_params(base) + 0.03, 0.0, 1.0)
    f_alike = jax.jit(make_objective(tests(alike), space, base, "both"))
    f_apart = jax.jit(make_objective(tests(apart), space, base, "both"))
    la, lb = float(f_alike(u)), float(f_apart(u))
    assert la > 0.0
    assert abs(la - lb) <= 1e-8 * lb


def test_different_durations_are_not_built_alike():
    scns = [BASE, dataclasses.replace(BASE, speed_kmh=20.0, duration=0.2)]
    bs = build_for_fit_alike(scns, ("k_vr",))
    assert stack_groups(bs) == [[0], [1]]


def test_quarter_car_with_a_torque_step_built_alike_matches_built_apart():
    """No cam is free (each test keeps its own effective road at its load), on the quarter car,
    with a drive torque step that ends the quiet lead-in: the shared start is still exact."""
    base = dataclasses.replace(BASE, rig="quarter-car", road="bump", torque=150.0, torque_time=0.1)
    scns = [dataclasses.replace(base, speed_kmh=v, load=w) for v, w in ((15.0, 5000.0), (30.0, 4200.0))]
    alike, apart = build_for_fit_alike(scns, ("k_vr", "c_vr")), [build_for_fit(s, ("k_vr", "c_vr")) for s in scns]
    assert stack_groups(alike) == [[0, 1]]
    ps = [b.params for b in alike]
    stacked = solve_stacked(alike, jax.tree_util.tree_map(lambda *x: jnp.stack([jnp.asarray(v) for v in x]), *ps))
    for k, (a, b) in enumerate(zip(alike, apart)):
        tb = b()
        assert bool(tb.ok) and float(np.ptp(np.asarray(tb.Fz))) > 100.0
        assert rel(stacked.Fz[k], tb.Fz) < 1e-9
        assert rel(stacked.Fx[k], tb.Fx) < 1e-9
        assert rel(stacked.z_body[k], tb.z_body) < 1e-9


@pytest.fixture(scope="module")
def alike_no_cams(scenarios):
    return build_for_fit_alike(scenarios, ("k_vr", "c_vr", "k_z"))


def test_no_free_cams_alike_builds_cut_their_roads_and_match_apart(alike_no_cams, scenarios):
    for a, s in zip(alike_no_cams, scenarios):
        b = build_for_fit(s, ("k_vr", "c_vr", "k_z"))
        # each test's own effective road (its cams at its load), cut to where any of them is not flat
        assert a.road.w.shape[0] < b.road.w.shape[0] // 5
        ta, tb = a(), b()
        assert rel(ta.Fz, tb.Fz) < 1e-9 and rel(ta.Fx, tb.Fx) < 1e-9


@pytest.mark.parametrize("which", ["cams free", "no cams"])
def test_flat_population_batch_matches_the_nested_one(which, alike, alike_no_cams, monkeypatch):
    """The population evaluator's flat `members x tests` batch (`solve_stacked_flat`) against the
    objective mapped member by member (`jax.vmap(f)`: the tests as a `vmap` inside each member),
    and the flat batch's fallback for leaves too large to tile."""
    import jaxtyre.model as model
    from jaxtyre.models.rigid_ring.ratios import tyre_ratios

    alike, free = (alike, FREE) if which == "cams free" else (alike_no_cams, ("k_vr", "c_vr", "k_z"))

    tests = []
    for b in alike:
        tr = b()
        tests.append(build_test("t", b, np.asarray(tr.t), np.asarray(tr.Fx) + 5.0, np.asarray(tr.Fz) - 20.0))
    base = alike[0].params
    geometry = dict((n, (lo, hi)) for n, lo, hi in alike[0].model.geometry)
    space = Space.make(base, free, geometry or None, check=alike[0].model.check_free, bounds_of=alike[0].model.default_bounds,
                       ratios=tyre_ratios(alike[0].scenario, base) if geometry else None)
    f = make_objective(tests, space, base, "both", with_forces=True)
    U = np.clip(space.from_params(base) + 0.05 * np.random.default_rng(5).standard_normal((4, space.dim)), 0, 1)
    nested_loss, nested_forces = jax.jit(jax.vmap(f))(U)
    flat_loss, flat_forces = jax.jit(f.population)(U)
    assert np.all(np.asarray(nested_loss) > 0)
    np.testing.assert_allclose(np.asarray(flat_loss), np.asarray(nested_loss), rtol=1e-10)
    for (fx1, fz1, ok1), (fx2, fz2, ok2) in zip(flat_forces, nested_forces):
        assert rel(fz1, fz2) < 1e-12 and rel(fx1, fx2) < 1e-12 and np.array_equal(ok1, ok2)
    monkeypatch.setattr(model, "FLAT_TILE_BYTES", 0)  # every differing leaf over the limit: nested inside
    tiny_loss, _ = jax.jit(f.population)(U)
    np.testing.assert_allclose(np.asarray(tiny_loss), np.asarray(nested_loss), rtol=1e-10)


def test_python_fit_builds_its_other_tests_alike(apart):
    """`jaxtyre.fit` with measurements at other speeds and loads than `b`: they are built alike
    and solved as one batch; its start's loss equals the loss of the tests built apart."""
    b = jt.build(BASE)  # 10 km/h, the scenario's load: no measurement below is at b's scenario
    ms = []
    for a in apart[1:]:
        tr = a()
        ms.append(jt.Measurement(np.asarray(tr.t), np.asarray(tr.Fx) + 5.0, np.asarray(tr.Fz) - 20.0,
                                 speed_kmh=a.scenario.speed_kmh, load=a.scenario.load))
    free = ("k_vr", "c_vr", "k_z")
    res = jt.fit(b, ms, free=free, population=4, generations=0, refine_steps=0, seed=0)
    tests = [build_test("t", bb, np.asarray(m.t), np.asarray(m.Fx), np.asarray(m.Fz))
             for bb, m in zip([build_for_fit(a.scenario, free) for a in apart[1:]], ms)]
    space = Space.make(b.params, free, bounds_of=b.model.default_bounds)
    expected = float(jax.jit(make_objective(tests, space, b.params, "both"))(space.from_params(b.params)))
    assert res.loss_initial > 0.0
    assert abs(res.loss_initial - expected) <= 1e-8 * expected
