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
from jaxtyre.models.rigid_ring.equations import G, MODELS, RRT8, RRT10, TyreState, static_deflection, tyre_energy
from jaxtyre.models.rigid_ring.rigs import FixedAxle, QuarterCar, RigState, Setup, State
from jaxtyre.models.rigid_ring.simulate import Solver, make_simulator
from jaxtyre.models.rigid_ring.tyres import quarter_car, tyre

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


def test_settled_axle_force_equals_the_series_springs(frey):
    """Fixed axle at r_free - d over a flat road, tyre undeformed at t = 0 (the tread pressed
    d into the road, no spring loaded, Fz = 0): the dampers settle it in 1 s.

    Closed form, by hand from the parameters: k_z, k_vr and k_contact in series carry Fz,
    the ring's weight adds to the lower two, the tread's to the contact, and the three
    deflections sum to d:
        Fz / k_z + (Fz + m_b g) / k_vr + (Fz + (m_b + m_t) g) / k_c = d,
    and the road carries Fz + (m_b + m_t) g. Three axle heights, none from the model's
    static solution. Measured agreement 3e-15 (relative); asserted 1e-9.
    """
    rig = FixedAxle(0.0, LOAD, 0.0)

    def undeformed(p, d):  # `d` (m) arrives as the simulator's qc argument
        z = jnp.zeros_like(d)
        h = p.r_free - d
        y = TyreState(dx=z, vdx=z, z_b=h, vz_b=z, w_r=z, w_b=z, phi=z, u=z, v_t=z,
                      z_t=h - p.r_free, vz_t=z, s=z)
        return State(y, RigState(h, z, z, z)), Setup(h, z)

    run = jax.jit(make_simulator(rig, RRT10, 1.0, 100.0, Solver(), initial=undeformed))
    k_z, k_vr, k_c = float(frey.k_z), float(frey.k_vr), float(frey.k_contact)
    w_b, w_t = float(frey.m_ring) * G, float(frey.m_tread) * G
    for d in (0.010, 0.025, 0.040):
        tr = run(frey, jnp.asarray(d), FLAT)
        assert bool(tr.ok)
        assert float(tr.Fz[0]) == 0.0  # it really starts away from equilibrium
        fz = (d - w_b / k_vr - (w_b + w_t) / k_c) / (1 / k_z + 1 / k_vr + 1 / k_c)
        assert float(tr.Fz[-1]) == pytest.approx(fz, rel=1e-9), d
        assert float(tr.Fz_road[-1]) == pytest.approx(fz + w_b + w_t, rel=1e-9), d
        assert float(static_deflection(frey, float(tr.Fz[-1]))) == pytest.approx(d, rel=1e-9)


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
    """dE/dt equals the power the axle puts in (Fx V), plus the power of the two radii.

    The circumferential spring's force acts on the ring with the loaded radius r_l as its
    arm but stretches with the belt speed r_eff w_b (MF-Swift's convention), so the tyre
    exchanges (r_eff - r_l) F_cr w_b with the rolling kinematics: computed from the states
    and added to the axle's power.
    """
    p = undamped(frey)
    rig = FixedAxle(speed, LOAD, 0.0)
    # one sample per step: the trapezoid rule for the axle's work is then accurate to ~1e-6.
    # Tsit5, not the default RKC2: this checks the equations, and a second-order method damps an
    # undamped 1.4 kHz tread mode by ~(omega h)^4 a step (RKC2's own facts: tests/test_rkc.py)
    run = jax.jit(make_simulator(rig, RRT10, 0.2, 1e5, Solver(dt=1e-5, method="tsit5"),
                                 initial=_perturbed(rig), return_states=True))
    tr, ys = run(p, None, FLAT)
    ts = np.asarray(tr.t)
    setup = rig.initial(p)[1]
    energy = np.asarray(jax.vmap(lambda t, y: tyre_energy(p, y.tyre, rig.rim(t, y, setup), FLAT))(tr.t, ys))
    power_in = -np.asarray(tr.Fx) * speed  # axle force on the rim is -Fx, rim moves at V
    yt = ys.tyre
    r_l = np.asarray(yt.z_b - yt.z_t)
    power_in = power_in + (float(p.r_eff) - r_l) * float(p.k_cr) * np.asarray(yt.u) * np.asarray(yt.w_b)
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


