r"""RKC2: the second-order Runge-Kutta-Chebyshev method, as a diffrax solver.

The rigid ring's stiffness is in a few fast, heavily damped modes: the light tread mass
on the contact and residual dampers gives real eigenvalues of $-1.5\times10^4$ to
$-2.4\times10^4$ 1/s (frey_ps2), while what a cleat excites lies below ~1 kHz. An explicit
method with a long stability interval along the negative real axis integrates such a
spectrum at the step the *accuracy* needs, with stages that grow only as the square root
of the stiffness. RKC (van der Houwen & Sommeijer 1980; Sommeijer, Shampine & Verwer 1997,
*J. Comput. Appl. Math.* 88) is that method: $s$ stages, order 2, damped Chebyshev
stability polynomial

$$R_s(z) = a_s + b_s\,T_s(w_0 + w_1 z),\qquad w_0 = 1 + \frac{\varepsilon}{s^2},\quad
w_1 = \frac{T_s'(w_0)}{T_s''(w_0)},$$

stable on the real interval $[-\beta_s, 0]$ with $\beta_s = (1 + w_0)/w_1 \approx 0.65\,s^2$
(damping $\varepsilon = 2/13$, so $|R_s| \le 1 - \varepsilon/3$ inside it). One step from
$(t_n, y_n)$, $h$:

$$Y_0 = y_n,\quad Y_1 = Y_0 + \tilde\mu_1 h F_0,$$
$$Y_j = (1 - \mu_j - \nu_j) Y_0 + \mu_j Y_{j-1} + \nu_j Y_{j-2} + \tilde\mu_j h F_{j-1}
       + \tilde\gamma_j h F_0 \quad (j = 2 .. s),\qquad y_{n+1} = Y_s,$$

$F_j = f(t_n + c_j h, Y_j)$, with $b_j = T_j''(w_0)/T_j'(w_0)^2$ ($b_0 = b_1 = b_2$),
$a_j = 1 - b_j T_j(w_0)$, $\tilde\mu_1 = b_1 w_1$, $\mu_j = 2 b_j w_0 / b_{j-1}$,
$\nu_j = -b_j / b_{j-2}$, $\tilde\mu_j = 2 b_j w_1 / b_{j-1}$, $\tilde\gamma_j = -a_{j-1}\tilde\mu_j$,
$c_j = w_1 T_j''(w_0)/T_j'(w_0)$ ($c_1 = c_2 / T_2'(w_0)$, $c_s = 1$).

$F_0$ at the next step is $f(t_{n+1}, y_{n+1})$, evaluated at the end of this one (first
same as last): $s$ evaluations of $f$ a step, and the step's two end slopes give diffrax a
third-order Hermite dense output. `stages_for` picks the fewest stages whose $R_s$ holds
a given spectrum (`scenario.check_step` calls it with the linearised tyre's eigenvalues).
"""

from __future__ import annotations

from typing import ClassVar

import diffrax
import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import numpy as np

DAMPING = 2.0 / 13.0  # epsilon: Sommeijer, Shampine & Verwer's choice
MAX_STAGES = 64


def _chebyshev(s: int, w0: float):
    """$T_j(w_0)$, $T_j'(w_0)$, $T_j''(w_0)$ for j = 0 .. s (three-term recurrences)."""
    T, dT, d2T = [1.0, w0], [0.0, 1.0], [0.0, 0.0]
    for j in range(2, s + 1):
        T.append(2.0 * w0 * T[j - 1] - T[j - 2])
        dT.append(2.0 * T[j - 1] + 2.0 * w0 * dT[j - 1] - dT[j - 2])
        d2T.append(4.0 * dT[j - 1] + 2.0 * w0 * d2T[j - 1] - d2T[j - 2])
    return T, dT, d2T


def coefficients(s: int, damping: float = DAMPING):
    """The step's coefficients: `(mu1_tilde, [(mu, nu, mu_tilde, gamma_tilde) for j = 2..s], c[0..s])`."""
    if s < 2:
        raise ValueError(f"RKC2 needs at least 2 stages, not {s}")
    w0 = 1.0 + damping / s**2
    T, dT, d2T = _chebyshev(s, w0)
    w1 = dT[s] / d2T[s]
    b = [0.0] * (s + 1)
    for j in range(2, s + 1):
        b[j] = d2T[j] / dT[j] ** 2
    b[0] = b[1] = b[2]
    a = [1.0 - b[j] * T[j] for j in range(s + 1)]
    c = [0.0] * (s + 1)
    for j in range(2, s + 1):
        c[j] = w1 * d2T[j] / dT[j]
    c[1] = c[2] / dT[2]
    rows = []
    for j in range(2, s + 1):
        mut = 2.0 * b[j] * w1 / b[j - 1]
        rows.append((2.0 * b[j] * w0 / b[j - 1], -b[j] / b[j - 2], mut, -a[j - 1] * mut))
    return b[1] * w1, tuple(rows), tuple(c)


def stability(s: int, z, damping: float = DAMPING):
    r"""$R_s(z)$ for complex `z` (NumPy): the factor one step applies to the mode $e^{\lambda t}$, $z = \lambda h$."""
    w0 = 1.0 + damping / s**2
    T, dT, d2T = _chebyshev(s, w0)
    w1 = dT[s] / d2T[s]
    b_s = d2T[s] / dT[s] ** 2
    x = w0 + w1 * np.asarray(z, dtype=complex)
    t_prev, t_cur = np.ones_like(x), x  # T_s(x) by the recurrence (valid for complex x)
    for _ in range(2, s + 1):
        t_prev, t_cur = t_cur, 2.0 * x * t_cur - t_prev
    return (1.0 - b_s * T[s]) + b_s * t_cur


