"""Facts about the rigid ring + tread model, independent of the road filter.

A local analytic road (flat, or a smooth 1 - cos bump whose slope is its exact
derivative) keeps these tests apart from the enveloping filter.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtyre  # noqa: F401  (float64)
from jaxtyre.models.rigid_ring import (
    G, MODELS, RRT8, RRT10, TyreState, static_deflection, tyre_energy,
)
from jaxtyre.rigs import FixedAxle, QuarterCar, RigState, Setup, State
from jaxtyre.simulate import Solver, make_simulator
from jaxtyre.tyres import quarter_car, tyre

LOAD = 5778.0
V = 10 / 3.6


class Bump(eqx.Module):
    height: float = 0.0095
    length: float = 0.15

    def __call__(self, x):
        inside = jnp.abs(x) < self.length / 2
        k = 2 * jnp.pi / self.length
        w = jnp.where(inside, self.height / 2 * (1 + jnp.cos(k * x)), 0.0)
        slope = jnp.where(inside, -self.height / 2 * k * jnp.sin(k * x), 0.0)
        return w, slope, slope


FLAT = Bump(height=0.0)


@pytest.fixture(scope="module")
def frey():
    return tyre("frey_ps2", LOAD)


def undamped(p, mu=0.0):
    return p.replace(c_x=0.0, c_z=0.0, c_theta=0.0, c_vr=0.0, c_cr=0.0, c_contact=0.0, mu=mu)


def test_static_deflection_equals_series_stiffness(frey):
    """Start undeformed, axle lowered by the series-spring deflection: it settles at the load."""
    delta = float(static_deflection(frey, LOAD))
    k_series = 1 / (1 / frey.k_z + 1 / frey.k_vr + 1 / frey.k_contact)
    # the series formula with the gravity of ring and tread added
    gravity = frey.m_ring * G / frey.k_vr + (frey.m_ring + frey.m_tread) * G / frey.k_contact
    assert delta - gravity == pytest.approx(LOAD / k_series, rel=1e-12)
    rig = FixedAxle(0.0, LOAD, 0.0)

    def undeformed(p, qc):
        z = jnp.asarray(0.0)
        h = p.r_free - delta
        y = TyreState(dx=z, vdx=z, z_b=p.r_free + z, vz_b=z, w_r=z, w_b=z, phi=z, u=z, v_t=z,
                      z_t=z, vz_t=z, s=z)
        return State(y, RigState(h + z, z, z, z)), Setup(h + z, z)

    run = jax.jit(make_simulator(rig, RRT10, 1.0, 200.0, Solver(), initial=undeformed))
    tr = run(frey, None, FLAT)
    assert bool(tr.ok)
    assert float(tr.Fz[0]) == pytest.approx(frey.k_z * delta, rel=1e-9)  # undeformed start is not static
    assert float(tr.Fz[-1]) == pytest.approx(LOAD, rel=1e-4)


def test_static_start_is_in_equilibrium(frey):
    run = jax.jit(make_simulator(FixedAxle(V, LOAD, -V * 0.25), RRT10, 0.1, 1000.0))
    tr = run(frey, None, FLAT)
    np.testing.assert_allclose(np.asarray(tr.Fz), LOAD, rtol=1e-9)
    np.testing.assert_allclose(np.asarray(tr.Fx), 0.0, atol=1e-6)


def _perturbed(rig, dz=1e-3, dx=1e-3, twist=2e-3, du=2e-4):
    def start(p, qc):
        (y, r), setup = rig.initial(p, qc)
        y = y._replace(z_b=y.z_b + dz, dx=y.dx + dx, phi=y.phi + twist, u=y.u + du)
        return State(y, r), setup
    return start


@pytest.mark.parametrize("speed", [0.0, V])
def test_undamped_frictionless_conserves_energy(frey, speed):
    """dE/dt equals the power the axle puts in (Fx V): zero when standing."""
    p = undamped(frey)
    rig = FixedAxle(speed, LOAD, 0.0)
    # one sample per step: the trapezoid rule for the axle's work is then accurate to ~1e-6
    run = jax.jit(make_simulator(rig, RRT10, 0.2, 1e5, Solver(dt=1e-5),
                                 initial=_perturbed(rig), return_states=True))
    tr, ys = run(p, None, FLAT)
    ts = np.asarray(tr.t)
    setup = rig.initial(p)[1]
    energy = np.asarray(jax.vmap(lambda t, y: tyre_energy(p, y.tyre, rig.rim(t, y, setup), FLAT))(tr.t, ys))
    power_in = -np.asarray(tr.Fx) * speed  # axle force on the rim is -Fx, rim moves at V
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power_in[1:] + power_in[:-1]) * np.diff(ts))])
    y_eq = rig.initial(p)[0]
    excess = energy[0] - float(tyre_energy(p, y_eq.tyre, rig.rim(0.0, y_eq, setup), FLAT))
    assert excess > 0.5  # the perturbation puts about 1 J into the tyre: the scale of the test
    drift = np.max(np.abs(energy - energy[0] - work))
    assert drift < 1e-5 * (excess + np.ptp(work))


def test_bump_gives_load_rise_and_back_then_forward_fx(frey):
    for name, cfg in MODELS.items():
        run = jax.jit(make_simulator(FixedAxle(V, LOAD, -V * 0.25), cfg, 0.5))
        tr = run(frey, None, Bump())
        fz, fx = np.asarray(tr.Fz), np.asarray(tr.Fx)
        assert bool(tr.ok), name
        assert fz.max() > 1.05 * LOAD, name
        assert np.argmin(fx) < np.argmax(fx), name
        assert fx.min() < -0.05 * LOAD and fx.max() > 0.05 * LOAD, name


def test_halving_the_step_changes_peak_fz_below_0p1_percent(frey):
    rig = FixedAxle(V, LOAD, -V * 0.15)
    peaks = []
    for dt in (Solver().dt, Solver().dt / 2):
        tr = jax.jit(make_simulator(rig, RRT10, 0.3, 4000.0, Solver(dt=dt)))(frey, None, Bump(length=0.05))
        peaks.append(float(jnp.max(tr.Fz)))
    assert abs(peaks[0] - peaks[1]) / peaks[1] < 1e-3


def test_vmapped_and_single_runs_agree(frey):
    run = make_simulator(FixedAxle(V, LOAD, -V * 0.15), RRT8, 0.3, 1000.0)
    scales = jnp.array([0.7, 1.0, 1.4])
    batch = jax.tree_util.tree_map(lambda x: x * jnp.ones(3), frey)
    batch = eqx.tree_at(lambda q: q.k_z, batch, frey.k_z * scales)
    out = jax.jit(jax.vmap(run, in_axes=(0, None, None)))(batch, None, Bump())
    for i, s in enumerate(np.asarray(scales)):
        one = jax.jit(run)(frey.replace(k_z=frey.k_z * s), None, Bump())
        np.testing.assert_allclose(np.asarray(out.Fz[i]), np.asarray(one.Fz), rtol=1e-10, atol=1e-8)


def test_quarter_car_static_and_bump(frey):
    qc = quarter_car("frey_ps2", LOAD)
    rig = QuarterCar(20 / 3.6, LOAD, -20 / 3.6 * 0.25)
    tr = jax.jit(make_simulator(rig, RRT10, 0.5, 1000.0))(frey, qc, Bump(height=0.02, length=0.3))
    assert bool(tr.ok)
    m_r = qc.m_unsprung - frey.m_ring - frey.m_tread
    assert float(tr.Fz[0]) == pytest.approx((qc.m_body + m_r) * G, rel=1e-9)
    assert float(tr.Fz_road[0]) == pytest.approx((qc.m_body + qc.m_unsprung) * G, rel=1e-9)
    assert float(jnp.max(tr.z_axle)) > 0.005  # the axle rises over a 20 mm bump
    assert float(jnp.max(jnp.abs(tr.az_axle))) > float(jnp.max(jnp.abs(tr.az_body)))  # the wheel shakes more


def test_peak_fz_gradient_matches_central_differences(frey):
    """jax.grad through diffrax of the peak Fz, against central differences, every parameter."""
    rig = FixedAxle(V, LOAD, -V * 0.1)
    run = make_simulator(rig, RRT10, 0.2, 2000.0)
    road = Bump(length=0.1)

    def peak(p):
        return jnp.max(run(p, None, road).Fz)

    grad = jax.jit(jax.grad(peak))(frey)
    peak_j = jax.jit(peak)
    names = [n for n in frey.to_dict() if n not in ("mu",)]  # mu: no friction limit reached
    for n in names:
        g = float(getattr(grad, n))
        assert np.isfinite(g), n
        v = float(getattr(frey, n))
        h = 1e-4 * v
        fd = (float(peak_j(frey.replace(**{n: v + h}))) - float(peak_j(frey.replace(**{n: v - h})))) / (2 * h)
        scale = max(abs(fd), 1e-3 * float(peak_j(frey)) / v)  # parameters with no influence: absolute check
        assert abs(g - fd) <= 1e-3 * scale, (n, g, fd)
