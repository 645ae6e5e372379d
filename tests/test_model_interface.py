"""The one model interface, through the public API, for RRT10, RRT7 and the flexible ring.

Each check is independent of the code it tests: batched against single runs, autodiff
against central differences of separate solves, a vmapped speed against separate builds,
a fit against the loss it started from.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtyre as jt

# short, cheap tests: the flexible ring at its coarsest discretisation
SCENARIOS = {
    "rrt10": jt.Scenario(model="rrt10", duration=0.3, sample_rate=1000.0),
    "rrt7": jt.Scenario(model="rrt7", duration=0.3, sample_rate=1000.0),
    # 5 blocks per segment: a block pitch of 7 mm resolves the 19 mm cleat (2 blocks alias it)
    "flexring": jt.Scenario(model="flexring", duration=0.25, sample_rate=1000.0, segments=50, blocks=5),
}
# two parameters of each model that shape the cleat response
PAIRS = {"rrt10": ("k_vr", "c_vr"), "rrt7": ("k_z", "k_vr"), "flexring": ("k_r", "k_block")}


@pytest.fixture(scope="module", params=list(SCENARIOS))
def built(request):
    return request.param, jt.build(SCENARIOS[request.param])


def rel(a, b):
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(np.asarray(b))), 1e-300)


def test_build_and_call(built):
    name, b = built
    assert isinstance(b, jt.Built) and isinstance(b.model, jt.AbstractTyreModel) and b.model.name == name
    tr = b()
    assert bool(tr.ok)
    fz = np.asarray(tr.Fz)
    # at rest on the lead-in the axle carries the static load; the cleat raises it
    assert fz[0] == pytest.approx(5778.0, rel=2e-3)
    assert fz.max() > 1.05 * 5778.0
    fx = np.asarray(tr.Fx)
    assert fx.min() < -100.0 and fx.max() > 100.0  # pushed back, then forward
    assert np.argmin(fx) < np.argmax(fx)


def test_vmap_over_parameter_sets_equals_single_calls(built):
    """Batched = single within 1e-9. The flexible ring's stick/slip switch (implicit friction)
    amplifies rounding-level differences of the batched arithmetic once a block slides
    (1e-10 at the cleat growing to 2e-5 measured), so it is compared without friction to
    1e-9 and with friction to 1e-4."""
    name, b = built
    k = PAIRS[name][0]
    scales = (0.8, 1.0, 1.25)
    v0 = float(getattr(b.params, k))
    cases = [(b.params, 1e-9)] if name != "flexring" else [(b.params.replace(mu0=0.0), 1e-9), (b.params, 1e-4)]
    for base, tol in cases:
        batch = jax.vmap(lambda v: b(base.replace(**{k: v})).Fz)(jnp.array([s * v0 for s in scales]))
        for i, s in enumerate(scales):
            single = b(base.replace(**{k: s * v0})).Fz
            assert rel(batch[i], single) < tol, (name, s, tol)


def test_jacobian_against_central_differences(built):
    name, b = built
    names = PAIRS[name]
    J = jt.jacobian(b, names)
    assert J.shape == (len(J.features), 2)
    i = J.features.index("Fz_max")
    # central differences converge to the autodiff value by h = 1e-4 (flexible ring, frey_ps2:
    # 264.73 N at h = 1e-4 .. 1e-6 without friction, 391.57 N with it); at h = 1e-3 the stick/slip
    # switch of the friction makes them 184 N: the peak is smooth only very locally
    h = 1e-4
    for j, n in enumerate(names):
        v = float(getattr(b.params, n))
        up = float(b(b.params.replace(**{n: v * math.exp(h)})).Fz.max())
        dn = float(b(b.params.replace(**{n: v * math.exp(-h)})).Fz.max())
        fd = (up - dn) / (2 * h)
        assert abs(fd) > 1.0, (n, fd)  # the parameter matters: the check is not vacuous
        assert J.matrix[i, j] == pytest.approx(fd, rel=0.01), (name, n)


def test_fit_two_generations_lowers_the_loss(built):
    name, b = built
    k = PAIRS[name][0]
    truth = b.params.replace(**{k: 1.3 * float(getattr(b.params, k))})
    tr = b(truth)
    m = jt.Measurement(np.asarray(tr.t), np.asarray(tr.Fx), np.asarray(tr.Fz), name="synthetic")
    res = jt.fit(b, [m], free=[k], population=6, generations=2, refine_steps=0, seed=0)
    assert res.loss < res.loss_initial
    assert len([r for r in res.history if r["phase"] == 0]) == 2
    # the fitted value moved towards the truth
    assert abs(math.log(float(getattr(res.params, k)) / (1.3 * float(getattr(b.params, k))))) < math.log(1.3)


def test_modes_are_finite(built):
    name, b = built
    m = jt.modes(b)
    for cond in ("unloaded", "loaded"):
        assert len(m[cond]) >= 3
        for mode in m[cond]:
            assert math.isfinite(mode["frequency_hz"]) and mode["frequency_hz"] > 0, mode
            assert math.isfinite(mode["damping_ratio"]), mode


@pytest.mark.parametrize("name, speeds", [("rrt10", (10.0, 20.0, 40.0))])
def test_vmapped_speed_sweep_equals_separate_builds(name, speeds):
    """The flexible ring's sweep (its traced start at the new spin) was checked the same way,
    10 and 20 km/h within 1e-6, but costs a 40 s build per speed: it is not in the suite."""
    b = jt.build(SCENARIOS[name])
    swept = jax.vmap(lambda v: b(speed_kmh=v).Fz)(jnp.array(speeds))
    for i, v in enumerate(speeds):
        sep = (b if v == b.scenario.speed_kmh else jt.build(dataclasses.replace(SCENARIOS[name], speed_kmh=v)))()
        assert rel(swept[i], sep.Fz) < 1e-6, (name, v)


def test_speed_outside_the_built_range_is_not_ok():
    b = jt.build(SCENARIOS["rrt10"])
    lo, hi = b.speed_range_kmh
    assert (lo, hi) == (10.0, 40.0)
    assert bool(b(speed_kmh=20.0).ok)
    assert not bool(b(speed_kmh=5.0).ok) and not bool(b(speed_kmh=50.0).ok)


def test_library_errors_name_the_field():
    with pytest.raises(ValueError, match="model"):
        jt.build(jt.Scenario(model="rrt99"))
    with pytest.raises(ValueError, match="not a fittable parameter"):
        jt.jacobian(jt.build(SCENARIOS["rrt10"]), ["a_e"])
    with pytest.raises(ValueError, match="Measurement.t"):
        jt.Measurement(np.arange(5.0), np.zeros(5), np.zeros(5))


def test_every_registered_model_is_named_and_implements_the_interface():
    from jaxtyre.models import MODELS

    reg = MODELS
    assert tuple(reg) == jt.MODEL_NAMES
    for name, make in reg.items():
        m = make()
        assert isinstance(m, jt.AbstractTyreModel) and m.name == name
        assert set(m.default_free()) <= set(m.param_names())


def test_speed_sweep_over_a_road_file(tmp_path):
    """A road file starts under the wheel at its first x, so faster runs reach its bump sooner: the
    lead-in the solve skips must be flat for the fastest speed of the range (here the bump is
    reached only at 40 km/h within the run; a skip sized for 10 km/h would miss it)."""
    x = np.arange(-1.0, 8.0, 0.0005)
    z = np.where(np.abs(x - 1.0) < 0.02, 0.01, 0.0)
    road = tmp_path / "bump.csv"
    np.savetxt(road, np.column_stack([x, z]), delimiter=",", header="x_m,z_m", comments="")
    scn = jt.Scenario(road=str(road), duration=0.6, sample_rate=1000.0, speed_kmh=10.0)
    b = jt.build(scn)
    swept = jax.vmap(lambda v: b(speed_kmh=v).Fz)(jnp.array([10.0, 40.0]))
    sep = jt.build(dataclasses.replace(scn, speed_kmh=40.0))().Fz
    assert float(sep.max()) > 1.2 * 5778.0  # the bump is met at 40 km/h
    assert rel(swept[1], sep) < 1e-6
    assert float(swept[0].max()) == pytest.approx(5778.0, rel=1e-9)  # not at 10 km/h
