"""The foundation's acceptance figures, measured: run and read the table it prints.

    .venv/bin/python scripts/foundation_checks.py [OUT_DIR]

Writes OUT_DIR/foundation_checks.json (default out/foundation-checks). Every number
comes from the public entry points (`jaxtyre.simulate.simulate`, `jaxtyre.models.rigid_ring.modes`).
"""

import json
import os
import sys
import tempfile
import time

import numpy as np

import jaxtyre.cpu  # noqa: E402

jaxtyre.cpu.configure()  # the command line's settings (jaxtyre/cpu.py), before JAX starts

import jaxtyre  # noqa: F401
from jaxtyre.models.rigid_ring.modes import find, modes
from jaxtyre.models.rigid_ring.equations import MODELS
from jaxtyre.scenario import Scenario
from jaxtyre.simulate import simulate
from jaxtyre.models.rigid_ring.simulate import Solver
from jaxtyre.models.rigid_ring.tyres import tyre


NO_RENEWAL = 1e12  # c_fk factor: the bristle's relaxation length beyond any road (no renewal)


def cleat_case(model, dt=None, params_file=None, traces=None):
    cols, summary, _ = simulate(Scenario(model=model, dt=dt, params_file=params_file))
    fz, fx, t = cols["Fz_N"], cols["Fx_N"], cols["t_s"]
    if traces is not None:
        traces[model] = cols
    return {
        "finite": bool(np.all(np.isfinite(fz)) and np.all(np.isfinite(fx))),
        "Fz_static_N": float(fz[0]), "Fz_static_err_pct": 100 * abs(fz[0] - 5778.0) / 5778.0,
        "Fz_max_N": float(fz.max()), "Fz_rise_pct": 100 * (fz.max() - fz[0]) / fz[0],
        "Fx_min_N": float(fx.min()), "t_Fx_min_s": float(t[np.argmin(fx)]),
        "Fx_max_N": float(fx.max()), "t_Fx_max_s": float(t[np.argmax(fx)]),
        "negative_lobe_first": bool(t[np.argmin(fx)] < t[np.argmax(fx)]),
        "compile_s": summary["compile_s"], "run_s": summary["run_s"],
    }


def renewal_effect(with_renewal: dict) -> dict:
    """The cleat again without rolling renewal (c_fk x 1e12): how much renewal changes each figure."""
    c_fk = float(tyre("frey_ps2", 5778.0).c_fk)
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "no_renewal.toml")
        with open(path, "w") as fh:
            fh.write(f"[tyre]\nc_fk = {c_fk * NO_RENEWAL!r}\n")
        out, traces = {}, {}
        for m in MODELS:
            r = cleat_case(m, params_file=path, traces=traces)
            a, b = with_renewal["traces"][m], traces[m]
            out[m] = {
                "no_renewal": {k: r[k] for k in ("Fz_max_N", "Fx_min_N", "t_Fx_min_s", "Fx_max_N", "t_Fx_max_s")},
                "change_pct": {k: 100 * (with_renewal["figures"][m][k] - r[k]) / abs(r[k])
                               for k in ("Fz_max_N", "Fx_min_N", "Fx_max_N")},
                "trace_difference_pct_of_range": {
                    ch: 100 * float(np.sqrt(np.mean((a[ch] - b[ch]) ** 2)) / np.ptp(b[ch])) for ch in ("Fx_N", "Fz_N")},
            }
    return out


def main(out):
    t0 = time.perf_counter()
    traces = {}
    res = {"cleat_frey_10kmh_5778N": {m: cleat_case(m, traces=traces) for m in MODELS}}
    res["renewal_effect"] = renewal_effect({"traces": traces, "figures": res["cleat_frey_10kmh_5778N"]})
    dt0 = Solver().dt
    half = cleat_case("rrt10", dt0 / 2)
    full = res["cleat_frey_10kmh_5778N"]["rrt10"]
    res["step_halving"] = {"dt_s": dt0, "Fz_max_dt": full["Fz_max_N"], "Fz_max_dt_half": half["Fz_max_N"],
                           "rel_change_pct": 100 * abs(full["Fz_max_N"] - half["Fz_max_N"]) / half["Fz_max_N"]}
    cols, summary, _ = simulate(Scenario(rig="quarter-car", road="bump", speed_kmh=20.0))
    res["quarter_car_bump_20kmh"] = {
        "columns": list(cols), "finite": bool(all(np.all(np.isfinite(v)) for v in cols.values())),
        "z_axle_max_m": float(cols["z_axle_m"].max()), "az_axle_absmax_ms2": float(np.abs(cols["az_axle_ms2"]).max()),
        "az_body_absmax_ms2": float(np.abs(cols["az_body_ms2"]).max()),
    }
    p = tyre("tno_205_60r15", 4000.0)
    un = modes(p, MODELS["rrt10"], "unloaded")
    res["modes_tno_unloaded"] = {
        "fore_aft_hz": find(un, "fore-aft (ring x)")["frequency_hz"],
        "vertical_hz": find(un, "vertical (ring z)")["frequency_hz"],
        "windup_hz": find(un, "windup")["frequency_hz"],
        "FREQ_LONG": 76.63, "FREQ_WINDUP": 67.73,
    }
    m = res["modes_tno_unloaded"]
    m["fore_aft_err_pct"] = 100 * abs(m["fore_aft_hz"] / 76.63 - 1)
    m["vertical_err_pct"] = 100 * abs(m["vertical_hz"] / 76.63 - 1)
    m["windup_err_pct"] = 100 * abs(m["windup_hz"] / 67.73 - 1)
    res["wall_s"] = time.perf_counter() - t0
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "foundation_checks.json"), "w") as fh:
        json.dump(res, fh, indent=2)
    print("model  Fz_static  err%   Fz_max   rise%   Fx_min (t)        Fx_max (t)        neg-first")
    for k, r in res["cleat_frey_10kmh_5778N"].items():
        print(f"{k:6s} {r['Fz_static_N']:9.1f} {r['Fz_static_err_pct']:5.3f} {r['Fz_max_N']:8.1f} {r['Fz_rise_pct']:6.1f}  "
              f"{r['Fx_min_N']:8.1f} ({r['t_Fx_min_s']:.4f}) {r['Fx_max_N']:8.1f} ({r['t_Fx_max_s']:.4f}) {r['negative_lobe_first']}")
    for k, r in res["renewal_effect"].items():
        print(f"{k:6s} without renewal: {r['no_renewal']}; renewal changes {r['change_pct']}, "
              f"traces differ by {r['trace_difference_pct_of_range']} % of range")
    print("step halving:", res["step_halving"])
    print("quarter car:", res["quarter_car_bump_20kmh"])
    print("modes tno:", res["modes_tno_unloaded"])
    print(f"wall {res['wall_s']:.1f} s -> {out}/foundation_checks.json")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "out/foundation-checks")
