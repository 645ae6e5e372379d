"""The rigid ring from an MF-Swift property file: its facts derived as the built-in tno_205_60r15's, and the fitted values written back."""

from __future__ import annotations

import math
import os
from typing import Optional

from ...io.tir import _error, read_tir, rigid_ring_facts
from .params import TIR_KEYS
from .tyres import TnoFacts, _check_load, _labelled_inplane, series, tyre_from_facts


def tno_facts(path):
    """`tyres.TnoFacts` of the property file at `path`."""
    return TnoFacts(**rigid_ring_facts(read_tir(path)))


def tyre_from_tir(path, load: float):
    """`TyreParams` of the property file at `path` at the static load `load` (N), derived as the
    built-in `tno_205_60r15` (`tyres.tyre_from_facts`)."""
    load = _check_load(load)
    facts = tno_facts(path)
    label = os.fspath(path)
    try:
        return tyre_from_facts(facts, load, label)
    except ValueError as e:  # facts well formed one by one that no tyre has together
        rule = str(e).removeprefix(f"tyre {label!r} ")
        raise _error(path, None, f"the rigid ring derivation from the file's facts fails {rule}") from None
    except ArithmeticError as e:  # an overflow in the derivation of an absurd (but well-formed) file
        raise _error(path, None, f"the rigid ring derivation from the file's facts fails at load = "
                                 f"{load:g} N: {e}") from None


#: The file's keys `fitted_tir_values` writes (the geometry ratios' when they were fitted).
FITTED_KEYS = (("VERTICAL", "VERTICAL_STIFFNESS"), ("VERTICAL", "VERTICAL_DAMPING"),
               ("STRUCTURAL", "LONGITUDINAL_STIFFNESS"), ("STRUCTURAL", "FREQ_LONG"),
               ("STRUCTURAL", "FREQ_WINDUP"), ("STRUCTURAL", "DAMP_LONG"), ("STRUCTURAL", "DAMP_WINDUP"),
               ("STRUCTURAL", "DAMP_RESIDUAL"))


_STIFF = ("k_z", "k_vr", "k_x", "k_theta", "k_cr")


_DAMP = ("c_x", "c_z", "c_theta", "c_vr", "c_cr")


_SOLVED = ("VERTICAL_STIFFNESS", "LONGITUDINAL_STIFFNESS", "FREQ_LONG", "FREQ_WINDUP")


def _derive(facts, load):
    return tyre_from_facts(facts, load, "fitted")


