"""RKC2 (jaxtyre.models.rigid_ring.rkc) against closed forms: the stability polynomial, the order, the stage choice."""

import math

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxtyre.models.rigid_ring import rkc
from jaxtyre.models.rigid_ring.rkc import RKC2


def _solve(f, y0, t1, h, stages, ts=None, adjoint=diffrax.RecursiveCheckpointAdjoint()):
    sol = diffrax.diffeqsolve(diffrax.ODETerm(lambda t, y, a: f(t, y)), RKC2(stages=stages), 0.0, t1, h, y0,
                              saveat=diffrax.SaveAt(ts=ts) if ts is not None else diffrax.SaveAt(t1=True),
                              stepsize_controller=diffrax.ConstantStepSize(), max_steps=100_000, adjoint=adjoint)
    return sol.ys


@pytest.mark.parametrize("s", [2, 3, 5, 8])
def test_one_step_on_dahlquist_is_the_chebyshev_polynomial(s):
    """One step on y' = lambda y multiplies by R_s(lambda h): the stage recursion against the closed form
    a_s + b_s T_s(w0 + w1 z) with T_s(x) = cosh(s arccosh x) (an independent formula)."""
    h = 1.0
    for z in (-0.3, -1.7, -0.9 * rkc.real_bound(s), -0.2 + 0.1j):
        a, b = z.real, complex(z).imag  # y' = z y as a real 2-vector (re, im)
        A = jnp.array([[a, -b], [b, a]])
        re, im = np.asarray(_solve(lambda t, y: A @ y, jnp.array([1.0, 0.0]), h, h, s)[0])
        y1 = complex(re, im)
        w0 = 1.0 + rkc.DAMPING / s**2
        T = lambda x, k=s: np.cosh(k * np.arccosh(complex(x)))  # noqa: E731
        dT = s * np.sinh(s * np.arccosh(w0)) / math.sqrt(w0**2 - 1)  # T_s'(w0)
        d2T = (s**2 * T(w0) - w0 * dT) / (w0**2 - 1)  # Chebyshev's equation: (1-x^2)T'' - xT' + s^2 T = 0
        w1, b_s = dT / d2T, d2T / dT**2
        closed = (1.0 - b_s * T(w0)) + b_s * T(w0 + w1 * z)
        assert y1 == pytest.approx(closed, rel=1e-10, abs=1e-12)
        assert complex(rkc.stability(s, z)) == pytest.approx(closed, rel=1e-10, abs=1e-12)


def test_real_stability_interval_grows_as_s_squared():
    """|R_s| <= 1 on [-beta_s, 0], and beta_s ~ (2/3)(s^2 - 1)(1 - 2 eps / 15) (Verwer, Hundsdorfer &
    Sommeijer 1990: 0.653 s^2 for eps = 2/13)."""
    for s in (2, 4, 7, 16, 40):
        beta = rkc.real_bound(s)
        z = np.linspace(-beta, 0.0, 4001)
        assert np.max(np.abs(rkc.stability(s, z))) <= 1.0 + 1e-12
        assert np.abs(rkc.stability(s, -1.05 * beta - 0.5)) > 1.0  # and it ends there
    for s in (10, 40):
        assert rkc.real_bound(s) == pytest.approx(2.0 / 3.0 * (s**2 - 1) * (1 - 2 * rkc.DAMPING / 15), rel=0.01)


def test_second_order_on_a_stiff_damped_oscillator():
    """y'' + 2 zeta w y' + w^2 y = sin(t) pulled by a stiff, overdamped fast mode: the error at t = 1
    against the closed form falls 4x per halved step (order 2) with the fast mode far outside h."""
    w, zeta = 30.0, 0.05
    fast = -2.0e4  # the tread-like mode: eigenvalue -2e4 1/s, |lambda| h up to 8

    def f(t, y):
        x, v, q = y
        return jnp.stack([v, -2 * zeta * w * v - w**2 * x + q, fast * (q - jnp.sin(t * 40.0))])

    ref = diffrax.diffeqsolve(diffrax.ODETerm(lambda t, y, a: f(t, y)), diffrax.Kvaerno5(), 0.0, 1.0, 1e-5,
                              jnp.array([1.0, 0.0, 0.0]), saveat=diffrax.SaveAt(t1=True), max_steps=200_000,
                              stepsize_controller=diffrax.PIDController(rtol=1e-12, atol=1e-14)).ys[0]
    errs = []
    for h in (4e-4, 2e-4, 1e-4):
        s = rkc.stages_for([fast, complex(-zeta * w, w)], h)
        errs.append(float(jnp.max(jnp.abs(_solve(f, jnp.array([1.0, 0.0, 0.0]), 1.0, h, s)[0] - ref))))
    assert errs[0] / errs[1] == pytest.approx(4.0, rel=0.25)
    assert errs[1] / errs[2] == pytest.approx(4.0, rel=0.25)


def test_stages_for_is_the_fewest_that_hold_the_spectrum():
    ev = np.array([-2.4e4, -1.5e4 + 0j, -158.0 + 693.0j, -158.0 - 693.0j, -1e4])
    for dt, margin in ((1e-4, 2.0), (2.5e-4, 2.0), (5e-4, 1.0)):
        s = rkc.stages_for(ev, dt, margin)
        z = margin * dt * ev
        r, stiff = np.abs(rkc.stability(s, z)), np.abs(z) >= 1
        assert np.all(r <= 1.0) and np.all(r[stiff] <= 1 - rkc.DAMPING / 4)
        r = np.abs(rkc.stability(s - 1, z))
        assert s == 2 or np.any(r > 1.0) or np.any(r[stiff] > 1 - rkc.DAMPING / 4)
    assert rkc.stages_for([-1e12], 1e-4) is None and rkc.stages_for([np.inf], 1e-4) is None
    # at z = -2 two stages (1 + z + z^2/2) hold the mode but do not damp it at all: 3 stages
    assert abs(rkc.stability(2, -2.0)) == pytest.approx(1.0) and rkc.stages_for([-2.0e4], 1e-4) == 3


def test_dense_output_is_third_order_hermite_between_steps():
    """Saved between steps: y' = 2 t is integrated exactly at the steps by any order-2 method, and the
    cubic through the steps' ends and end slopes (first same as last) gives y = t^2 in between."""
    ts = jnp.linspace(0.0, 1.0, 7)  # not on the 0.1 s step grid
    ys = _solve(lambda t, y: 2.0 * t + 0.0 * y, jnp.asarray(0.0), 1.0, 0.1, 3, ts=ts)
    np.testing.assert_allclose(np.asarray(ys), np.asarray(ts) ** 2, atol=1e-12)


def test_jvp_and_grad_through_the_solver():
    """Forward and reverse mode agree with the closed-form derivative of y(1) = exp(k) for y' = k y."""
    def y1(k, adjoint=diffrax.RecursiveCheckpointAdjoint()):
        return _solve(lambda t, y: k * y, jnp.asarray(1.0), 1.0, 1e-3, 2, adjoint=adjoint)[0]

    k = -0.7
    g = jax.grad(y1)(k)
    _, jv = jax.jvp(lambda k_: y1(k_, diffrax.ForwardMode()), (k,), (1.0,))
    assert float(g) == pytest.approx(math.exp(k), rel=1e-5)
    assert float(jv) == pytest.approx(float(g), rel=1e-9)
