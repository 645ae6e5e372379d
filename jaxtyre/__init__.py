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
no XLA flag, reads no file, and imports the rest of jaxtyre on first use of a name.
`jaxtyre.cpu.configure()` makes the settings the command line uses (Equinox's checks as NaN,
so the persistent compilation cache can hold the programs; 512-bit vectors on AVX-512 CPUs):
call it first in a script or notebook that runs many fits.
"""

import importlib as _importlib
import os as _os

import jax as _jax

_jax.config.update("jax_enable_x64", _os.environ.get("JAXTYRE_FLOAT32", "0") != "1")

#: name -> the module that defines it (imported on first use: `import jaxtyre` stays light)
_EXPORTS = {
    "AbstractTyreModel": ".model", "Built": ".model", "modes": ".model",
    "MODEL_NAMES": ".models", "build": ".models", "get_model": ".models", "register": ".models",
    "Scenario": ".scenario", "Trace": ".trace",
    "Jacobian": ".jacobian", "jacobian": ".jacobian",
    "Measurement": ".measurement", "read_measurement": ".measurement",
    "FitResult": ".fit", "fit": ".fit",
    "TyreParams": ".models.rigid_ring.params", "QuarterCarParams": ".models.rigid_ring.params",
    "PARAM_NAMES": ".models.rigid_ring.params", "QUARTER_CAR_NAMES": ".models.rigid_ring.params",
    "TYRE_NAMES": ".models.rigid_ring.tyres", "tyre": ".models.rigid_ring.tyres",
}
#: submodules reachable as attributes (`jt.cosim.step`, `jt.cpu.configure`)
_MODULES = {"cosim": ".models.rigid_ring.cosim", "cpu": ".cpu"}

__all__ = sorted(list(_EXPORTS) + ["cosim"])


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(_importlib.import_module(_EXPORTS[name], __name__), name)
    elif name in _MODULES:
        value = _importlib.import_module(_MODULES[name], __name__)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
