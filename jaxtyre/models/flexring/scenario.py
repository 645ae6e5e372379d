"""A test scenario run with the flexible ring (`--model flexring`): build, check, simulate.

The flexible ring takes the same `Scenario` as the rigid ring models (tyre, rig, road,
speed, load, duration, sampling) plus its discretisation (`segments`, `blocks`). Its
blocks touch the actual road profile averaged over one block's footprint (a block is
that long; it also keeps the potential's gradient bounded at sharp edges), never the
enveloping filter's effective road.
"""

from __future__ import annotations

import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from ...constants import G
from ...io.tir import is_tir
from ...scenario import MAX_STEPS, Scenario, _positive, check_common, check_samples
from ...trace import sample_times, trace_columns, trace_features
from ..rigid_ring.load import load_tyre
from ..rigid_ring.roads import build_road
from ..rigid_ring.tyres import TYRE_NAMES
from .equations import ContactRoad, DrumContactRoad
from .integrator import SCHEME_KINDS, RigSpec, make_flex_simulator, rolling_start_jit, stable_step, to_trace
from .params import block_pitch
from .static import contact_length, static_and_step
from .tyres import flexring_tyre


def contact_road(profile, footprint: float, drum_radius: float | None = None) -> ContactRoad:
    """The profile averaged over `footprint` (m) with a centred box filter, on its own grid; on a
    drum of `drum_radius` (m; None or inf: flat) the blocks see its sag too (`ContactRoad`)."""
    z = np.asarray(profile.z, dtype=float)
    k = max(1, int(round(footprint / profile.dx)))
    if k > 1:
        pad = np.concatenate([np.full(k, z[0]), z, np.full(k, z[-1])])
        c = np.concatenate([[0.0], np.cumsum(pad)])
        lo = np.arange(z.size) + k - k // 2
        z = (c[lo + k] - c[lo]) / k
    if drum_radius is None or math.isinf(drum_radius):
        return ContactRoad(float(profile.x0), float(profile.dx), jnp.asarray(z))
    return DrumContactRoad(float(profile.x0), float(profile.dx), jnp.asarray(z), 1.0 / float(drum_radius))


def quarter_car_spec(p, qc, speed: float) -> tuple[RigSpec, float]:
    """`(RigSpec, static load N)` of the quarter car `qc` (`QuarterCarParams`: m_body, k_susp, c_susp,
    m_unsprung) on the flexible ring `p` at `speed` (m/s): the rim carries the unsprung mass less the
    belt (the belt's weight is on its own nodes), the static load is the rim's and the body's weight."""
    m_rim = float(qc.m_unsprung) - p.belt_mass
    if m_rim <= 0:
        raise ValueError(f"m_unsprung = {float(qc.m_unsprung):g} kg must exceed the belt mass ({p.belt_mass:g} kg)")
    spec = RigSpec(True, speed, m_rim, float(qc.m_body), float(qc.k_susp), float(qc.c_susp))
    return spec, (m_rim + float(qc.m_body)) * G


