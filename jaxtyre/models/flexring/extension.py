r"""The belt's extension, treated implicitly: its forces, its linear solve, its matrices.

The flexible ring's fastest mode is the belt stretching node against node,
$\omega \approx 2\sqrt{k_\mathrm{ext}/m}$ (25 769 rad/s for frey_ps2 at 100 segments, spread
over the whole belt; `docs/flexring_batch.md`), far above anything a road excites, and it alone
sets the explicit step. The integrator (`models.flexring.integrator`, scheme `"imex"`) therefore integrates
the extension's excess over the prestress,

$$F_i = k_\mathrm{ext}(l_i - l_0)\,t_i + c_\mathrm{ext}\,\dot l_i\,t_i \quad\text{on node } i,
\qquad -F_i \text{ on node } i + 1,$$

($t_i = s_i / l_i$, $s_i = X_{i+1} - X_i$, $\dot l_i = t_i\cdot\dot s_i$) by the trapezoidal rule, and
everything else (the prestress $T_0 t_i$, bending, sidewalls, pressure, contact, friction)
explicitly, as before.

## The linear solve

One linearised trapezoidal step needs $(M + \alpha B^\top B)\,\delta = M r$ with $M = m I$,
$\alpha = \tfrac{h^2}{4}k_\mathrm{ext} + \tfrac{h}{2}c_\mathrm{ext}$ and $B$ ($N \times 2N$) the
segments' length changes, row $i$: $-t_i^\top$ at node $i$, $+t_i^\top$ at node $i + 1$. By
Woodbury,

$$\delta = r - B^\top S^{-1} B r,\qquad S = \frac{m}{\alpha} I + B B^\top,$$

$S$ cyclic tridiagonal, $S_{ii} = m/\alpha + 2 = a$, $S_{i,i+1} = -t_i\cdot t_{i+1}$. Its
off-diagonal is $-\cos\psi$ of the bending angle, close to the round belt's $-\cos\Delta\varphi$:
$S = S_0 - E$ with $S_0$ the circulant of the round belt, whose inverse is known in closed form,

$$(S_0^{-1})_{ij} = g(|i - j|),\qquad g(d) = \frac{\rho^d + \rho^{N-d}}{\sqrt{a^2 - 4c^2}\,(1 - \rho^N)},
\qquad \rho = \frac{2c}{a + \sqrt{a^2 - 4c^2}},\quad c = \cos\Delta\varphi$$

(the lattice Green's function of $a y_i - c(y_{i-1} + y_{i+1})$, summed round the ring). The solve
is $y_0 = S_0^{-1} b$, then `EXTENSION_ITERATIONS` corrections $y_{k+1} = S_0^{-1}(b + E y_k)$,
each contracting the error by about $2\max|t_i\cdot t_{i+1} - c|/(a - 2c)$ (a few per cent at
a cleat's contact edges).
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from .params import FlexRingParams

EXTENSION_ITERATIONS = 1  # corrections of the circulant solve by the belt's actual bending angles


def extension_forces(p: FlexRingParams, q, qd):
    """The extension's excess over the prestress on the nodes (2N, `to_soa` layout: all x, then all z)
    and the segments' unit vectors `t` (2, N). `q`, `qd`: the `to_soa` layout (the rim's ignored).

    Written for few XLA kernels: positions and velocities shifted together, once, as one (4, N) array."""
    N = p.n_seg
    Y = jnp.concatenate([q[: 2 * N].reshape(2, N), qd[: 2 * N].reshape(2, N)])
    S = jnp.roll(Y, -1, axis=1) - Y  # segment i: s_i and its rate
    il = 1.0 / jnp.sqrt(S[0] * S[0] + S[1] * S[1])
    t = S[:2] * il
    T = p.k_ext * (S[0] * t[0] + S[1] * t[1] - p.seg_length) + p.c_ext * (t[0] * S[2] + t[1] * S[3])
    f = T * t  # on node i (toward i + 1); -f on node i + 1
    return (f - jnp.roll(f, 1, axis=1)).reshape(-1), t


def green(p: FlexRingParams, alpha):
    r"""$S_0^{-1}$ (N x N) of the module docstring for the step's $\alpha$ (kg; traced: a leaf of `p` may be)."""
    N = p.n_seg
    c = math.cos(2.0 * math.pi / N)
    a = p.m_node / alpha + 2.0
    root = jnp.sqrt(a * a - 4.0 * c * c)
    rho = 2.0 * c / (a + root)
    d = jnp.arange(N)
    g = (rho ** d + rho ** (N - d)) / (root * (1.0 - rho ** N))
    idx = np.mod(np.arange(N)[None, :] - np.arange(N)[:, None], N)
    return g[idx]


def extension_solve(p: FlexRingParams, t, r, G, iterations: int = EXTENSION_ITERATIONS):
    r"""$\delta = (M + \alpha B^\top B)^{-1} M r$ on the nodes (`to_soa`: x then z, 2N), `t` (2, N) the
    segments' unit vectors that define $B$, `G` = `green(p, alpha)` (module docstring)."""
    N = p.n_seg
    r = r.reshape(2, N)
    d = jnp.roll(r, -1, axis=1) - r
    b = t[0] * d[0] + t[1] * d[1]
    y = G @ b
    if iterations:
        tn = jnp.roll(t, -1, axis=1)
        dev = t[0] * tn[0] + t[1] * tn[1] - math.cos(2.0 * math.pi / N)  # t_i . t_{i+1} - c
        for _ in range(iterations):
            y = G @ (b + jnp.roll(dev * y, 1) + dev * jnp.roll(y, -1))
    yt = t * y  # B^T y: segment i gives -t_i y_i to node i, +t_i y_i to node i + 1; delta = r - B^T y
    return (r + yt - jnp.roll(yt, 1, axis=1)).reshape(-1)


def extension_matrices(p: FlexRingParams, q) -> tuple[np.ndarray, np.ndarray]:
    r"""The extension's excess as stiffness and damping matrices of the nodes (2N x 2N, interleaved
    x, z, as `flexring.static`'s): per segment $k_\mathrm{ext}[t t^\top + (1 - l_0/l)(I - t t^\top)]$
    and $c_\mathrm{ext}\,t t^\top$ between its two nodes. `q`: interleaved coordinates."""
    N = p.n_seg
    X = np.asarray(q[: 2 * N], dtype=float).reshape(N, 2)
    s = np.roll(X, -1, axis=0) - X
    l = np.linalg.norm(s, axis=1)
    t = s / l[:, None]
    tt = t[:, :, None] * t[:, None, :]
    Ks = float(p.k_ext) * (tt + (1.0 - float(p.seg_length) / l)[:, None, None] * (np.eye(2) - tt))
    Cs = float(p.c_ext) * tt
    K, C = np.zeros((2 * N, 2 * N)), np.zeros((2 * N, 2 * N))
    for i in range(N):
        a, b = slice(2 * i, 2 * i + 2), slice(2 * ((i + 1) % N), 2 * ((i + 1) % N) + 2)
        for A, blk in ((K, Ks[i]), (C, Cs[i])):
            A[a, a] += blk
            A[b, b] += blk
            A[a, b] -= blk
            A[b, a] -= blk
    return K, C