def test_quarter_car_free_decay_matches_the_chain_eigenproblem(frey):
    """Standing quarter car (V = 0, flat road), body lifted 5 mm from its static height, let go.

    Independent: the hand-built vertical chain, body -(k_susp, c_susp)- rim -(k_z, c_z)- ring
    -(k_vr, c_vr)- tread -(k_contact, c_contact)- ground, masses m_body, m_unsprung - m_ring -
    m_tread, m_ring, m_tread; the damped eigenvalues of its 8 x 8 state matrix. (At V = 0 on a
    flat road the fore-aft and rotational motions do not couple in.) The matrix pencil of the
    simulated z_body and z_axle gives the body bounce (1.12 Hz, decay 2.21 1/s) and wheel hop
    (10.36 Hz, 35.9 1/s). Measured agreement 1e-9 with Tsit5; asserted 1e-6 (the 5th-order step's error).
    """
    from test_cli import free_decay_poles

    qc = quarter_car("frey_ps2", LOAD)
    rig = QuarterCar(0.0, LOAD, 0.0)

    def lifted(p, qc):
        (y, r), setup = rig.initial(p, qc)
        return State(y, r._replace(z_s=r.z_s + 0.005)), setup

    v = {n: float(getattr(frey, n)) for n in ("m_ring", "m_tread", "k_z", "k_vr", "k_contact", "c_z", "c_vr",
                                               "c_contact")}
    M = np.diag([float(qc.m_body), float(qc.m_unsprung) - v["m_ring"] - v["m_tread"], v["m_ring"], v["m_tread"]])

    def chain(k):  # springs (dampers) between neighbours, the last to the ground
        K = np.diag([0.0, 0.0, 0.0, k[3]])
        for i in range(3):
            K[i:i + 2, i:i + 2] += k[i] * np.array([[1.0, -1.0], [-1.0, 1.0]])
        return K

    K = chain([float(qc.k_susp), v["k_z"], v["k_vr"], v["k_contact"]])
    C = chain([float(qc.c_susp), v["c_z"], v["c_vr"], v["c_contact"]])
    A = np.block([[np.zeros((4, 4)), np.eye(4)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam = sorted((l for l in np.linalg.eigvals(A) if l.imag > 0), key=lambda l: l.imag)
    body, hop = [(l.imag / (2 * np.pi), -l.real) for l in lam[:2]]
    assert 0.8 < body[0] < 1.5 and 8.0 < hop[0] < 15.0  # the modes they are meant to be
    # Tsit5 (5th order) to 1e-6; the default RKC2 (2nd order) to its (omega h)^2 ~ 4e-5 at the hop
    for solver, tol in ((Solver(method="tsit5"), 1e-6), (Solver(), 1e-4)):
        tr = jax.jit(make_simulator(rig, RRT10, 1.5, 1000.0, solver, initial=lifted))(frey, qc, FLAT)
        assert bool(tr.ok)
        dt = float(tr.t[1] - tr.t[0])
        # the body's motion shows the bounce (the hop in it is 1 % of it: its pole is then only
        # good to 3e-6), the axle's both
        for signal, modes in ((tr.z_body, (body,)), (tr.z_axle, (body, hop))):
            poles = free_decay_poles(np.asarray(signal), dt)
            for f_ref, s_ref in modes:
                f, s, _ = min(poles, key=lambda q: abs(q[0] - f_ref))
                assert f == pytest.approx(f_ref, rel=tol) and s == pytest.approx(s_ref, rel=tol), (poles, body, hop)
        assert float(tr.z_body[-1]) == pytest.approx(0.0, abs=2e-4)  # it returns to the static height


def test_quarter_car_bump_lifts_the_axle_and_shakes_the_wheel_more(frey):
    qc = quarter_car("frey_ps2", LOAD)
    rig = QuarterCar(20 / 3.6, LOAD, -20 / 3.6 * 0.25)
    tr = jax.jit(make_simulator(rig, RRT10, 0.5, 1000.0))(frey, qc, Bump(height=0.02, length=0.3))
    assert bool(tr.ok)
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
