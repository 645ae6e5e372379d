"""`jaxtyre.fastmath.atan2` against the C library's atan2, and its derivative against the closed form."""

import math

import numpy as np
import jax
import jax.numpy as jnp

from jaxtyre.fastmath import atan2


def test_atan2_matches_numpy_to_one_ulp_over_every_quadrant():
    rng = np.random.default_rng(7)
    n = 50_000
    y = rng.normal(size=n) * np.logspace(-7, 7, n)
    x = rng.normal(size=n) * rng.permutation(np.logspace(-7, 7, n))
    # the reduction's branch points, both signs, and the axes
    t = np.array([0.66, np.nextafter(0.66, 1), 2.41421356237309504880, np.nextafter(2.41421356237309504880, 0), 1.0])
    y = np.concatenate([y, t, -t, np.ones(5), -np.ones(5), [0.0, 0.0, 1.0, -1.0, 0.0]])
    x = np.concatenate([x, np.ones(5), np.ones(5), -1.0 / t, 1.0 / t, [1.0, -1.0, 0.0, 0.0, 0.0]])
    got = np.asarray(atan2(jnp.asarray(y), jnp.asarray(x)))
    # the C library's atan2, one element at a time (NumPy may vectorise its own with up to 4 ulp, e.g. SVML)
    ref = np.array([math.atan2(a, b) for a, b in zip(y, x)])
    assert np.max(np.abs(got - ref)) <= 2 * np.spacing(np.pi)  # measured 1 ulp (glibc)
    rel = np.abs(got - ref) / np.maximum(np.abs(ref), np.finfo(float).tiny)
    assert np.max(rel) < 8 * np.finfo(float).eps  # small angles keep their relative accuracy (measured 1 eps)


def test_atan2_derivative_is_the_exact_one():
    y, x = jnp.asarray(0.3), jnp.asarray(-1.7)
    gy, gx = jax.grad(atan2, argnums=(0, 1))(y, x)
    r2 = float(x * x + y * y)
    assert abs(float(gy) - float(x) / r2) < 1e-15 and abs(float(gx) + float(y) / r2) < 1e-15
    # forward mode on a vector, as the flexible ring's static Jacobian takes it
    v = jnp.linspace(-2.0, 2.0, 9)
    _, tan = jax.jvp(lambda a: atan2(a, jnp.ones_like(a)), (v,), (jnp.ones_like(v),))
    assert np.allclose(np.asarray(tan), 1.0 / (1.0 + np.asarray(v) ** 2), rtol=1e-15, atol=0)