def build_flex(scn: Scenario):
    """Validate and build a flexible ring scenario: returns a dict of everything `run` needs."""
    check_common(scn, ("segments", "blocks"))
    if scn.tyre not in TYRE_NAMES and not is_tir(scn.tyre):
        raise ValueError(f"model = 'flexring' needs a built-in tyre ({', '.join(TYRE_NAMES)}) or an MF-Swift "
                         f"property file (.tir), not tyre = {scn.tyre!r}")
    if scn.params_file is not None:
        raise ValueError("params_file: only the rigid ring models take a parameter file; model flexring is built from the tyre's data")
    tp, qc = load_tyre(scn.tyre, scn.load, None, rig=scn.rig)
    p = flexring_tyre(scn.tyre, scn.segments, scn.blocks)
    check_samples(scn)
    profile, _, x_start, z_start = build_road(scn, tp)
    road = contact_road(profile, block_pitch(p), scn.drum_radius if scn.rig == "drum" else None)
    V = scn.speed
    spin = V / p.r_belt
    if scn.rig == "quarter-car":
        if qc is None:
            raise ValueError(f"rig = 'quarter-car' needs quarter-car data that tyre {scn.tyre!r} lacks")
        rig, static_load = quarter_car_spec(p, qc, V)
    else:
        rig = RigSpec(False, V, p.m_rim, 1.0, 0.0, 0.0)
        static_load = scn.load
    q0, info, limit, omega = static_and_step(p, road, static_load, x_start, spin, z_start)
    auto = stable_step(limit, scn.sample_rate)
    if scn.dt is None:
        dt = auto
    else:
        dt = _positive("dt", scn.dt)
        if dt > limit:
            raise ValueError(f"dt = {dt:g} s is more than the flexible ring's integrator survives: the "
                             f"linearised tyre's stability limit is {limit:.3g} s (fastest explicitly integrated mode {omega:.4g} rad/s); "
                             f"use --dt <= {auto:.3g} s")
    if scn.duration / dt > MAX_STEPS:
        raise ValueError(f"dt = {dt:g} s over duration {scn.duration:g} s is {scn.duration / dt:.3g} steps; "
                         f"at most {MAX_STEPS} are allowed")
    qd0 = rolling_start_jit(p, q0, jnp.float64(V), jnp.float64(spin))
    sim = make_flex_simulator(p, rig, scn.duration, scn.sample_rate, dt, return_states=True)
    return {"scenario": scn, "params": p, "tyre_params": tp, "rig": rig, "profile": profile, "road": road,
            "q0": q0, "qd0": qd0, "static": info, "omega_max": omega, "dt_limit": limit, "sim": sim, "run": jax.jit(sim),
            "contact_length_m": contact_length(p, road, q0), "static_load_N": static_load}


def simulate_flex(scn: Scenario):
    """Run one flexible ring scenario: `(trace_columns, summary, built)`; `built["states"]` holds q at each sample."""
    t0 = time.perf_counter()
    b = build_flex(scn)
    t1 = time.perf_counter()
    args = (b["params"], b["road"], b["q0"], b["qd0"])
    compiled = b["run"].lower(*args).compile()
    t2 = time.perf_counter()
    outs, states = jax.block_until_ready(compiled(*args))
    t3 = time.perf_counter()
    ts = np.asarray(sample_times(scn.duration, scn.sample_rate))
    tr = to_trace(outs, ts, b["q0"])
    cols = trace_columns(tr, scn.rig)
    b["states"] = np.asarray(states)
    b["compiled"] = compiled
    p = b["params"]
    summary = {
        "model": "flexring", "tyre": scn.tyre, "rig": scn.rig, "road": scn.road,
        "road_options": dict(scn.road_options), "speed_kmh": scn.speed_kmh, "load_N": scn.load,
        "duration_s": scn.duration, "sample_rate_hz": scn.sample_rate,
        "segments": p.n_seg, "blocks_per_segment": p.n_blocks,
        "ok": bool(tr.ok), "features": trace_features(cols),
        "static": {"deflection_m": b["static"]["deflection_m"], "contact_length_m": b["contact_length_m"],
                   "load_N": b["static_load_N"]},
        "solver": {"kind": SCHEME_KINDS[b["sim"].scheme], "scheme": b["sim"].scheme, "dt_s": b["sim"].dt,
                   "steps": b["sim"].steps_per_sample * (len(ts) - 1), "omega_max_rad_s": b["omega_max"],
                   "stability_limit_s": b["dt_limit"]},
        "params": {k: (float(v) if not isinstance(v, int) else v) for k, v in vars(p).items()},
        "build_s": t1 - t0, "compile_s": t2 - t1, "run_s": t3 - t2, "real_time_factor": (t3 - t2) / scn.duration,
    }
    return cols, summary, b


def impact_index(cols: dict) -> int:
    """Sample of the largest vertical force (the impact)."""
    return int(np.argmax(cols["Fz_N"]))