def fitted_facts(facts, p, geometry: Optional[dict] = None):
    """(facts', report): the MF-Swift quantities whose derivation (`tyres.tyre_from_facts`) gives
    the fitted couplings of `p` (TyreParams), and the round trip's relative error per parameter.

    The derivation maps 4 stiffness facts (VERTICAL_STIFFNESS, LONGITUDINAL_STIFFNESS, FREQ_LONG,
    FREQ_WINDUP) onto the 5 stiffnesses and 3 damping facts (DAMP_LONG, DAMP_WINDUP,
    DAMP_RESIDUAL) onto the 5 dampers: FREQ_LONG serves the vertical and the fore-aft belt mode,
    DAMP_LONG both sidewall dampers, DAMP_RESIDUAL both residual ones. A fitted set inside that
    image (the derivation of some file) is recovered exactly (Gauss-Newton on the logs of the 4
    facts, to 1e-12); a set outside it gets the least-squares fit in log stiffness (and the
    geometric means of the damping ratios / time constants), and the report says how far off
    the read-back is. `geometry` (the six fitted ratios) replaces the [CONTACT_PATCH] facts
    first (they change the contact length, hence the belt split and the contact stiffness at
    FNOMIN). VERTICAL_DAMPING (unused by the derivation) is scaled by the change of the vertical
    pair's low-frequency series damping, k_z c_z in series with k_vr c_vr,
    c = k_s^2 (c_z / k_z^2 + c_vr / k_vr^2), from the file's own derivation to the fit (the
    file's number keeps its meaning; an unchanged fit leaves it as it is).
    """
    import dataclasses

    import numpy as np


    load = facts.FNOMIN
    if geometry:
        facts = dataclasses.replace(facts, **{TIR_KEYS[n]: float(v) for n, v in geometry.items()})
    target = np.log([float(getattr(p, n)) for n in _STIFF])

    def with_u(u):
        return dataclasses.replace(facts, **dict(zip(_SOLVED, map(float, np.exp(u)))))

    def resid(u):
        q = _derive(with_u(u), load)
        return np.log([float(getattr(q, n)) for n in _STIFF]) - target

    # start: the static series stiffnesses and the in-plane frequencies of the fitted set itself

    q0 = _derive(facts, load)
    vs = series(float(p.k_z), float(p.k_vr), float(q0.k_contact))
    ls = 1.0 / (1 / float(p.k_x) + float(q0.r_eff) ** 2 / float(p.k_theta) + 1 / float(p.k_cr)
                + 3 / float(q0.k_contact))
    fl, fw = _labelled_inplane(float(p.k_x), float(p.k_theta), float(p.k_cr), float(q0.m_ring),
                               float(q0.i_ring), float(q0.m_tread), float(q0.r_eff))
    u = np.log([vs, ls, fl, fw])
    r = resid(u)
    h = 1e-6
    for _ in range(30):
        if np.max(np.abs(r)) < 1e-12:
            break
        jac = np.column_stack([(resid(u + h * e) - resid(u - h * e)) / (2 * h) for e in np.eye(4)])
        step = np.linalg.lstsq(jac, r, rcond=None)[0]
        step = step / max(1.0, float(np.max(np.abs(step))) / 0.5)
        u_new = u - step
        try:
            r_new = resid(u_new)
        except ValueError:
            break
        if np.sum(r_new**2) >= np.sum(r**2) * (1 - 1e-12):
            break
        u, r = u_new, r_new
    f2 = with_u(u)
    q = _derive(f2, load)
    mb, ib = f2.BELT_MASS, f2.BELT_IYY
    z_long = math.sqrt(float(p.c_x) / (2 * math.sqrt(q.k_x * mb)) * float(p.c_z) / (2 * math.sqrt(q.k_z * mb)))
    z_wind = float(p.c_theta) / (2 * math.sqrt(q.k_theta * ib))
    tau = math.sqrt(float(p.c_vr) / q.k_vr * float(p.c_cr) / q.k_cr)
    def c_vert(x):
        k_z, k_vr = float(x.k_z), float(x.k_vr)
        return series(k_z, k_vr) ** 2 * (float(x.c_z) / k_z**2 + float(x.c_vr) / k_vr**2)

    f2 = dataclasses.replace(f2, DAMP_LONG=z_long, DAMP_WINDUP=z_wind, DAMP_RESIDUAL=tau,
                             VERTICAL_DAMPING=facts.VERTICAL_DAMPING * c_vert(p) / c_vert(q0))
    q = _derive(f2, load)
    errors = {n: abs(float(getattr(q, n)) / float(getattr(p, n)) - 1.0) for n in _STIFF + _DAMP}
    return f2, {"max_rel_error": max(errors.values()), "rel_error": errors}


def fitted_tir(path, p, geometry: Optional[dict] = None) -> tuple[bytes, dict]:
    """(data, report): the property file at `path` with the fitted quantities of `p` (and the
    fitted `geometry` ratios, if any) written into its own keys, every other byte as read
    (in the file's own encoding); `report` from `fitted_facts`."""
    tir = read_tir(path)
    facts = tno_facts(path)
    f2, report = fitted_facts(facts, p, geometry)
    values = {(s, k): getattr(f2, k) for s, k in FITTED_KEYS}
    for n, v in (geometry or {}).items():
        values[("CONTACT_PATCH", TIR_KEYS[n])] = float(v)
    return tir.replaced(values).encode(tir.encoding), report
