"""A test scenario: tyre + model + rig + road + speed + load, validated and built once.

This is the layer between the command line and the physics: it turns names and
numbers into parameter objects, the effective road and a compiled simulator, and
raises `ValueError` (one line naming the value and the rule) on bad input.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from typing import Optional

import diffrax
import jax
import numpy as np

from . import road as roads
from .models.rigid_ring import MODELS, Couplings
from .paramfile import apply_overrides, load_params_file
from .params import PARAM_NAMES, QuarterCarParams, TyreParams
from .rigs import RIG_NAMES, make_rig
from .simulate import DEFAULT_SAMPLE_RATE, Solver, make_simulator
from .tyres import TYRE_NAMES, quarter_car, tyre

ROAD_NAMES = ("cleat", "step", "bump", "rumble")
#: road option -> the builder keyword it sets, per road
ROAD_OPTIONS = {
    "cleat": ("height", "length", "bevel"),
    "step": ("height",),
    "bump": ("height", "length"),
    "rumble": ("depth", "width", "period", "count"),
}
RIGID_RING_MODELS = tuple(MODELS)


@dataclasses.dataclass(frozen=True)
class Scenario:
    model: str = "rrt10"
    tyre: str = "frey_ps2"
    rig: str = "fixed-axle"
    road: str = "cleat"
    speed_kmh: float = 10.0
    load: float = 5778.0
    duration: float = 0.5
    params_file: Optional[str] = None
    road_options: tuple = ()  # ((name, value), ...)
    t_obstacle: Optional[float] = None  # s, default duration / 2
    sample_rate: float = DEFAULT_SAMPLE_RATE
    dt: Optional[float] = None

    @property
    def speed(self) -> float:
        return self.speed_kmh / 3.6


def _positive(name, v, allow_zero=False):
    if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        rule = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"--{name} = {v!r} must be a finite number {rule}")
    return float(v)


def load_tyre(name_or_file: str, load: float, params_file: Optional[str] = None):
    """Tyre and quarter-car parameters from a built-in name or a TOML file, with overrides."""
    if name_or_file in TYRE_NAMES:
        p, qc = tyre(name_or_file, load), quarter_car(name_or_file, load)
    elif os.path.isfile(name_or_file):
        d = load_params_file(name_or_file)
        missing = [n for n in PARAM_NAMES if n not in d]
        if missing:
            raise ValueError(f"--tyre {name_or_file}: a tyre file needs every parameter; missing {', '.join(missing)}")
        p = TyreParams.from_dict(d)
        qc_names = [n for n in QuarterCarParams.__annotations__ if n in d]
        qc = QuarterCarParams(**{n: d[n] for n in qc_names}) if len(qc_names) == 4 else None
    else:
        raise ValueError(f"--tyre {name_or_file!r} is neither a built-in tyre ({', '.join(TYRE_NAMES)}) nor a file")
    if params_file is not None:
        p, qc = apply_overrides(p, qc, load_params_file(params_file))
    return p, qc


def build_road(scn: Scenario, p: TyreParams):
    """Profile, effective road, and the wheel's start position (m) and road height there."""
    opts = dict(scn.road_options)
    if scn.road in ROAD_NAMES:
        allowed = ROAD_OPTIONS[scn.road]
        for k in opts:
            if k not in allowed:
                raise ValueError(f"road option --{k} does not apply to --road {scn.road} (it takes {', '.join('--' + a for a in allowed)})")
        t_obs = scn.duration / 2 if scn.t_obstacle is None else scn.t_obstacle
        if not (0 <= t_obs <= scn.duration):
            raise ValueError(f"--t-obstacle = {t_obs!r} must lie within 0 .. --duration ({scn.duration:g} s)")
        reach = float(p.a_e) + float(p.l_s) + 0.05
        travel = scn.speed * max(t_obs, scn.duration - t_obs)
        profile = roads.build(scn.road, x_ref=0.0, margin=travel + reach, **opts)
        x_start = -scn.speed * t_obs
        z_start = 0.0
    else:
        if opts:
            raise ValueError(f"road options ({', '.join(opts)}) apply to built-in roads only, not to --road {scn.road}")
        if not os.path.isfile(scn.road):
            raise ValueError(f"--road {scn.road!r} is neither a built-in road ({', '.join(ROAD_NAMES)}) nor a CSV file")
        profile = roads.from_csv(scn.road)
        x = np.asarray(profile.x)
        x_start = float(x[0])
        z_start = float(np.asarray(profile.z)[0])
        if x_start + scn.speed * scn.duration > float(x[-1]):
            raise ValueError(
                f"--road {scn.road}: the profile ends at x = {float(x[-1]):g} m but the wheel travels to "
                f"{x_start + scn.speed * scn.duration:g} m in --duration {scn.duration:g} s")
    eff = roads.envelope(profile, p.a_e, p.b_e, p.c_e, p.l_s)
    return profile, eff, x_start, z_start


