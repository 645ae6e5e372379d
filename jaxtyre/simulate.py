"""Run one scenario with its model: the trace's columns and the summary `jaxtyre simulate` writes."""

from __future__ import annotations

import time

import jax

from .models import build
from .scenario import Scenario
from .trace import trace_columns, trace_features


def simulate(scn: Scenario):
    """Run one scenario with its model. Returns `(trace_columns, summary, built)`.

    The first call compiles and runs, the second (cached) only runs: `compile_s` is their
    difference, `run_s` the second. The summary's model-specific part comes from
    `AbstractTyreModel.summary`.
    """
    t0 = time.perf_counter()
    b = build(scn)
    t1 = time.perf_counter()
    jax.block_until_ready(b())
    t2 = time.perf_counter()
    tr = jax.block_until_ready(b())
    t3 = time.perf_counter()
    cols = trace_columns(tr, scn.rig)
    summary = {
        "model": scn.model, "tyre": scn.tyre, "rig": scn.rig, "road": scn.road,
        "road_options": dict(scn.road_options), "speed_kmh": scn.speed_kmh, "load_N": scn.load,
        "duration_s": scn.duration, "sample_rate_hz": scn.sample_rate,
        "ok": bool(tr.ok), "features": trace_features(cols),
        **b.model.summary(b),
        "build_s": t1 - t0, "compile_s": max((t2 - t1) - (t3 - t2), 0.0), "run_s": t3 - t2,
        "real_time_factor": (t3 - t2) / scn.duration,
    }
    return cols, summary, b