def real_bound(s: int, damping: float = DAMPING) -> float:
    r"""$\beta_s$: $R_s$ is stable on $[-\beta_s, 0]$ (where $w_0 + w_1 z$ reaches $-1$; for even $s$ the
    region runs a little further, to $-2$ for $s = 2$)."""
    w0 = 1.0 + damping / s**2
    _, dT, d2T = _chebyshev(s, w0)
    return (1.0 + w0) * d2T[s] / dT[s]


def stages_for(eigenvalues, dt: float, margin: float = 1.0, damping: float = DAMPING) -> int | None:
    r"""The fewest stages (2 .. `MAX_STAGES`) that hold every eigenvalue $\lambda$ at step `dt` (s), scaled
    by `margin` $m$, or None when even `MAX_STAGES` cannot.

    $z = m\lambda\,dt$ is held when $|R_s(z)| \le 1$ and, for a stiff mode ($|z| \ge 1$), when the step
    also damps it by the method's design damping, $|R_s(z)| \le 1 - \varepsilon/4$: near the end of
    the interval $|R_s|$ approaches 1 (two stages: $R_2(-2) = 1$), and the fast mode then rings from
    step to step instead of settling onto its slow, quasi-static part (`tests/test_rkc.py`)."""
    ev = np.asarray(eigenvalues, dtype=complex).ravel()
    if not np.all(np.isfinite(ev)):
        return None
    z = margin * dt * ev
    return next((s for s in range(2, MAX_STAGES + 1) if holds(s, z, damping)), None)


def holds(s: int, z, damping: float = DAMPING) -> bool:
    r"""Whether `s` stages hold every $z = \lambda h$ (the rule of [`stages_for`][])."""
    z = np.asarray(z, dtype=complex)
    with np.errstate(all="ignore"):  # far outside the region the polynomial overflows: not held
        r = np.abs(stability(s, z, damping))
    return bool(np.all(r <= 1.0 + 1e-12) and np.all(r[np.abs(z) >= 1.0] <= 1.0 - damping / 4.0))


def _stored(tree, t):
    r"""`tree` unchanged, but computed once and kept in memory: $x / 1$ with a 1 known only at run
    time ($1 + 0\cdot t$; a constant divisor would be folded away).

    XLA's CPU fusion recomputes a cheap elementwise value inside every kernel that reads it. A
    stage value $Y_j$ is a combination of five arrays per state component, and it is read by
    the many kernels of the next right-hand side, each of which then read those five again
    from memory. A division counts as expensive and is never duplicated into several consumers,
    so $Y_j$ is written once and read as one array. Measured side by side (`make bench`'s
    population, 2 XLA devices, alternating calls): 1.14-1.19x at 2048 members, 1.08x at 256;
    the loop's copies 64 -> 49; the forces within 1e-12 of their peaks (the fused kernels round
    in another order). `optimization_barrier` cannot do this: XLA's CPU pipeline removes it
    before fusion."""
    one = 1.0 + 0.0 * t
    return jtu.tree_map(lambda x: x / one, tree)


def _combine(weights, trees):
    """$\\sum_i w_i y_i$ over pytrees of the same structure."""
    return jtu.tree_map(lambda *xs: sum(w * x for w, x in zip(weights, xs)), *trees)


class RKC2(diffrax.AbstractSolver):
    """Second-order Runge-Kutta-Chebyshev (see the module docstring) with `stages` stages.

    Fixed steps only (no error estimate): use it with `diffrax.ConstantStepSize`.
    """

    stages: int = eqx.field(static=True, default=3)
    damping: float = eqx.field(static=True, default=DAMPING)

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = diffrax.ThirdOrderHermitePolynomialInterpolation.from_k

    def order(self, terms):
        return 2

    def init(self, terms, t0, t1, y0, args):
        return terms.vf(t0, y0, args)  # F_0 of the first step (first same as last after it)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        mu1, rows, c = coefficients(self.stages, self.damping)
        h = t1 - t0
        f = lambda t, y: terms.vf(t, y, args)  # noqa: E731
        if made_jump is False:  # a fixed-step driver that never jumps (simulate._fixed_steps)
            f0 = solver_state
        else:
            f0 = jax.lax.cond(eqxi.unvmap_any(made_jump), lambda: f(t0, y0), lambda: solver_state)
        # the intermediate stages stored once (`_stored`); the last one is the step's result
        y_prev2, y_prev = y0, _stored(_combine((1.0, mu1 * h), (y0, f0)), t0)
        for j, (mu, nu, mut, gt) in enumerate(rows, start=2):
            fj = f(t0 + c[j - 1] * h, y_prev)
            y_j = _combine((1.0 - mu - nu, mu, nu, mut * h, gt * h), (y0, y_prev, y_prev2, fj, f0))
            y_prev2, y_prev = y_prev, (y_j if j == self.stages else _stored(y_j, t0))
        y1 = y_prev
        f1 = f(t1, y1)
        k0 = jtu.tree_map(lambda x: h * x, f0)
        k1 = jtu.tree_map(lambda x: h * x, f1)
        dense = dict(y0=y0, y1=y1, k=jtu.tree_map(lambda a, b: jnp.stack([a, b]), k0, k1))
        return y1, None, dense, f1, diffrax.RESULTS.successful

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)

