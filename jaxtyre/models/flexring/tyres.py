r"""The built-in tyres as flexible rings: inflation data and the static calibration.

`flexring_tyre(name)` builds the flexible ring of a built-in tyre from its rigid ring
parameters at the tyre's reference load (`tyres.REFERENCE_LOADS`; a tyre's structure does
not change with the load of a test) and two calibrated numbers, the sidewall asymmetry
$a$ and the belt bending stiffness $EI$. They are solved (`calibrate`, Newton's method with
a finite-difference Jacobian in $(a, \ln EI)$) so that at the reference load the static
solve gives

- the deflection load / $K_V$ of the rigid ring's vertical stiffness
  ($1/K_V = 1/k_z + 1/k_{vr} + 1/k_\mathrm{contact}$), and
- the contact length $2a$ of the rigid ring's pressure-area rule (load = pressure x area).

Two facts, two unknowns; the load-deflection curve away from the reference load and the
n = 2, 3 ring modes are then predictions (see the README for the measured trade-off: a
stiffer belt makes the curve more linear but the patch much shorter than pressure x area).
The results are stored in `flexring_calibrated.py` (written by
`python -m jaxtyre.models.flexring.tyres`, which prints the residuals), and
`tests/test_flexring.py` checks that the stored numbers still reproduce both facts.
The calibration uses the default discretisation (100 segments, 5 blocks); $a$ and $EI$ are
continuum properties, so other segment counts use the same values.

An MF-Swift property file (`name` a path ending in .tir, `io.tir`) is a tyre here too: its rigid
ring at its FNOMIN, its INFLPRES (else NOMPRES), the tread of tno_205_60r15 with its WIDTH
(`tyres.tno_tread`); a file with the built-in's facts takes the built-in's stored calibration,
another file is calibrated when first built (about half a minute on 2 cores; once per process).
"""

from __future__ import annotations

import functools
import json
import math
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from ...io.tir import is_tir, read_tir
from ..rigid_ring import tyres as rigid_tyres  # TNO, TREADS, REFERENCE_LOADS: made on first use
from ..rigid_ring.tir import tno_facts, tyre_from_tir
from ..rigid_ring.tyres import FREY, TYRE_NAMES, VAN, TreadFacts, tno_tread, tyre
from .calibrated import CALIBRATED
from .equations import ContactRoad
from .params import DEFAULT_BLOCKS, DEFAULT_SEGMENTS, FlexRingParams, from_tyre, vertical_stiffness
from .static import contact_length, static_solve


def inflation(name: str) -> tuple[float, TreadFacts]:
    """Inflation pressure (Pa) and tread (`tyres.TREADS`: width, height, Eq. 3's facts) of a built-in tyre.

    frey_ps2: 29 psi; tno_205_60r15: INFLPRES 220 kPa; van_225_70r15c: 2.5 bar. The tread is the
    one the rigid ring's contact stiffness takes (`tyres.contact_penalty`): frey's rolling tread
    width 0.183 m, the others' section width x Frey's tread/section ratio.
    """
    if name == "frey_ps2":
        return FREY.pressure, rigid_tyres.TREADS[name]
    if name == "tno_205_60r15":
        return 220000.0, rigid_tyres.TREADS[name]
    if name == "van_225_70r15c":
        return VAN.pressure, rigid_tyres.TREADS[name]
    if is_tir(name):
        return _tir_inflation(name)
    raise ValueError(f"flexring: tyre {name!r} has no inflation data; built-in tyres: {', '.join(TYRE_NAMES)}")


def _tir_inflation(path) -> tuple[float, TreadFacts]:
    t = read_tir(path)
    key = "INFLPRES" if t.has("OPERATING_CONDITIONS", "INFLPRES") else "NOMPRES"
    p = t.number("OPERATING_CONDITIONS", key)
    if not p > 0:
        raise t.error(t.entry("OPERATING_CONDITIONS", key).line, f"{key} = {p:g} Pa must be > 0")
    return p, tno_tread(tno_facts(path))


def _reference(name: str) -> tuple:
    """(rigid ring TyreParams, load) of tyre `name` at its reference load (a .tir: its FNOMIN)."""
    if is_tir(name):
        load = tno_facts(name).FNOMIN
        return tyre_from_tir(name, load), load
    return tyre(name, rigid_tyres.REFERENCE_LOADS[name]), rigid_tyres.REFERENCE_LOADS[name]


def flat_road(length: float = 4.0, dx: float = 5e-4) -> ContactRoad:
    n = int(round(length / dx)) + 1
    return ContactRoad(-length / 2, dx, jnp.zeros(n))


