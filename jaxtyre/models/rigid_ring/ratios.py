r"""The enveloping geometry in MF-Swift's dimensionless form, so one fitted set serves every load.

The rigid ring's cams and contact half length are lengths that change with the load. A fit
(and a `fitted.toml`) carries them as six load-free numbers instead, the form of a .tir's
`[CONTACT_PATCH]` section:

| name | .tir key | meaning | gives |
|---|---|---|---|
| `ellips_length` | ELLIPS_LENGTH | cam half length over the unloaded radius | $a_e = \ell\,R_0$ |
| `ellips_height` | ELLIPS_HEIGHT | cam half height over the unloaded radius | $b_e = h\,R_0$ |
| `ellips_order` | ELLIPS_ORDER | the superellipse's exponent | $c_e$ |
| `ellips_shift` | ELLIPS_SHIFT | cam spacing over the contact half length | $l_s = s\,a$ |
| `q_ra1`, `q_ra2` | Q_RA1, Q_RA2 | contact length against deflection | $a = R_0 (q_{ra2}\,\rho/R_0 + q_{ra1}\sqrt{\rho/R_0})$ |

$\rho$ is the model's own static deflection at the test's load (`rigid_ring.static_deflection`:
the sidewall, residual and contact springs in series, with the parameters of the call, so
a softer fitted tyre has a longer patch). $l_s$ is capped at the unloaded radius
(`L_S_MAX_OVER_R0`).

**Defaults** of a tyre (`ratios_of`): the first four from its cams ($a_e/R_0$, ..., $l_s/a$);
the TNO tyre's $q_{ra}$ are its .tir's (with the model's $\rho$, which includes the contact
compliance, its half length is 1-2 % longer than tyres.py's, which uses $F_z/C_z$); the other
two tyres take their half length from the inflation pressure ($a = F_z / (2 p w)$, linear in
the load), which is $q_{ra1} = 0$, $q_{ra2} = a/\rho$ at the reference load. $q_{ra2}$ and
`ellips_shift` then enter only as their product (the spacing $l_s = s\,q_{ra2}\,\rho$): fit
one of them, not both. A $q_{ra} = 0$ is searched linearly from 0 (`default_bounds`).

The tread mass split (`m_tread`, from the contact length at build time) is not recomputed:
it stays that of the tyre at the test's load.
"""

from __future__ import annotations

import jax.numpy as jnp

from . import tyres  # TNO: read on first use
from .equations import static_deflection
from .paramfile import load_params_file
from .params import L_S_MAX_OVER_R0, MAX_CAM_LENGTH, RATIO_NAMES, TIR_KEYS, check_ratio, check_ratio_bounds  # noqa: F401
from .tir import tno_facts

#: The dimensionless geometry names, in the order of a .tir's [CONTACT_PATCH] (typed once, in
#: `paramfile`, which reads them without importing a model).


def contact_half_length(p, load, q_ra1, q_ra2):
    r"""$a = R_0 (q_{ra2}\,\rho/R_0 + q_{ra1}\sqrt{\rho/R_0})$ (m), $\rho$ = `static_deflection(p, load)`."""
    rho = static_deflection(p, load)
    x = rho / p.r_free
    return p.r_free * (q_ra2 * x + q_ra1 * jnp.sqrt(jnp.maximum(x, 0.0)))


def ratios_of(p, load: float, tyre_name: str | None = None) -> dict[str, float]:
    """The dimensionless geometry of tyre `p` at `load` (N): see the module docstring."""
    r0 = float(p.r_free)
    a = float(p.a_half)
    if tyre_name == "tno_205_60r15":
        q1, q2 = float(tyres.TNO.Q_RA1), float(tyres.TNO.Q_RA2)
    elif tyre_name is not None and tyre_name.lower().endswith(".tir"):  # a property file: its own law

        f = tno_facts(tyre_name)
        q1, q2 = float(f.Q_RA1), float(f.Q_RA2)
    else:
        rho = float(static_deflection(p, float(load)))
        q1, q2 = 0.0, a / rho
    return {"ellips_length": float(p.a_e) / r0, "ellips_height": float(p.b_e) / r0, "ellips_order": float(p.c_e),
            "ellips_shift": float(p.l_s) / a, "q_ra1": q1, "q_ra2": q2}


def apply_ratios(p, load, ratios: dict):
    """`p` with its cams and contact half length from `ratios` (all six names) at `load` (N).

    Traceable: the ratios, the parameters and the load may be JAX values."""
    r0 = p.r_free
    a = contact_half_length(p, load, ratios["q_ra1"], ratios["q_ra2"])
    l_s = jnp.minimum(ratios["ellips_shift"] * a, L_S_MAX_OVER_R0 * r0)
    return p.replace(a_e=ratios["ellips_length"] * r0, b_e=ratios["ellips_height"] * r0,
                     c_e=ratios["ellips_order"], l_s=l_s, a_half=a)


#: Upper bound of a contact-length coefficient searched from 0: the circle's chord alone is
#: $a = \sqrt{2 R_0 \rho}$, $q_{ra1} = \sqrt 2$.
Q_RA_MAX_FROM_ZERO = 2.0


def default_bounds(name: str, value: float) -> tuple[float, float]:
    """Search bounds around `value`: the cam length 0.5 .. 1.5 times (at most `MAX_CAM_LENGTH`),
    the height within a factor 2, the order 1.1 .. 3 (MF-Swift's TNO tyre: 1.53), the shift and
    the q_ra within a factor 3; a q_ra
    of 0 (the term absent) in 0 .. `Q_RA_MAX_FROM_ZERO`, searched linearly
    (`identify.LINEAR_FROM_ZERO`)."""
    v = float(value)
    if name == "ellips_length":
        return 0.5 * v, min(1.5 * v, MAX_CAM_LENGTH)
    if name == "ellips_height":
        return 0.5 * v, 2.0 * v
    if name == "ellips_order":
        return min(1.1, v), max(3.0, v)
    if name in ("q_ra1", "q_ra2") and v == 0:  # a term the tyre's law lacks: a linear coordinate from 0
        return 0.0, Q_RA_MAX_FROM_ZERO
    if name in ("ellips_shift", "q_ra1", "q_ra2"):
        return v / 3.0, 3.0 * v
    raise ValueError(f"{name!r} is not a geometry ratio ({', '.join(RATIO_NAMES)})")


def file_ratios(scn) -> dict:
    """The `[geometry]` ratios the scenario's tyre file and parameter file give (the latter wins)."""
    import os


    out = {}
    for path in (scn.tyre, scn.params_file):
        if path is not None and os.path.isfile(path) and not path.lower().endswith(".tir"):
            out.update({n: v for n, v in load_params_file(path).items() if n in RATIO_NAMES})
    return out


def tyre_ratios(scn, p) -> dict[str, float]:
    """The six ratios of the scenario's tyre `p` at `scn.load`: the files' `[geometry]` where they
    give them, else `ratios_of` (the tyre's own)."""
    out = ratios_of(p, float(scn.load), scn.tyre)
    out.update(file_ratios(scn))
    return out
