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

from .equations import RIM_THETA, RIM_X, RIM_Z, ContactRoad, G, circle, n_coords, strains, tyre_forces
from .extension import extension_matrices
from .integrator import check_scheme
from .params import FlexRingParams, continuum, ring_frequencies

MAX_NEWTON = 80


def _pack(p: FlexRingParams, X, x_r, z_r, theta=0.0):
    q = jnp.zeros(n_coords(p))
    q = q.at[: 2 * p.n_seg].set(X.reshape(-1))
    return q.at[RIM_X].set(x_r).at[RIM_Z].set(z_r).at[RIM_THETA].set(theta)


def static_residual(p: FlexRingParams, road, y, x_r, load, spin, theta=0.0):
    """Residual (N) of the static equations in the unknowns y = (X flat, z_r): the nodes' forces
    less their steady-rolling inertia and weight, and the rim's vertical force less `load`."""
    n = 2 * p.n_seg
    ps = p.replace(mu0=0.0, ct_block=0.0)  # frictionless: the blocks' tangential force is zero
    q = _pack(p, y[:n].reshape(p.n_seg, 2), x_r, y[n], theta)
    Q = conservative_forces(ps, road, q)
    X = y[:n].reshape(p.n_seg, 2)
    # steady rolling: the material flows along the stationary shape, X_i(t) = S(phi_i - spin t),
    # so its acceleration is spin^2 S'' (zero in the flat patch, centripetal elsewhere)
    accel = spin**2 * (jnp.roll(X, -1, axis=0) - 2.0 * X + jnp.roll(X, 1, axis=0)) / p.dphi**2
    f = Q[:n].reshape(p.n_seg, 2) - p.m_node * accel
    f = f.at[:, 1].add(-p.m_node * G)
    return jnp.concatenate([f.reshape(-1), jnp.atleast_1d(Q[RIM_Z] - load)])


@jax.jit
def _newton_parts(p: FlexRingParams, road, y, x_r, load, spin, theta=0.0):
    """Residual and Jacobian of the static equations (`static_residual`) at y = (X flat, z_r)."""
    return banded_jacobian(lambda u: static_residual(p, road, u, x_r, load, spin, theta), y, p.n_seg)


#: node reach of the static equations: node i's forces depend on nodes i-2 .. i+2 (bending couples a
#: node's angle to its neighbours'); the rim's z couples to all (`tests/test_flexring.py` checks it)
BAND = 2