@dataclasses.dataclass
class Built:
    scenario: Scenario
    params: TyreParams
    qc: Optional[QuarterCarParams]
    cfg: Couplings
    rig: object
    profile: object
    road: object
    run: object  # jitted simulator (reverse-mode differentiable)
    run_fwd: object  # the same, differentiable in forward mode (jax.jvp / jax.jacfwd)


def build(scn: Scenario) -> Built:
    """Validate a scenario and build everything a simulation needs (not yet compiled)."""
    if scn.model not in MODELS:
        raise ValueError(f"--model {scn.model!r} is unknown here: choose one of {', '.join(MODELS)}")
    if scn.rig not in RIG_NAMES:
        raise ValueError(f"--rig {scn.rig!r} is unknown: choose one of {', '.join(RIG_NAMES)}")
    _positive("speed", scn.speed_kmh, allow_zero=True)
    _positive("load", scn.load)
    _positive("duration", scn.duration)
    _positive("sample-rate", scn.sample_rate)
    if scn.duration > 60:
        raise ValueError(f"--duration = {scn.duration:g} s must be <= 60 s")
    p, qc = load_tyre(scn.tyre, scn.load, scn.params_file)
    if scn.rig == "quarter-car" and qc is None:
        raise ValueError(f"--rig quarter-car needs quarter-car data that tyre {scn.tyre!r} lacks: give m_body, k_susp, c_susp, m_unsprung in --params")
    if scn.rig == "quarter-car" and qc.m_unsprung <= float(p.m_ring + p.m_tread):
        raise ValueError(f"m_unsprung = {qc.m_unsprung:g} kg must exceed the tyre's ring + tread mass ({float(p.m_ring + p.m_tread):g} kg)")
    cfg = MODELS[scn.model]
    profile, eff, x_start, z_start = build_road(scn, p)
    rig = make_rig(scn.rig, scn.speed, scn.load, x_start, z_start)
    solver = Solver() if scn.dt is None else Solver(dt=_positive("dt", scn.dt))
    run = jax.jit(make_simulator(rig, cfg, scn.duration, scn.sample_rate, solver))
    run_fwd = jax.jit(make_simulator(rig, cfg, scn.duration, scn.sample_rate, solver, adjoint=diffrax.ForwardMode()))
    return Built(scn, p, qc if scn.rig == "quarter-car" else None, cfg, rig, profile, eff, run, run_fwd)


def simulate(scn: Scenario):
    """Run one scenario. Returns `(trace_columns: dict[str, np.ndarray], summary: dict)`."""
    t0 = time.perf_counter()
    b = build(scn)
    t1 = time.perf_counter()
    compiled = b.run.lower(b.params, b.qc, b.road).compile()
    t2 = time.perf_counter()
    tr = jax.block_until_ready(compiled(b.params, b.qc, b.road))
    t3 = time.perf_counter()
    cols = trace_columns(tr, scn.rig)
    summary = {
        "model": scn.model, "tyre": scn.tyre, "rig": scn.rig, "road": scn.road,
        "road_options": dict(scn.road_options), "speed_kmh": scn.speed_kmh, "load_N": scn.load,
        "duration_s": scn.duration, "sample_rate_hz": scn.sample_rate,
        "removed_parameters": list(b.cfg.removed),
        "ok": bool(tr.ok), "features": trace_features(cols),
        "params": b.params.to_dict(), "quarter_car": b.qc.to_dict() if b.qc is not None else None,
        "solver": {"kind": "fixed", "method": "Tsit5", "dt_s": scn.dt or Solver().dt},
        "build_s": t1 - t0, "compile_s": t2 - t1, "run_s": t3 - t2,
    }
    return cols, summary, b


def trace_columns(tr, rig_name: str) -> dict:
    cols = {"t_s": tr.t, "x_m": tr.x, "Fx_N": tr.Fx, "Fz_N": tr.Fz, "Fz_road_N": tr.Fz_road}
    if rig_name == "quarter-car":
        cols.update(z_axle_m=tr.z_axle, az_axle_ms2=tr.az_axle, z_body_m=tr.z_body, az_body_ms2=tr.az_body)
    return {k: np.asarray(v) for k, v in cols.items()}


def trace_features(cols: dict) -> dict:
    """Headline numbers of a trace: static load, peaks and their times."""
    t, fx, fz = cols["t_s"], cols["Fx_N"], cols["Fz_N"]
    fz0 = float(fz[0])
    i_min, i_max, j_max = int(np.argmin(fx)), int(np.argmax(fx)), int(np.argmax(fz))
    return {
        "Fz_static_N": fz0, "Fz_max_N": float(fz[j_max]), "t_Fz_max_s": float(t[j_max]),
        "Fz_min_N": float(fz.min()), "Fz_rise_pct": 100.0 * (float(fz[j_max]) - fz0) / abs(fz0) if fz0 else None,
        "Fx_min_N": float(fx[i_min]), "t_Fx_min_s": float(t[i_min]),
        "Fx_max_N": float(fx[i_max]), "t_Fx_max_s": float(t[i_max]),
        "all_finite": bool(np.all(np.isfinite(fx)) and np.all(np.isfinite(fz))),
    }
