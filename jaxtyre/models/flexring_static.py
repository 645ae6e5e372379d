r"""Static equilibrium of the flexible ring, its stable time step, and the bending calibration.

`static_solve` finds the loaded shape on a flat road by Newton's method on
$\nabla_X U = F_\mathrm{gravity} - m\,\ddot X_\mathrm{rolling}$ together with the load condition
$Q_{z_r} = $ load (the tyre's vertical force on the rim), the rim held at $\theta = 0$ and
the tread frictionless. A rolling tyre (spin $\Omega$, rad/s) is solved for steady rolling:
its shape stands still under the axle while the material flows along it, $X_i(t) =
S(\varphi_i - \Omega t)$, so each node's acceleration is $\Omega^2 S''$, discretely
$\Omega^2 (X_{i+1} - 2X_i + X_{i-1})/\Delta\varphi^2$: centripetal on the free belt,
zero in the flat contact patch. This gives the start of a rolling simulation.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from .flexring import RIM_THETA, RIM_X, RIM_Z, G, circle, masses, n_coords, strains, tyre_forces
from .flexring_params import FlexRingParams

MAX_NEWTON = 80


def _pack(p: FlexRingParams, X, x_r, z_r, theta=0.0):
    q = jnp.zeros(n_coords(p))
    q = q.at[: 2 * p.n_seg].set(X.reshape(-1))
    return q.at[RIM_X].set(x_r).at[RIM_Z].set(z_r).at[RIM_THETA].set(theta)


@jax.jit
def _newton_parts(p: FlexRingParams, road, y, x_r, load, spin, theta=0.0):
    """Residual and Jacobian of the static equations in the unknowns y = (X flat, z_r)."""
    n = 2 * p.n_seg

    ps = p.replace(mu0=0.0, ct_block=0.0)  # frictionless: the blocks' tangential force is zero

    def residual(y):
        q = _pack(p, y[:n].reshape(p.n_seg, 2), x_r, y[n], theta)
        Q = conservative_forces(ps, road, q)
        X = y[:n].reshape(p.n_seg, 2)
        c = jnp.stack([x_r, y[n]])
        # steady rolling: the material flows along the stationary shape, X_i(t) = S(phi_i - spin t),
        # so its acceleration is spin^2 S'' (zero in the flat patch, centripetal elsewhere)
        accel = spin**2 * (jnp.roll(X, -1, axis=0) - 2.0 * X + jnp.roll(X, 1, axis=0)) / p.dphi**2
        f = Q[:n].reshape(p.n_seg, 2) - p.m_node * accel
        f = f.at[:, 1].add(-p.m_node * G)
        return jnp.concatenate([f.reshape(-1), jnp.atleast_1d(Q[RIM_Z] - load)])

    return residual(y), jax.jacfwd(residual)(y)


def _newton(p: FlexRingParams, road, load, x_r, spin, z_road, deflection_guess, theta):
    r"""Newton's method of `static_solve` as one `lax.while_loop` (vmappable): `(y, steps, residual)`.

    From the circle at the guessed deflection; each step solves $J\,\Delta y = -r$ and is cut to
    2 mm of node travel (the contact set changes between iterations); it stops once
    $\max|r| <$ 1e-6 of the load, or after `MAX_NEWTON` evaluations.
    """
    z_r = z_road + p.r_free - deflection_guess
    X = circle(p, jnp.stack([x_r, z_r]), theta)
    y0 = jnp.concatenate([X.reshape(-1), jnp.atleast_1d(z_r)])
    tol = 1e-6 * jnp.maximum(load, 1.0)

    def parts(y):
        r, J = _newton_parts(p, road, y, x_r, load, spin, theta)
        return r, J, jnp.max(jnp.abs(r))

    def cond(c):
        _, it, _, _, res = c
        return (res >= tol) & (it < MAX_NEWTON - 1)

    def body(c):
        y, it, r, J, _ = c
        step = jnp.linalg.solve(J, -r)
        scale = jnp.minimum(1.0, 2e-3 / jnp.max(jnp.abs(step)))
        y = y + scale * step
        return (y, it + 1) + parts(y)

    y, it, _, _, res = jax.lax.while_loop(cond, body, (y0, jnp.asarray(0)) + parts(y0))
    return y, it, res


_newton_jit = jax.jit(_newton)


def static_solve(p: FlexRingParams, road, load: float, x_r: float = 0.0, spin: float = 0.0,
                 z_road: float = 0.0, deflection_guess: float | None = None, theta: float = 0.0):
    """Static shape under `load` (N): returns `(q, info)`; `q` has the rim at $\\theta$ = `theta` (rad).

    `theta` turns the rim, and the belt's nodes with it, forward: the same tyre with its
    segments at another phase against the road (a whole segment, `p.dphi`, is the same shape).
    The Newton iterations run compiled, in one call (`_newton`); `static_solve_batch` solves
    many starts at once.

    Raises ValueError when Newton's method does not converge (residual above 1e-6 of the load).
    """
    n = 2 * p.n_seg
    guess = load / 2e5 if deflection_guess is None else deflection_guess
    f = jnp.float64
    y, it, res = _newton_jit(p, road, f(load), f(x_r), f(spin), f(z_road), f(guess), f(theta))
    res_norm = float(res)
    if not res_norm < 1e-6 * max(load, 1.0):
        raise ValueError(f"flexring static solve at load = {load:g} N did not converge "
                         f"(residual {res_norm:.3g} N after {MAX_NEWTON} Newton steps)")
    q = _pack(p, y[:n].reshape(p.n_seg, 2), x_r, y[n], theta)
    return q, {"iterations": int(it), "residual_N": res_norm, "deflection_m": float(z_road + p.r_free - y[n])}


def contact_length(p: FlexRingParams, road, q) -> float:
    """Contact length (m) along x: between the zero crossings of the block penetration.

    The blocks in belt order; the crossings on either side of the bottom's contact run are
    interpolated linearly in the penetration, so the length varies smoothly with the load.
    """
    g = strains(p, road, q)
    delta = np.asarray(g.delta).reshape(-1)
    x = np.asarray(g.x_tip).reshape(-1)
    m = delta.size
    bottom = int(np.argmax(delta))
    shift = m // 2 - bottom  # centre the contact run
    delta, x = np.roll(delta, shift), np.roll(x, shift)
    if delta[m // 2] <= 0:
        return 0.0
    k1 = m // 2
    while k1 > 0 and delta[k1 - 1] > 0:
        k1 -= 1
    k2 = m // 2
    while k2 < m - 1 and delta[k2 + 1] > 0:
        k2 += 1

    def crossing(i_out, i_in):
        t = -delta[i_out] / (delta[i_in] - delta[i_out])
        return x[i_out] + t * (x[i_in] - x[i_out])

    return float(abs(crossing(k2 + 1, k2) - crossing(k1 - 1, k1)))


def conservative_forces(p: FlexRingParams, road, q):
    """$-\\nabla U$ at rest (no velocities; with `p.mu0` = 0 no tangential block force): `tyre_forces`."""
    z = jnp.zeros_like(q)
    return tyre_forces(p, road, q, z, strains(p, road, q).x_tip, 1.0).Q


@jax.jit
def _stiffness(p: FlexRingParams, road, q):
    n = 2 * p.n_seg
    ps = p.replace(mu0=0.0, ct_block=0.0)
    return -jax.jacfwd(lambda x: conservative_forces(ps, road, q.at[:n].set(x))[:n])(q[:n])


@jax.jit
def _damping(p: FlexRingParams, road, q):
    n = 2 * p.n_seg
    tips = strains(p, road, q).x_tip
    ps = p.replace(mu0=0.0, ct_block=0.0)
    return -jax.jacfwd(lambda v: tyre_forces(ps, road, q, jnp.zeros_like(q).at[:n].set(v), tips, 1.0).Q[:n])(
        jnp.zeros(n))


def longest_step(p: FlexRingParams, road, q) -> tuple[float, float]:
    r"""Longest stable velocity Verlet step (s) at `q`, and the fastest natural frequency (rad/s).

    Per mode $i$ of the nodes linearised at `q` (contact included): $\omega_i\,\Delta t <
    2(\sqrt{1 + \zeta_i^2} - \zeta_i)$, the limit of the kick-drift-kick scheme with the
    damping force taken at the half-step velocity; $\zeta_i = \phi_i^\top C \phi_i / (2\omega_i)$
    from the mass-normalised mode shapes.
    """
    return _step_limit(np.asarray(_stiffness(p, road, q)), np.asarray(_damping(p, road, q)), float(p.m_node))


def _step_limit(K: np.ndarray, C: np.ndarray, m: float) -> tuple[float, float]:
    """`longest_step`'s limit (s) and fastest frequency (rad/s) from the nodes' K, C and mass m."""
    w2, vec = np.linalg.eigh(0.5 * (K + K.T) / m)
    w = np.sqrt(np.maximum(w2, 1e-12))
    zeta = np.einsum("ik,ij,jk->k", vec, 0.5 * (C + C.T) / m, vec) / (2.0 * w)
    limit = 2.0 * (np.sqrt(1.0 + zeta**2) - zeta) / w
    return float(np.min(limit)), float(np.max(w))


def ring_modes(p: FlexRingParams, n_max: int = 3) -> list[dict]:
    """Natural frequencies of the unloaded ring on a clamped rim, by circumferential order n.

    The nodes' stiffness matrix at the inflated circle (no road contact), eigenvectors
    sorted by their dominant Fourier order of the radial + tangential displacement; for each
    n <= `n_max` the lowest frequency (Hz; the n >= 1 modes come as cos/sin pairs).
    """
    from .flexring_params import continuum, ring_frequencies

    road = far_road()
    q = _pack(p, circle(p, jnp.zeros(2)), 0.0, 0.0)
    n = 2 * p.n_seg
    K = np.asarray(_stiffness(p, road, q))
    m = p.m_node
    w2, vec = np.linalg.eigh(0.5 * (K + K.T) / m)
    a = np.arange(p.n_seg) * p.dphi
    er = np.stack([np.cos(a), np.sin(a)], axis=1)
    et = np.stack([-np.sin(a), np.cos(a)], axis=1)
    found: dict[int, float] = {}
    for k in np.argsort(w2):
        X = vec[:, k].reshape(p.n_seg, 2)
        spec = np.abs(np.fft.rfft(np.sum(X * er, axis=1))) ** 2 + np.abs(np.fft.rfft(np.sum(X * et, axis=1))) ** 2
        order = int(np.argmax(spec))
        if order <= n_max and order not in found:
            found[order] = math.sqrt(max(w2[k], 0.0)) / (2 * math.pi)
    c = continuum(p)
    return [{"n": order, "discrete_hz": found.get(order, float("nan")),
             "analytic_hz": float(ring_frequencies(**c, n=order)[0])} for order in range(n_max + 1)]


def far_road():
    """A road far below the tyre (no block touches it)."""
    from .flexring import ContactRoad

    return ContactRoad(-2.0, 1.0, jnp.full(5, -10.0))

