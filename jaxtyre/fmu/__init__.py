"""An FMI 2.0 co-simulation FMU of the rigid ring (`jaxtyre.models.rigid_ring.cosim` behind pythonfmu).

```
python -m jaxtyre.fmu --out out/fmu          # or: make fmu  ->  out/fmu/JaxtyreTyre.fmu
```

The slave, its variables and its input timing: `jaxtyre/fmu/jaxtyre_tyre.py`. The FMU carries
the slave's Python source, not jaxtyre: it runs in a host process with Python 3.11 and jaxtyre
(and its pinned dependencies) importable; pythonfmu's binary uses the interpreter of a Python
host (fmpy) or starts one. Building needs pythonfmu (the `fmu` extra), running it fmpy or any
FMI 2.0 importer.
"""

from __future__ import annotations

from pathlib import Path

SLAVE = Path(__file__).with_name("jaxtyre_tyre.py")
MODEL_IDENTIFIER = "JaxtyreTyre"


def build(dest="out/fmu") -> Path:
    """Build `JaxtyreTyre.fmu` into the folder `dest` (created if missing); returns its path."""
    try:
        from pythonfmu.builder import FmuBuilder
    except ImportError as e:  # an optional extra
        raise RuntimeError("building the FMU needs pythonfmu: pip install 'jaxtyre[fmu]' "
                           "(it is pinned in requirements.lock)") from e
    return Path(FmuBuilder.build_FMU(SLAVE, dest=dest))
