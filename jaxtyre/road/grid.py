r"""Uniform-grid look-up, shared by the road profile and the effective road.

A table $v_i$ sampled at $x_i = x_0 + i\,\Delta x$, $i = 0 \dots n-1$, is read by
linear interpolation with the index computed directly from the grid (O(1), no
search: this runs inside ODE right-hand sides millions of times):

$$
s = \frac{x - x_0}{\Delta x}, \quad
i = \operatorname{clip}(\lfloor s \rfloor, 0, n - 2), \quad
t = \operatorname{clip}(s - i, 0, 1), \quad
v(x) = (1 - t)\, v_i + t\, v_{i+1}.
$$

Outside $[x_0, x_0 + (n-1)\Delta x]$ the end values are held, and the derivative
with respect to $x$ is zero there (the clip of $t$ stops it).

Also here: the small helpers that tell a concrete Python/NumPy value from a JAX
tracer, and the one-line `ValueError`s that name the offending value and the rule.
"""

from __future__ import annotations

import math
from numbers import Integral, Real

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

_TRACER_ERRORS = (
    jax.errors.ConcretizationTypeError,
    jax.errors.TracerArrayConversionError,
    jax.errors.TracerBoolConversionError,
    jax.errors.TracerIntegerConversionError,
)


def locate(s, n: int):
    r"""`(i, t)` for the fractional index `s`: $i = \operatorname{clip}(\lfloor s\rfloor, 0, n-2)$, $t = \operatorname{clip}(s - i, 0, 1)$."""
    i = jnp.clip(jnp.floor(s), 0, n - 2).astype(jnp.int32)
    t = jnp.clip(s - i, 0.0, 1.0)
    return i, t


def lerp(table: Float[Array, "n"], i, t):
    r"""$(1 - t)\,v_i + t\,v_{i+1}$ for `(i, t)` from `locate`."""
    return (1.0 - t) * table[i] + t * table[i + 1]


@jax.jit
def interp_index(table: Float[Array, "n"], s) -> Float[Array, "..."]:
    r"""Linear interpolation of `table` at the fractional index `s` (any shape).

    $v(s) = (1 - t) v_i + t v_{i+1}$ with $i = \operatorname{clip}(\lfloor s\rfloor, 0, n-2)$,
    $t = \operatorname{clip}(s - i, 0, 1)$: end values held outside $[0, n-1]$.
    Differentiable in `s` (slope $v_{i+1} - v_i$ inside, 0 outside) and in `table`.
    Jitted (one compilation per shape when called eagerly; inlined under an outer `jit`).
    """
    i, t = locate(s, table.shape[-1])
    return lerp(table, i, t)


@jax.jit
def interp_uniform(table: Float[Array, "n"], x0: float, dx: float, x) -> Float[Array, "..."]:
    r"""Linear interpolation of `table` (sampled at $x_0 + i\,\Delta x$) at `x` (m).

    Same rule as `interp_index` with $s = (x - x_0)/\Delta x$; end values held outside.
    """
    return interp_index(table, (x - x0) / dx)


# --------------------------------------------------------------------------
# Concrete values and validation
# --------------------------------------------------------------------------


def concrete_float(v) -> float | None:
    """`float(v)` for a concrete scalar, `None` for a JAX tracer."""
    try:
        return float(v)
    except _TRACER_ERRORS:
        return None


def is_concrete(v) -> bool:
    """True when `v` can be read as a NumPy array (not a JAX tracer)."""
    try:
        np.asarray(v)
        return True
    except _TRACER_ERRORS:
        return False


def check_real(where: str, name: str, value, rule: str = "finite", unit: str = "m") -> float:
    """Return `float(value)` or raise a one-line `ValueError` naming value and rule.

    `rule` is one of `"finite"`, `"> 0"`, `">= 0"`.
    """
    if isinstance(value, bool) or not isinstance(value, (Real, np.ndarray, jax.Array)):
        raise ValueError(f"{where}: {name} must be a real number ({unit}), got {value!r}")
    try:
        v = float(value)
    except OverflowError:  # an integer beyond float range
        raise ValueError(f"{where}: {name} must be finite ({unit}), got an integer of "
                         f"{int(value).bit_length()} bits") from None
    except (TypeError, *_TRACER_ERRORS):
        raise ValueError(
            f"{where}: {name} must be a concrete real scalar ({unit}), got {value!r}"
        ) from None
    if not math.isfinite(v):
        raise ValueError(f"{where}: {name} must be finite ({unit}), got {v!r}")
    if rule == "> 0" and not v > 0.0:
        raise ValueError(f"{where}: {name} must be > 0 {unit}, got {v!r}")
    if rule == ">= 0" and not v >= 0.0:
        raise ValueError(f"{where}: {name} must be >= 0 {unit}, got {v!r}")
    return v


def check_count(where: str, name: str, value, minimum: int = 1) -> int:
    """Return `int(value)` for an integer `>= minimum`, else a one-line `ValueError`."""
    ok = isinstance(value, Integral) and not isinstance(value, bool)
    if not ok and isinstance(value, Real) and not isinstance(value, bool):
        ok = math.isfinite(float(value)) and float(value) == int(value)
    if not ok:
        raise ValueError(f"{where}: {name} must be an integer >= {minimum}, got {value!r}")
    if int(value) < minimum:
        raise ValueError(f"{where}: {name} must be an integer >= {minimum}, got {value!r}")
    return int(value)
