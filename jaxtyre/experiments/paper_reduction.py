r"""The seed paper's Fig. 6 analogue: RRT10 against RRT8 and RRT7 over the cleat.

Test (seed section 3): frey_ps2 on the fixed-axle rig over the 9.5 mm x 19 mm cleat at
10 km/h, 5778 N static load, 0.5 s (the cleat passed at 0.25 s). RRT8 makes the
rim-ring rotation rigid (deletes `k_theta`, `c_theta`); RRT7 also deletes `c_z`.

Writes `paper_reduction.csv` (one row per feature: the three models' values, the
differences to RRT10 in N and on the feature scale $s_j$ of `jaxtyre.sensitivity`,
and two rows of impact-window NRMSE), `paper_reduction.png` (Fx and Fz of the three
models over the impact window) and `summary.json` with the verdicts.

Criterion (the one of `jaxtyre.sensitivity.compare`, stated before the results):
a reduced model is acceptable if every feature is within 5 % of RRT10's on its scale
$s_j = \max(|f_j - F^{static}_j|, 0.05 L)$ and the impact-window RMS difference of
$F_x$ and of $F_z$ is within 5 % of RRT10's peak-to-peak there.
"""

from __future__ import annotations

import os
import time

import numpy as np

from ..features import FEATURE_NAMES
from ..models import build
from ..models.rigid_ring.equations import RRT7, RRT8, RRT10
from ..scenario import Scenario
from ..sensitivity import ACCEPT_TOL, compare, feature_scales, feature_windows, run_model

SCENARIO = Scenario(model="rrt10", tyre="frey_ps2", rig="fixed-axle", road="cleat", speed_kmh=10.0,
                    load=5778.0, duration=0.5)
MODELS = (RRT10, RRT8, RRT7)

#: the command line's options for this experiment (name -> (type, help)): none
OPTIONS: dict = {}


def compute(scn: Scenario = SCENARIO) -> dict:
    """Simulate the three models; features, comparisons and verdicts (no files)."""
    b = build(scn)
    win = feature_windows(b)
    res = {cfg.name: run_model(b, cfg) for cfg in MODELS}
    full_tr, full_vals, _ = res["rrt10"]
    scales = feature_scales(full_vals, (full_tr.Fx[0], full_tr.Fz[0]), scn.load)
    comps = {n: compare(full_tr, full_vals, tr, vals, scales, win.impact) for n, (tr, vals, _) in res.items()
             if n != "rrt10"}
    imp = np.asarray(win.impact)
    t_imp = np.asarray(full_tr.t)[imp]
    return {"built": b, "results": res, "scales": scales, "comparisons": comps,
            "impact_window_s": (float(t_imp.min()), float(t_imp.max()))}


def table(c: dict) -> tuple[list[str], list[list]]:
    """`paper_reduction.csv`: header and rows."""
    names = [cfg.name for cfg in MODELS]
    header = (["feature", "scale_N"] + [f"{n}_N" for n in names]
              + [f"{n}_minus_rrt10_N" for n in names[1:]] + [f"{n}_diff_over_scale" for n in names[1:]])
    rows = []
    for j, f in enumerate(FEATURE_NAMES):
        vals = [float(c["results"][n][1][j]) for n in names]
        rows.append([f, float(c["scales"][j])] + vals + [v - vals[0] for v in vals[1:]]
                    + [(v - vals[0]) / float(c["scales"][j]) for v in vals[1:]])
    for k in ("Fx", "Fz"):
        nr = [c["comparisons"][n]["nrmse_impact"][k] for n in names[1:]]
        rows.append([f"nrmse_impact_{k}", ""] + [""] * len(names) + [""] * len(nr) + nr)
    return header, rows


def verdicts(c: dict) -> dict:
    out = {}
    for n, cmp in c["comparisons"].items():
        out[n] = {"acceptable": cmp["accepted"], "max_abs_diff_over_scale": cmp["max_abs_diff_over_scale"],
                  "worst_feature": cmp["worst_feature"], "nrmse_impact": cmp["nrmse_impact"]}
    return out


def run(out_dir: str) -> dict:
    """Compute, then write paper_reduction.csv, paper_reduction.png and summary.json."""
    from ..io.results import write_json, write_table
    from ..plots import write_model_comparison_png

    t0 = time.perf_counter()
    c = compute()
    header, rows = table(c)
    v = verdicts(c)
    res = c["results"]
    t = res["rrt10"][0].t
    t_a, t_b = c["impact_window_s"]
    traces = {n.upper(): (res[n][0].Fx, res[n][0].Fz) for n in res}
    scn = c["built"].scenario
    summary = {
        "experiment": "paper-reduction",
        "scenario": {"tyre": scn.tyre, "rig": scn.rig, "road": scn.road, "cleat_mm": [9.5, 19.0],
                     "speed_kmh": scn.speed_kmh, "load_N": scn.load, "duration_s": scn.duration},
        "models": {cfg.name: {"rigid": sorted(cfg.rigid), "absent": sorted(cfg.absent),
                              "removed": list(cfg.removed)} for cfg in MODELS},
        "features_N": {n: {f: float(x) for f, x in zip(FEATURE_NAMES, res[n][1])} for n in res},
        "feature_scales_N": {f: float(x) for f, x in zip(FEATURE_NAMES, c["scales"])},
        "comparisons": c["comparisons"],
        "criterion": (f"acceptable if max_j |f_j - f_j(RRT10)| / s_j <= {ACCEPT_TOL:g} with "
                      "s_j = max(|f_j - F_static|, 0.05 load), and impact-window RMS difference of Fx and of Fz "
                      f"<= {ACCEPT_TOL:g} x RRT10's peak-to-peak there"),
        "verdict": v,
        "impact_window_s": [t_a, t_b],
    }
    write_table(os.path.join(out_dir, "paper_reduction.csv"), header, rows)
    write_model_comparison_png(os.path.join(out_dir, "paper_reduction.png"), t, traces,
                               "frey_ps2, fixed axle, 9.5 x 19 mm cleat, 10 km/h, 5778 N: RRT10 vs RRT8 vs RRT7",
                               window=(t_a - 0.03, t_b + 0.05))
    summary["wall_s"] = time.perf_counter() - t0
    write_json(os.path.join(out_dir, "summary.json"), summary)
    return summary
