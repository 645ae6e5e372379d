"""jaxtyre: a differentiable in-plane tyre simulator in JAX.

Float64 is switched on at import: stiffnesses span 1 to 1e8 and the
identification loss compares forces of order 1e3 N to within 1e-3 N.
"""

import os as _os

# Equinox's runtime checks raise through a host callback, and JAX refuses to put a
# program with host callbacks in the persistent compilation cache; as NaN they cost
# nothing and every failure shows up as a non-finite (hence rejected) trace anyway.
_os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax as _jax  # noqa: E402

# JAXTYRE_FLOAT32=1 leaves JAX in float32: only for measuring what float32 would buy
# (`benchmarks/run.py` reports its speed and peak error); never the default.
_jax.config.update("jax_enable_x64", _os.environ.get("JAXTYRE_FLOAT32", "0") != "1")

from .params import TyreParams, QuarterCarParams, PARAM_NAMES, QUARTER_CAR_NAMES  # noqa: E402

__all__ = ["TyreParams", "QuarterCarParams", "PARAM_NAMES", "QUARTER_CAR_NAMES"]
