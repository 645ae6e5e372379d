"""The rigid ring's tyre from a built-in name, an MF-Swift .tir file or a TOML file, with overrides."""

from __future__ import annotations

import os
from typing import Optional

import jax

from ...io.tir import is_tir
from .paramfile import RATIO_NAMES, apply_overrides, load_params_file
from .params import PARAM_NAMES, QuarterCarParams, TyreParams
from .ratios import apply_ratios, ratios_of
from .tir import tyre_from_tir
from .tyres import TYRE_NAMES, quarter_car, tyre


def load_tyre(name_or_file: str, load: float, params_file: Optional[str] = None, rig: Optional[str] = None):
    """Tyre and quarter-car parameters from a built-in name, an MF-Swift property file (.tir,
    `io.tir.tyre_from_tir`: the derivation of tno_205_60r15) or a TOML file, with overrides.

    A built-in quarter car that cannot carry `load` (body mass <= 0) is an error only when
    `rig` is "quarter-car"; otherwise `qc` is then None. A tyre without quarter-car data gets
    one from the overrides when they give all of m_body, k_susp, c_susp, m_unsprung.
    """
    ratios = {}  # the [geometry] of the files, if any
    if name_or_file in TYRE_NAMES:
        p = tyre(name_or_file, load)
        try:
            qc = quarter_car(name_or_file, load)
        except ValueError:
            if rig == "quarter-car":
                raise
            qc = None  # a fixed axle has no use for it: a light load is no error there
    elif is_tir(name_or_file) and os.path.isfile(name_or_file):  # an MF-Swift property file
        p = tyre_from_tir(name_or_file, load)
        qc = None
    elif os.path.isfile(name_or_file):
        d = load_params_file(name_or_file)
        missing = [n for n in PARAM_NAMES if n not in d]
        if missing:
            raise ValueError(f"tyre = {name_or_file!r}: a tyre file needs every parameter; missing {', '.join(missing)}")
        p = TyreParams.from_dict(d)
        ratios = {n: v for n, v in d.items() if n in RATIO_NAMES}
        qc_names = [n for n in QuarterCarParams.__annotations__ if n in d]
        qc = QuarterCarParams(**{n: d[n] for n in qc_names}) if len(qc_names) == 4 else None
    else:
        raise ValueError(f"tyre = {name_or_file!r} is neither a built-in tyre ({', '.join(TYRE_NAMES)}) nor a file")
    if params_file is not None:
        overrides = load_params_file(params_file)
        qc_names = tuple(QuarterCarParams.__annotations__)
        if qc is None and all(n in overrides for n in qc_names):
            qc = QuarterCarParams(**{n: overrides[n] for n in qc_names})
        p, qc = apply_overrides(p, qc, overrides)
        ratios.update({n: v for n, v in overrides.items() if n in RATIO_NAMES})
    if ratios:  # the [geometry] of a file: the cams and contact half length at this load

        full = ratios_of(p, float(load), name_or_file if name_or_file in TYRE_NAMES or is_tir(name_or_file) else None)
        full.update(ratios)
        p = jax.tree_util.tree_map(float, apply_ratios(p, float(load), full))
    return p, qc