def _build(name, asym, ei, n_seg=DEFAULT_SEGMENTS, n_blocks=DEFAULT_BLOCKS) -> FlexRingParams:
    tp, _ = _reference(name)
    pressure, tread = inflation(name)
    return from_tyre(tp, pressure, tread, ei, asym, n_seg, n_blocks)


def static_facts(p: FlexRingParams, load: float) -> dict:
    """Deflection (m), secant stiffness (N/m) and contact length (m) of a static solve."""
    road = flat_road()
    q, info = static_solve(p, road, load)
    d = info["deflection_m"]
    return {"deflection_m": d, "stiffness_N_per_m": load / d, "contact_length_m": contact_length(p, road, q)}


def targets(name: str) -> dict:
    tp, load = _reference(name)
    return {"load_N": load, "deflection_m": load / vertical_stiffness(tp), "stiffness_N_per_m": vertical_stiffness(tp),
            "contact_length_m": 2 * float(tp.a_half)}


def calibrate(name: str, start=(0.3, 3.0), iters: int = 8, verbose: bool = False) -> dict:
    """Solve (a, EI) for tyre `name` (see the module docstring)."""
    t = targets(name)

    def resid(v):
        f = static_facts(_build(name, v[0], math.exp(v[1])), t["load_N"])
        return np.array([math.log(f["deflection_m"] / t["deflection_m"]),
                         math.log(f["contact_length_m"] / t["contact_length_m"])])

    v = np.array([start[0], math.log(start[1])])
    r = resid(v)
    for it in range(iters):
        if verbose:
            print(f"  {name} it {it}: a = {v[0]:.5f}, EI = {math.exp(v[1]):.5g} N m^2, residuals {r}", file=sys.stderr)
        if np.max(np.abs(r)) < 1e-5:
            break
        h = np.array([1e-3, 1e-2])
        J = np.stack([(resid(v + np.eye(2)[j] * h[j]) - r) / h[j] for j in range(2)], axis=1)
        step = np.linalg.solve(J, -r)
        step = step * min(1.0, 0.3 / max(abs(step[0]), 1e-12), 1.0 / max(abs(step[1]), 1e-12))
        v = v + step
        v[0] = min(max(v[0], 0.0), 0.95)
        r = resid(v)
    return {"kr_asym": float(v[0]), "ei": float(math.exp(v[1])), "residuals": [float(x) for x in r],
            "targets": t}


def flexring_tyre(name: str, n_seg: int = DEFAULT_SEGMENTS, n_blocks: int = DEFAULT_BLOCKS) -> FlexRingParams:
    """The flexible ring of built-in tyre `name` with the stored calibration."""
    if is_tir(name):
        f, infl = tno_facts(name), inflation(name)
        same = all(math.isclose(getattr(f, k), getattr(rigid_tyres.TNO, k), rel_tol=1e-12) for k in rigid_tyres.TNO.__dataclass_fields__) \
            and math.isclose(infl[0], inflation("tno_205_60r15")[0], rel_tol=1e-12)
        c = CALIBRATED["tno_205_60r15"] if same else _calibrated_tir(name, f, infl)
        return _build(name, c["kr_asym"], c["ei"], n_seg, n_blocks)
    if name not in CALIBRATED:
        raise ValueError(f"--model flexring: tyre {name!r} has no flexible ring calibration; "
                         f"calibrated tyres: {', '.join(CALIBRATED)}")
    c = CALIBRATED[name]
    return _build(name, c["kr_asym"], c["ei"], n_seg, n_blocks)


@functools.lru_cache(maxsize=8)
def _calibrated_tir(path, facts, inflation_) -> dict:
    """The calibration of a property file's flexible ring (cached by its facts and inflation)."""
    c = calibrate(path)
    if max(abs(r) for r in c["residuals"]) > 1e-3:
        raise ValueError(f"{path}: the flexible ring calibration did not reach the file's vertical stiffness and "
                         f"contact length (residuals {c['residuals']})")
    return c


def main() -> None:
    out = {}
    for name in TYRE_NAMES:
        out[name] = calibrate(name, verbose=True)
        print(name, json.dumps(out[name]), flush=True)
    text = ('"""Flexible ring calibration of the built-in tyres: generated by\n'
            '`python -m jaxtyre.models.flexring.tyres` (see `tyres.py`); do not edit."""\n\n'
            f"CALIBRATED = {json.dumps({k: {'kr_asym': v['kr_asym'], 'ei': v['ei']} for k, v in out.items()}, indent=4)}\n")
    Path(__file__).with_name("flexring_calibrated.py").write_text(text)


if __name__ == "__main__":
    main()
