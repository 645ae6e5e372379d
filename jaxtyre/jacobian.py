r"""Autodiff Jacobians of a built test's peak features with respect to its parameters.

For a built test `b` and parameter names $\theta_j$, `jacobian(b, names)` is the matrix
$J_{ij} = \partial f_i / \partial \ln\theta_j$ (N per unit of $\ln\theta$: the change of
feature $f_i$ for a relative change of $\theta_j$), the features $f_i$ the exact peaks of
`jaxtyre.features.FEATURE_NAMES` (max and min of $F_x$ and $F_z$ over the whole test and
over the impact window). Forward mode (`jax.jacfwd`, default: one pass carries every
tangent; the rigid ring solves with diffrax's `ForwardMode`) or reverse mode
(`jax.jacrev`, with diffrax's checkpointed adjoint). Works for every model.
"""

from __future__ import annotations

import dataclasses
from typing import Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .features import FEATURE_NAMES, exact_features, windows
from .trace import sample_times


@dataclasses.dataclass(frozen=True)
class Jacobian:
    """`matrix[i, j]` = d `features[i]` / d ln `names[j]` (N); `values` the features (N)."""

    matrix: np.ndarray
    features: tuple[str, ...]
    names: tuple[str, ...]
    values: np.ndarray

    def __array__(self, dtype=None, copy=None):
        return np.asarray(self.matrix, dtype=dtype)

    @property
    def shape(self):
        return self.matrix.shape

    def as_dict(self) -> dict[str, dict[str, float]]:
        """`{feature: {name: dF/dln(theta)}}`."""
        return {f: {n: float(self.matrix[i, j]) for j, n in enumerate(self.names)}
                for i, f in enumerate(self.features)}


def feature_function(b, names: Sequence[str], mode: str = "reverse"):
    """`f(log_values) -> features` of the test `b` with `names` set to `exp(log_values)`."""
    ts = np.asarray(sample_times(b.scenario.duration, b.scenario.sample_rate))
    win = windows(ts, b.feature_road, b.x_start, b.speed)

    def f(logv):
        p = b.params.replace(**{n: jnp.exp(logv[j]) for j, n in enumerate(names)})
        tr = b(p, mode=mode)
        return exact_features(tr.t, tr.Fx, tr.Fz, win)[0]

    return f


def jacobian(b, names: Optional[Sequence[str]] = None, mode: str = "forward") -> Jacobian:
    """The feature Jacobian of `b` for `names` (default: the model's `default_free()`); see the module docstring."""
    if mode not in ("forward", "reverse"):
        raise ValueError(f"mode = {mode!r} must be forward or reverse")
    names = b.model.check_free(tuple(b.model.default_free() if names is None else names))
    logv = jnp.log(jnp.array([float(getattr(b.params, n)) for n in names]))
    f = feature_function(b, names, mode)
    jac = (jax.jacfwd if mode == "forward" else jax.jacrev)(f)
    J, v = jax.jit(lambda x: (jac(x), f(x)))(logv)
    return Jacobian(np.asarray(J), FEATURE_NAMES, tuple(names), np.asarray(v))
