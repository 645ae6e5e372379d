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

Importing switches JAX to float64 and does nothing else: stiffnesses span 1 to 1e8 and the
identification loss compares forces of order 1e3 N to within 1e-3 N (`JAXTYRE_FLOAT32=1` leaves
JAX in float32, only to measure what float32 would buy). It sets no environment variable and
no XLA flag and reads no file. `jaxtyre.cpu.configure()` makes the settings the command line
uses (Equinox's checks as NaN, so the persistent compilation cache can hold the programs;
512-bit vectors on AVX-512 CPUs, if JAX's backend has not started yet): call it first in a
script or notebook that runs many fits.
"""

import os as _os

import jax as _jax

_jax.config.update("jax_enable_x64", _os.environ.get("JAXTYRE_FLOAT32", "0") != "1")

from . import cpu  # noqa: E402  (jt.cpu.configure())
from .fit import FitResult, fit  # noqa: E402
from .jacobian import Jacobian, jacobian  # noqa: E402
from .measurement import Measurement, read_measurement  # noqa: E402
from .model import AbstractTyreModel, Built, modes  # noqa: E402
from .models import MODEL_NAMES, build, get_model, register  # noqa: E402
from .models.rigid_ring import cosim  # noqa: E402  (the co-simulation step interface: jt.cosim.init / step)
from .models.rigid_ring.params import PARAM_NAMES, QUARTER_CAR_NAMES, QuarterCarParams, TyreParams  # noqa: E402
from .models.rigid_ring.tyres import TYRE_NAMES, tyre  # noqa: E402
from .scenario import Scenario  # noqa: E402
from .trace import Trace  # noqa: E402

__all__ = [
    "AbstractTyreModel", "Built", "FitResult", "Jacobian", "MODEL_NAMES", "Measurement", "PARAM_NAMES",
    "QUARTER_CAR_NAMES", "QuarterCarParams", "Scenario", "TYRE_NAMES", "Trace", "TyreParams", "build",
    "cosim", "cpu", "fit", "get_model", "jacobian", "modes", "read_measurement", "register", "tyre",
]
