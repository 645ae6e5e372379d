r"""Elementwise functions that XLA's CPU backend evaluates slowly in float64, written in `jnp`.

XLA lowers a float64 `atan2` on CPU to a scalar library call: 16-30 ns per element on this
project's 2-core machine, against about 1 ns for a fused polynomial (measured 2026-12-18 with
100 and 64 x 100 elements in a `lax.scan`). The flexible ring takes one `atan2` per segment and
step (its bending angles), so this module gives it one made of adds, multiplies and two
divisions, which XLA fuses and vectorises with its neighbours.

`atan2(y, x)` follows Cephes' `atan` (S. L. Moshier, `atan.c`, public domain): the argument
$t = |y/x|$ is reduced to $|t| \le 0.66$ by $\arctan t = \pi/2 + \arctan(-1/t)$ above
$\tan(3\pi/8)$ and $\arctan t = \pi/4 + \arctan\frac{t - 1}{t + 1}$ between 0.66 and
$\tan(3\pi/8)$, then $\arctan t \approx t + t\,z\,P(z)/Q(z)$, $z = t^2$, a (4, 5) rational
function; the quadrant follows the signs of $x$ and $y$ as in C's `atan2`. Its error is at
most 1 ulp of $\pi$ (`tests/test_fastmath.py`, against NumPy over 14 decades and every
quadrant). Its derivative is the exact one, $(x\,\mathrm{d}y - y\,\mathrm{d}x)/(x^2 + y^2)$
(`jax.custom_jvp`), not the polynomial's.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

_P = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
      -1.228866684490136173410e2, -6.485021904942025371773e1)
_Q = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
      4.853903996359136964868e2, 1.945506571482613964425e2)
_T3P8 = 2.41421356237309504880  # tan(3 pi / 8)
_MOREBITS = 6.123233995736765886130e-17  # pi/2 - fl(pi/2)


def _atan(t):
    """arctan(t) for any real t (Cephes' reduction and rational function)."""
    a = jnp.abs(t)
    big = a > _T3P8
    mid = (~big) & (a > 0.66)
    r = jnp.where(big, -1.0 / jnp.where(big, a, 1.0), jnp.where(mid, (a - 1.0) / (a + 1.0), a))
    base = jnp.where(big, 0.5 * math.pi, jnp.where(mid, 0.25 * math.pi, 0.0))
    z = r * r
    num = (((_P[0] * z + _P[1]) * z + _P[2]) * z + _P[3]) * z + _P[4]
    den = ((((z + _Q[0]) * z + _Q[1]) * z + _Q[2]) * z + _Q[3]) * z + _Q[4]
    r = r * (z * num / den) + r + jnp.where(big, _MOREBITS, jnp.where(mid, 0.5 * _MOREBITS, 0.0))
    return jnp.where(t < 0.0, -(base + r), base + r)


@jax.custom_jvp
def atan2(y, x):
    r"""The angle of $(x, y)$ in $(-\pi, \pi]$ (rad), as `jnp.arctan2`, as fused arithmetic (see the module)."""
    zero_x = x == 0.0
    a = _atan(y / jnp.where(zero_x, 1.0, x))
    a = jnp.where(x < 0.0, a + jnp.where(jnp.signbit(y), -math.pi, math.pi), a)
    return jnp.where(zero_x, jnp.where(y == 0.0, jnp.where(jnp.signbit(x), jnp.where(jnp.signbit(y), -math.pi, math.pi), 0.0 * y),
                                       jnp.sign(y) * (0.5 * math.pi)), a)


@atan2.defjvp
def _atan2_jvp(primals, tangents):
    y, x = primals
    dy, dx = tangents
    r2 = x * x + y * y
    return atan2(y, x), (x * dy - y * dx) / r2
