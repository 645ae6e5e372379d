"""The implicit belt extension (`models.flexring_extension`, the `"imex"` scheme of `models.flexring.integrator`).

Independent facts:
- the closed-form inverse of the round belt's circulant equals the matrix inverse, and the
  solve equals a dense `numpy.linalg.solve` of $(mI + \\alpha B^\\top B)\\delta = m r$;
- the extension's forces are minus the gradient of $\\sum \\tfrac12 k(l - l_0)^2$ plus the
  damper along the segments (automatic differentiation of `strains`), and its matrices their
  Jacobians;
- the scheme's traces converge to velocity Verlet's at a tenth of Verlet's step, and it blows
  up beyond the step limit `longest_step` predicts for it, not below.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtyre  # noqa: F401
from jaxtyre.models.flexring.scenario import build_flex
from jaxtyre.models.flexring.integrator import make_flex_simulator
from jaxtyre.models.flexring import equations as fr
from jaxtyre.models.flexring import extension as fe
from jaxtyre.models.flexring.static import longest_step
from jaxtyre.scenario import Scenario

DURATION = 0.1  # s: the lead-in and the cleat's impact (its peak Fz at 0.0745 s)


@pytest.fixture(scope="module")
def cleat():
    """The default flexring cleat pass (frey_ps2, 10 km/h, 5778 N, 100 segments), built only."""
    return build_flex(Scenario(model="flexring", duration=DURATION))


def _b_matrix(t, n):
    tx, tz = (np.asarray(a) for a in t)
    B = np.zeros((n, 2 * n))
    for i in range(n):
        j = (i + 1) % n
        B[i, [i, n + i]] -= (tx[i], tz[i])
        B[i, [j, n + j]] += (tx[i], tz[i])
    return B


@pytest.mark.parametrize("alpha", [1e-6, 0.07, 10.0])  # kg: a tiny step, the default's, a huge one
def test_green_is_the_inverse_of_the_round_belt_circulant(cleat, alpha):
    p = cleat["params"]
    n, c = p.n_seg, math.cos(2.0 * math.pi / p.n_seg)
    S0 = (float(p.m_node) / alpha + 2.0) * np.eye(n) - c * (np.roll(np.eye(n), 1, axis=1) + np.roll(np.eye(n), -1, axis=1))
    np.testing.assert_allclose(np.asarray(fe.green(p, alpha)) @ S0, np.eye(n), rtol=0, atol=1e-10)


def test_solve_equals_a_dense_solve_on_the_loaded_belt(cleat):
    p, q = cleat["params"], fr.to_soa(cleat["params"], cleat["q0"])
    n, m, alpha = p.n_seg, float(p.m_node), 0.07
    _, t = fe.extension_forces(p, q, jnp.zeros_like(q))
    r = np.random.default_rng(0).normal(size=2 * n)
    B = _b_matrix(t, n)
    exact = np.linalg.solve(m * np.eye(2 * n) + alpha * B.T @ B, m * r)
    G = fe.green(p, alpha)
    err = {k: np.abs(np.asarray(fe.extension_solve(p, t, jnp.asarray(r), G, k)) - exact).max() / np.abs(exact).max()
           for k in (0, fe.EXTENSION_ITERATIONS, 3)}
    # the flattened contact patch bends the belt away from the round one's angle: the circulant
    # alone is off by 4e-4 there, each correction contracts it by about 1e-3 (measured 4.0e-4,
    # 6.7e-7, 3.0e-12 after 0, 1 and 3)
    assert err[0] < 2e-3
    assert err[fe.EXTENSION_ITERATIONS] < 1e-5
    assert err[3] < 1e-10


def test_forces_and_matrices_are_the_derivatives_of_the_extension(cleat):
    p, road = cleat["params"], cleat["road"]
    n = 2 * p.n_seg
    q, qd = cleat["q0"], cleat["qd0"]  # interleaved; rolling velocities

    def lengths(x):
        return fr.strains(p, road, q.at[:n].set(x)).l

    energy = lambda x: 0.5 * p.k_ext * jnp.sum((lengths(x) - p.seg_length) ** 2)  # noqa: E731
    @jax.jit
    def reference(x, v):
        l_dot = jax.jvp(lengths, (x,), (v,))[1]
        return -jax.grad(energy)(x) - jax.vjp(lengths, x)[1](p.c_ext * l_dot)[0]  # interleaved nodes

    want = reference(q[:n], qd[:n])
    got, _ = fe.extension_forces(p, fr.to_soa(p, q), fr.to_soa(p, qd))
    got = fr.from_soa(p, jnp.concatenate([got, jnp.zeros(4)]))[:n]
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=0, atol=1e-9 * float(jnp.max(jnp.abs(want))))

    def forces(x, v):
        f, _ = fe.extension_forces(p, fr.to_soa(p, q.at[:n].set(x)), fr.to_soa(p, qd.at[:n].set(v)))
        return fr.from_soa(p, jnp.concatenate([f, jnp.zeros(4)]))[:n]

    K, C = fe.extension_matrices(p, q)  # at rest (moving, the damper's force turns with the segments too)
    rest = jnp.zeros(n)
    jac = jax.jit(jax.jacfwd(forces, (0, 1)))
    dK, dC = (np.asarray(a) for a in jac(q[:n], rest))
    np.testing.assert_allclose(K, -dK, rtol=0, atol=1e-9 * float(p.k_ext))
    np.testing.assert_allclose(C, -dC, rtol=0, atol=1e-9 * float(p.c_ext))


def _run(b, dt, scheme):
    p = b["params"]
    sim = make_flex_simulator(p, b["rig"], DURATION, 2000.0, dt, scheme=scheme)
    outs, _ = jax.jit(sim)(p, b["road"], b["q0"], b["qd0"])
    return sim, np.asarray(outs.Fx), np.asarray(outs.Fz)


def test_imex_converges_to_verlet_and_its_limit_is_predicted(cleat):
    b = cleat
    limit = b["dt_limit"]
    verlet_limit, _ = longest_step(b["params"], b["road"], b["q0"], scheme="verlet")
    assert limit > 2.5 * verlet_limit  # the extension was the explicit step's limit (measured 2.72x)
    _, fx_ref, fz_ref = _run(b, verlet_limit / 10.0, "verlet")
    errors = {}
    for dt in (b["sim"].dt, b["sim"].dt / 2.5):
        sim, fx, fz = _run(b, dt, "imex")
        errors[sim.dt] = max(np.abs(fx - fx_ref).max(), np.abs(fz - fz_ref).max())
    (h1, e1), (h2, e2) = sorted(errors.items(), reverse=True)
    # peaks 900 N (Fx), 6875 N (Fz); over 0.2 s of the pass (docs/results/flexring_schemes.md) 3.26 N at the default
    # 1.25e-4 s, 1.04 N at 5e-5 s (Verlet's 1.04 N at its default 5e-5 s): converging, below 0.6 % of the Fx peak
    assert e1 < 5.0 and e2 < e1 / 2.0, errors
    assert fz_ref.max() > 6500.0  # it hit the cleat
    # the predicted limit (1.855e-4 s): 3 steps a sample (0.90 of it) hold through the impact, 2 (1.35 of it) do
    # not (docs/results/flexring_schemes.md: 0.999 of it holds, 1.1 blows up within 4 ms)
    for k, finite in ((3, True), (2, False)):
        sim, fx, fz = _run(b, 0.5e-3 / k, "imex")
        assert (0.85 < sim.dt / limit < 1.0) if finite else (sim.dt / limit > 1.2), (k, sim.dt, limit)
        assert bool(np.all(np.isfinite(fz)) and np.abs(fz).max() < 1e5) == finite, (k, np.abs(fz).max())