def _colouring(n_seg: int, rim: bool):
    """(g, rows, columns, colours, tangents): the compression of the banded node block (static, NumPy)."""
    g = next(d for d in range(2 * BAND + 1, n_seg + 1) if n_seg % d == 0)  # nodes g apart share a colour
    n = 2 * n_seg
    tangent = np.zeros((2 * g + rim, n + rim))
    for j in range(n_seg):
        for k in (0, 1):
            tangent[2 * (j % g) + k, 2 * j + k] = 1.0
    if rim:
        tangent[2 * g, n] = 1.0  # the rim's z: a column of its own
    rows, cols, colour = [], [], []
    for i in range(n):
        for dj in range(-BAND, BAND + 1):
            j = (i // 2 + dj) % n_seg
            for k in (0, 1):
                rows.append(i)
                cols.append(2 * j + k)
                colour.append(2 * (j % g) + k)
    return g, np.array(rows), np.array(cols), np.array(colour), tangent


def banded_jacobian(fn, y, n_seg: int, rim: bool = True):
    r"""`(fn(y), J)`: `fn`'s value and Jacobian (`jax.jacfwd`'s, to rounding) from $2g$ (+1)
    forward tangents (and one reverse one) instead of one per unknown.

    `y` is the nodes' coordinates (x, z interleaved), and with `rim` the rim's z last; so is
    `fn(y)`, its last entry then the rim's equation. The node rows depend on the nodes within
    `BAND` only, so the node columns are compressed (Curtis-Powell-Reid colouring): nodes $g$
    apart ($g \ge 2\,$`BAND` + 1, the least such divisor of $N$) share a tangent per coordinate,
    and each entry is read back from its colour's product. With `rim`, the rim's z column
    (dense) gets its own tangent and the rim's row (dense) one reverse product.
    """
    g, rows, cols, colour, tangent = _colouring(n_seg, rim)
    n = 2 * n_seg
    r, lin = jax.linearize(fn, y)
    JV = jax.vmap(lin)(jnp.asarray(tangent, dtype=y.dtype))  # J @ tangent, one row per tangent
    J = jnp.zeros((n + rim, n + rim), dtype=y.dtype).at[rows, cols].set(JV[colour, rows])
    if not rim:
        return r, J
    J = J.at[:, n].set(JV[2 * g])
    (rim_row,) = jax.linear_transpose(lin, y)(jnp.zeros_like(r).at[n].set(1.0))
    return r, J.at[n].set(rim_row)


def newton_loop(p: FlexRingParams, road, y0, x_r, load, spin, theta, tol, max_steps):
    r"""Step-limited Newton iterations on the static equations (vmappable): `(y, steps, residual, r, J)`.

    From `y0` = (X flat, $z_r$), while $\max|r(y)| \ge$ `tol` (N) and fewer than `max_steps`
    steps were taken: solve $J\,\Delta y = -r$, cut the step to 2 mm of node travel (the contact
    set changes between iterations), step. Returns the last iterate, the steps taken, its
    residual norm and its residual and Jacobian (`_newton_parts`). One function for both starts:
    `static_solve` (from the circle, `tol` 1e-6 of the load) and the rolling start's refinement
    (`flexring_model.steady_start`, from a solved shape to `NEWTON_TIGHT` of the load).
    """

    def cond(c):
        return ~c[-1]

    def body(c):
        # the residual and Jacobian once per iteration (traced once: they dominate the compilation)
        y, it, _, _, _, _ = c
        r, J = _newton_parts(p, road, y, x_r, load, spin, theta)
        res = jnp.max(jnp.abs(r))
        done = ~(res >= tol) | (it >= max_steps)  # NaN stops it too
        step = jnp.linalg.solve(J, -r)
        scale = jnp.minimum(1.0, 2e-3 / jnp.maximum(jnp.max(jnp.abs(step)), 1e-30))
        return jnp.where(done, y, y + scale * step), it + jnp.where(done, 0, 1), res, r, J, done

    n = y0.shape[0]
    init = (y0, jnp.asarray(0), jnp.asarray(jnp.inf, y0.dtype), jnp.zeros_like(y0), jnp.zeros((n, n), y0.dtype),
            jnp.asarray(False))
    y, it, res, r, J, _ = jax.lax.while_loop(cond, body, init)
    return y, it, res, r, J


#: `newton_loop` compiled: every static solve and every refined start of a build share its one compilation
newton_jit = jax.jit(newton_loop)


def unknowns(p: FlexRingParams, q):
    """The static equations' unknowns y = (X flat, $z_r$) of a state `q`."""
    return jnp.concatenate([q[: 2 * p.n_seg], q[RIM_Z][None]])


@jax.jit
def state_of(p: FlexRingParams, y, x_r, theta):
    """The state q of the unknowns y = (X flat, $z_r$) with the rim at `x_r` (m), `theta` (rad)."""
    n = 2 * p.n_seg
    return _pack(p, y[:n].reshape(p.n_seg, 2), x_r, y[n], theta)


@jax.jit
def _circle_unknowns(p: FlexRingParams, x_r, z_r, theta):
    return unknowns(p, _pack(p, circle(p, jnp.stack([x_r, z_r]), theta), x_r, z_r, theta))


def static_solve(p: FlexRingParams, road, load: float, x_r: float = 0.0, spin: float = 0.0,
                 z_road: float = 0.0, deflection_guess: float | None = None, theta: float = 0.0,
                 with_jacobian: bool = False):
    """Static shape under `load` (N): returns `(q, info)`; `q` has the rim at $\\theta$ = `theta` (rad).

    `theta` turns the rim, and the belt's nodes with it, forward: the same tyre with its
    segments at another phase against the road (a whole segment, `p.dphi`, is the same shape).
    Newton's method (`newton_loop`, compiled, one call) from the circle at the guessed
    deflection until the residual is below 1e-6 of the load, at most `MAX_NEWTON` evaluations.
    `with_jacobian=True` returns `(q, info, J)`, J the static equations' Jacobian at `q`
    (`stiffness_from` turns it into the nodes' stiffness).

    Raises ValueError when Newton's method does not converge (residual above 1e-6 of the load).
    """
    n = 2 * p.n_seg
    guess = load / 2e5 if deflection_guess is None else deflection_guess
    f = jnp.float64
    y0 = _circle_unknowns(p, f(x_r), f(z_road + p.r_free - guess), f(theta))
    y, it, res, _, J = newton_jit(p, road, y0, f(x_r), f(load), f(spin), f(theta), f(1e-6 * max(load, 1.0)),
                                  MAX_NEWTON - 1)
    res_norm = float(res)
    if not res_norm < 1e-6 * max(load, 1.0):
        raise ValueError(f"flexring static solve at load = {load:g} N did not converge "
                         f"(residual {res_norm:.3g} N after {MAX_NEWTON} Newton evaluations)")
    q = state_of(p, y, f(x_r), f(theta))
    info = {"iterations": int(it), "residual_N": res_norm, "deflection_m": float(z_road + p.r_free - y[n])}
    return (q, info, np.asarray(J)) if with_jacobian else (q, info)


def static_and_step(p: FlexRingParams, road, load: float, x_r: float, spin: float, z_road: float = 0.0):
    """`(q, info, limit, omega)`: `static_solve` on the rig and `longest_step` there, its
    stiffness from the solve's own Jacobian (`stiffness_from`): what a build needs."""
    q, info, J = static_solve(p, road, load, x_r=x_r, spin=spin, z_road=z_road, with_jacobian=True)
    limit, omega = longest_step(p, road, q, stiffness_from(p, J, spin))
    return q, info, limit, omega


def stiffness_from(p: FlexRingParams, J, spin: float) -> np.ndarray:
    r"""The nodes' stiffness $K = -\partial Q/\partial X$ (N/m, interleaved x, z) from the static
    equations' Jacobian `J` (`newton_loop`) at `spin` (rad/s).

    The node rows of the residual are $Q(X) - m\Omega^2 L X/\Delta\varphi^2 - m g$ with $L$ the
    cyclic second difference along the belt (each coordinate on its own), so
    $K = -(J_{XX} + m\Omega^2 L/\Delta\varphi^2)$: what `_stiffness` differentiates, without
    compiling it again.
    """
    n = 2 * p.n_seg
    eye = np.eye(n)
    lap = np.roll(eye, 2, axis=1) + np.roll(eye, -2, axis=1) - 2.0 * eye
    return -(np.asarray(J)[:n, :n] + float(p.m_node) * spin**2 / float(p.dphi) ** 2 * lap)


_strains_jit = jax.jit(strains)


def contact_length(p: FlexRingParams, road, q) -> float:
    """Contact length (m) along x: between the zero crossings of the block penetration.

    The blocks in belt order; the crossings on either side of the bottom's contact run are
    interpolated linearly in the penetration, so the length varies smoothly with the load.
    """
    g = _strains_jit(p, road, q)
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
    fn = lambda v: tyre_forces(ps, road, q, jnp.zeros_like(q).at[:n].set(v), tips, 1.0).Q[:n]  # noqa: E731
    return -banded_jacobian(fn, jnp.zeros(n, dtype=q.dtype), p.n_seg, rim=False)[1]


def longest_step(p: FlexRingParams, road, q, K=None, scheme: str = "imex") -> tuple[float, float]:
    r"""Longest stable step (s) of `scheme` (`flexring_sim.SCHEMES`) at `q`, and the fastest natural
    frequency (rad/s) of what it integrates explicitly.

    Per mode $i$ of the nodes linearised at `q` (contact included): $\omega_i\,\Delta t <
    2(\sqrt{1 + \zeta_i^2} - \zeta_i)$, the limit of the kick-drift-kick scheme with the
    damping force taken at the half-step velocity; $\zeta_i = \phi_i^\top C \phi_i / (2\omega_i)$
    from the mass-normalised mode shapes. `"imex"`: of the stiffness and damping less the
    extension's excess over the prestress (`flexring_extension.extension_matrices`), which it
    integrates by the trapezoidal rule. `K`: the nodes' stiffness at `q` when known
    (`stiffness_from`), else differentiated here.
    """
    K = np.asarray(_stiffness(p, road, q)) if K is None else np.asarray(K)
    C = np.asarray(_damping(p, road, q))

    if check_scheme(scheme) == "imex":
        K_ext, C_ext = extension_matrices(p, q)
        K, C = K - K_ext, C - C_ext
    return _step_limit(K, C, float(p.m_node))


def _step_limit(K: np.ndarray, C: np.ndarray, m: float) -> tuple[float, float]:
    """`longest_step`'s limit (s) and fastest frequency (rad/s) from the nodes' K, C and mass m."""
    w2, vec = np.linalg.eigh(0.5 * (K + K.T) / m)
    w = np.sqrt(np.maximum(w2, 1e-12))
    zeta = np.sum(vec * ((0.5 * (C + C.T) / m) @ vec), axis=0) / (2.0 * w)
    limit = 2.0 * (np.sqrt(1.0 + zeta**2) - zeta) / w
    return float(np.min(limit)), float(np.max(w))


def ring_modes(p: FlexRingParams, n_max: int = 3) -> list[dict]:
    """Natural frequencies of the unloaded ring on a clamped rim, by circumferential order n.

    The nodes' stiffness matrix at the inflated circle (no road contact), eigenvectors
    sorted by their dominant Fourier order of the radial + tangential displacement; for each
    n <= `n_max` the lowest frequency (Hz; the n >= 1 modes come as cos/sin pairs).
    """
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
    return ContactRoad(-2.0, 1.0, jnp.full(5, -10.0))

