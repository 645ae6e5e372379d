"""jaxtyre: a differentiable in-plane tyre simulator in JAX.

```python
import jax, jax.numpy as jnp, jaxtyre as jt
b = jt.build(jt.Scenario(model="rrt10", tyre="frey_ps2", rig="fixed-axle", road="cleat",
                         speed_kmh=10, load=5778, duration=0.5))
tr = b()                                    # jt.Trace (SI), tr.ok
peaks = jax.vmap(lambda v: b(speed_kmh=v).Fz.max())(jnp.array([10.0, 20.0, 40.0]))
J = jt.jacobian(b, ["k_z", "k_vr"])         # d peak feature / d ln(param)
res = jt.fit(b, [jt.Measurement(t, Fx, Fz)], free=["k_z", "k_vr"], population=16, generations=5)
jt.modes(b)
```

Importing does three things, all for JAX's settings: float64 is switched on (stiffnesses
span 1 to 1e8 and the identification loss compares forces of order 1e3 N to within 1e-3 N),
Equinox's runtime errors become NaN (`EQX_ON_ERROR=nan`, unless set), and on an AVX-512 CPU
XLA is asked for 512-bit vectors (`jaxtyre.cpu.prefer_wide_vectors`: a population runs
1.2-1.4x faster, with bitwise the same forces; unless `XLA_FLAGS` sets a width already).
"""

import os as _os

# Equinox's runtime checks raise through a host callback, and JAX refuses to put a
# program with host callbacks in the persistent compilation cache; as NaN they cost
# nothing and every failure shows up as a non-finite (hence rejected) trace anyway.
_os.environ.setdefault("EQX_ON_ERROR", "nan")

from .cpu import prefer_wide_vectors as _prefer_wide_vectors  # noqa: E402

_prefer_wide_vectors()  # before JAX's CPU backend starts (see jaxtyre.cpu)

import jax as _jax  # noqa: E402

# JAXTYRE_FLOAT32=1 leaves JAX in float32: only for measuring what float32 would buy
# (`benchmarks/run.py` reports its speed and peak error); never the default.
_jax.config.update("jax_enable_x64", _os.environ.get("JAXTYRE_FLOAT32", "0") != "1")

from .models.rigid_ring.params import TyreParams, QuarterCarParams, PARAM_NAMES, QUARTER_CAR_NAMES  # noqa: E402
from .scenario import Scenario  # noqa: E402
from .trace import Trace  # noqa: E402
from .model import AbstractTyreModel, Built, modes
from .models import MODEL_NAMES, build, get_model  # noqa: E402
from .jacobian import Jacobian, jacobian  # noqa: E402
from .measurement import Measurement, read_measurement  # noqa: E402
from .fit import FitResult, fit  # noqa: E402
from .models.rigid_ring.tyres import TYRE_NAMES, tyre  # noqa: E402
from .models.rigid_ring import cosim  # noqa: E402  (the co-simulation step interface: jt.cosim.init / step)

__all__ = [
    "AbstractTyreModel", "Built", "FitResult", "Jacobian", "MODEL_NAMES", "Measurement", "PARAM_NAMES",
    "QUARTER_CAR_NAMES", "QuarterCarParams", "Scenario", "TYRE_NAMES", "Trace", "TyreParams", "build",
    "cosim", "fit", "get_model", "jacobian", "modes", "read_measurement", "tyre",
]
