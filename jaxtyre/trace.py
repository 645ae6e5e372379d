"""The result of a solve: `Trace`, its output times, the failure limit, and its columns and headline numbers."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

DEFAULT_SAMPLE_RATE = 2000.0  # Hz


MAX_FORCE = 1.0e8  # N: a trace beyond it is a failed solve (the comparison is False for NaN too)


class Trace(NamedTuple):
    """Sampled outputs (1-D arrays over time; SI units). `ok` is False if the solve failed."""

    t: jnp.ndarray  # s
    x: jnp.ndarray  # m, distance travelled by the wheel centre
    Fx: jnp.ndarray  # N, longitudinal force of the tyre on the axle, + forward
    Fz: jnp.ndarray  # N, vertical force of the tyre on the axle (the wheel load), + up
    Fz_road: jnp.ndarray  # N, normal contact force road on tread
    z_axle: jnp.ndarray  # m, axle height change from static (0 for the fixed axle)
    az_axle: jnp.ndarray  # m/s^2, axle vertical acceleration (kinematic: gravity removed)
    z_body: jnp.ndarray  # m, body height change from static
    az_body: jnp.ndarray  # m/s^2
    ok: jnp.ndarray  # bool scalar
    slip_ratio: jnp.ndarray | None = None  # -, (r_eff w_rim - V) / V (the rigid ring; None where a model has none)


def sample_times(duration: float, sample_rate: float):
    n = int(round(duration * sample_rate)) + 1
    return jnp.linspace(0.0, duration, n)


def trace_columns(tr, rig_name: str) -> dict:
    cols = {"t_s": tr.t, "x_m": tr.x, "Fx_N": tr.Fx, "Fz_N": tr.Fz, "Fz_road_N": tr.Fz_road}
    if tr.slip_ratio is not None:
        cols["slip_ratio"] = tr.slip_ratio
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
