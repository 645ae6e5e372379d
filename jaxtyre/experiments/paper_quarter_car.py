r"""The seed paper's Fig. 7 analogue: quarter car with the fitted RRT10 and RRT8 vs the flexible ring.

The seed put RRT10, RRT8 and FTire on a quarter car and drove over the 9.5 x 19 mm cleat
(an obstacle shorter than the contact patch) and a 102 x 305 mm sinusoidal (1 - cos) bump
(longer than it). Here the reference is the flexible ring (`scenario.simulate`, frey_ps2,
100 segments x 5 blocks) on the same quarter car, and RRT10 / RRT8 carry the couplings
that `jaxtyre experiment paper-fit` identified against the flexible ring's fixed-axle
cleat tests: a *prediction* on another rig (and, for the bump, another obstacle).

- **Quarter car**: frey_ps2's built-in one (Lexus IS350 front corner: 31675 N/m,
  2950 N s/m, 53 kg unsprung), static wheel load 5778 N (body mass derived from it), the
  same for every model. The rigid ring models' other parameters are frey_ps2's at that load.
- **Speed**: 20 km/h on both obstacles by default (`--speed`): the seed does not state its
  quarter car speed; 20 km/h lies inside the speed range the couplings were fitted over
  (10 - 40 km/h) and is the speed paper-fit holds out by default, so neither model has seen
  it. **Duration** 1.0 s, the wheel centre over the obstacle at 0.3 s, so the body's
  response (about 1.2 Hz) shows most of its first period.
- **Fitted couplings**: read from `--fit DIR` (a paper-fit output folder: `fitted_rrt10.toml`,
  `fitted_rrt8.toml`; only the couplings are taken from them). Without `--fit`, the
  paper-fit's default output folder `out/paper-fit` (relative to the working directory)
  is used if it holds them; otherwise a small paper-fit (population 16, 10 generations, no
  refinement, the default split) is run first into `OUT/fit`. `summary.json` says which.

Compared per obstacle and channel (`Fz`, `Fx` on the axle, `az_axle`, `az_body`), against
the flexible ring: the max and min and their differences (also over the flexible ring's
peak-to-peak), and the NRMSE over the event window (from when the contact point first
meets the obstacle's effective road until the end). The unfitted frey_ps2 RRT10 is listed
too (`rrt10_start`), to show what the identification changed.

Writes `paper_quarter_car.csv`, `traces_cleat.csv`, `traces_bump.csv`,
`paper_quarter_car.png` (forces and accelerations overlaid, one row per obstacle) and
`summary.json`.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from typing import Optional

import numpy as np

from ..features import impact_interval
from ..models import build
from ..models.rigid_ring.ratios import RATIO_NAMES
from ..models.rigid_ring.step import check_step
from ..scenario import Scenario
from ..trace import trace_columns
from . import paper_fit

TYRE = "frey_ps2"
LOAD_N = 5778.0
OBSTACLES = {
    "cleat": {"road": "cleat", "options": (), "label": "9.5 x 19 mm cleat"},
    "bump": {"road": "bump", "options": (("height", 0.102), ("length", 0.305)), "label": "102 x 305 mm 1 - cos bump"},
}
CHANNELS = (("Fz", "Fz_N", "Fz [N]"), ("Fx", "Fx_N", "Fx [N]"), ("az_axle", "az_axle_ms2", "az axle [m/s²]"),
            ("az_body", "az_body_ms2", "az body [m/s²]"))
MODEL_NAMES = ("rrt10", "rrt8")
DEFAULT_FIT_DIR = os.path.join("out", "paper-fit")
#: the fallback fit when no paper-fit output is found
SMALL_FIT = {"population": 16, "generations": 10, "refine_steps": 0}
SPEED_REASON = ("the seed does not state its quarter car speed; 20 km/h lies inside the fitted speed range "
                "(10 - 40 km/h) and is the speed paper-fit holds out by default, so it is a prediction for both "
                "models; the same speed on both obstacles keeps the two rows comparable")


@dataclasses.dataclass(frozen=True)
class Settings:
    fit: Optional[str] = None
    speed_kmh: float = 20.0
    duration: float = 1.0
    t_obstacle: float = 0.3
    models: tuple = MODEL_NAMES
    obstacles: tuple = tuple(OBSTACLES)


OPTION_FIELDS = {"fit": "fit", "speed": "speed_kmh", "duration": "duration", "models": "models"}

#: the command line's options for this experiment: name -> (type, help); an option that
#: another experiment also declares (`models`) shares its flag, the help texts joined by "; "
OPTIONS = {
    "models": (str, "paper-quarter-car: of rrt10, rrt8"),
    "fit": (str, "paper-quarter-car: a paper-fit output folder (fitted_MODEL.toml; default out/paper-fit if it "
                 "has them, else a small fit is run first)"),
    "speed": (float, "paper-quarter-car: speed over both obstacles, km/h (default 20)"),
    "duration": (float, "paper-quarter-car: simulated time, s (default 1.0)"),
}
assert set(OPTIONS) == set(OPTION_FIELDS)


def _pos(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
        raise ValueError(f"--{name} = {v!r} must be a finite number > 0")
    return float(v)


def settings(**kw) -> Settings:
    s = Settings(**{OPTION_FIELDS.get(k, k): v for k, v in kw.items()})
    s = dataclasses.replace(s, speed_kmh=_pos("speed", s.speed_kmh), duration=_pos("duration", s.duration),
                            models=paper_fit.parse_models(s.models, MODEL_NAMES))
    if s.duration <= s.t_obstacle + 0.1:
        raise ValueError(f"--duration = {s.duration:g} s must exceed {s.t_obstacle + 0.1:g} s (the obstacle is at "
                         f"{s.t_obstacle:g} s)")
    if s.duration > 5.0:
        raise ValueError(f"--duration = {s.duration:g} s must be <= 5 s")
    if s.fit is not None:
        for m in s.models:
            path = os.path.join(s.fit, f"fitted_{m}.toml")
            if not os.path.isfile(path):
                raise ValueError(f"--fit {s.fit!r}: no fitted_{m}.toml there (run jaxtyre experiment paper-fit --out DIR)")
    return s


def check_options(**kw) -> dict:
    paper_fit.reject_unknown("paper-quarter-car", kw, OPTION_FIELDS)
    s = settings(**kw)
    if s.fit is None and not _has_fits(DEFAULT_FIT_DIR, s.models):
        paper_fit.settings(**SMALL_FIT, models=s.models)  # the fallback fit's input (the reference set) exists
    return dataclasses.asdict(s)


def _has_fits(folder: str, models) -> bool:
    return all(os.path.isfile(os.path.join(folder, f"fitted_{m}.toml")) for m in models)


def load_couplings(folder: str, model: str) -> dict:
    """The couplings `model` keeps, from `folder/fitted_MODEL.toml`."""
    from ..models.rigid_ring.paramfile import load_params_file

    d = load_params_file(os.path.join(folder, f"fitted_{model}.toml"))
    names = paper_fit.free_names(model)
    missing = [n for n in names if n not in d]
    if missing:
        raise ValueError(f"{folder}/fitted_{model}.toml: missing {', '.join(missing)}")
    return {n: float(d[n]) for n in names}


def fitted_couplings(s: Settings, out_dir: Optional[str]) -> tuple[dict, dict]:
    """{model: couplings} and where they came from (running the small fit if needed)."""
    if s.fit is not None:
        folder, how = s.fit, "--fit"
    elif _has_fits(DEFAULT_FIT_DIR, s.models):
        folder, how = DEFAULT_FIT_DIR, "the paper-fit default output folder"
    else:
        if out_dir is None:
            raise ValueError("no fitted couplings: give --fit DIR")
        folder, how = os.path.join(out_dir, "fit"), f"a small paper-fit run here ({SMALL_FIT})"
        os.makedirs(folder, exist_ok=True)
        print(f"paper-quarter-car: no paper-fit output found; fitting {', '.join(s.models)} into {folder}",
              file=sys.stderr, flush=True)
        paper_fit.run(folder, **SMALL_FIT, models=s.models)
    fits = {m: load_couplings(folder, m) for m in s.models}
    return fits, {"folder": os.path.abspath(folder), "how": how}


# ----------------------------------------------------------------------------- simulations

def scenario(s: Settings, obstacle: str, model: str) -> Scenario:
    o = OBSTACLES[obstacle]
    return Scenario(model=model, tyre=TYRE, rig="quarter-car", road=o["road"], road_options=o["options"],
                    speed_kmh=s.speed_kmh, load=LOAD_N, duration=s.duration, t_obstacle=s.t_obstacle)


def simulate_rigid(s: Settings, obstacle: str, model: str, couplings: Optional[dict]) -> tuple[dict, dict]:
    """Quarter car trace columns of a rigid ring model (couplings on frey_ps2 at the load; None: frey_ps2)."""
    scn = scenario(s, obstacle, model)
    ratios = {n: v for n, v in (couplings or {}).items() if n in RATIO_NAMES}
    if ratios:  # the fitted geometry: the tyre built from a parameter file with its [geometry]
        import tempfile

        from ..models.rigid_ring.ratios import ratios_of
        from ..models.rigid_ring.tyres import tyre

        full = ratios_of(tyre(TYRE, paper_fit.BASE_LOAD_N), paper_fit.BASE_LOAD_N, TYRE)  # the fit's defaults
        full.update(ratios)
        with tempfile.TemporaryDirectory() as tmp:
            path = paper_fit.fitted_params_file(os.path.join(tmp, "fitted.toml"), couplings, full)
            return _simulate_built(s, dataclasses.replace(scn, params_file=path), None)
    return _simulate_built(s, scn, couplings)


def _simulate_built(s: Settings, scn: Scenario, couplings: Optional[dict]) -> tuple[dict, dict]:
    b = build(scn)
    p = b.params if couplings is None else b.params.replace(**couplings)
    dt = check_step(scn, p, b.model.couplings)
    if dt < b.dt * (1 - 1e-12):
        b = build(dataclasses.replace(scn, dt=dt))
    tr = b.solver.run(p, b.extra, b.road)
    cols = trace_columns(tr, "quarter-car")
    t0, _ = impact_interval(b.road, b.rig.x_start, b.rig.speed, s.duration)
    return cols, {"ok": bool(tr.ok), "dt_s": b.dt, "event_start_s": t0}


def simulate_reference(s: Settings, obstacle: str) -> tuple[dict, dict]:
    from ..simulate import simulate

    cols, summary, _ = simulate(scenario(s, obstacle, "flexring"))
    return cols, {"ok": summary["ok"], "dt_s": summary["solver"]["dt_s"], "segments": summary["segments"],
                  "blocks_per_segment": summary["blocks_per_segment"], "run_s": summary["run_s"],
                  "compile_s": summary["compile_s"]}


def compare(ref: dict, cols: dict, window) -> list[dict]:
    """One dict per channel: peaks of both, differences, NRMSE over `window` (boolean mask)."""
    out = []
    for name, key, _ in CHANNELS:
        r, y = np.asarray(ref[key]), np.asarray(cols[key])
        rng = max(float(np.ptp(r)), 1e-12)
        d = {"channel": name, "ref_max": float(r.max()), "ref_min": float(r.min()),
             "model_max": float(y.max()), "model_min": float(y.min())}
        d["diff_max"] = d["model_max"] - d["ref_max"]
        d["diff_min"] = d["model_min"] - d["ref_min"]
        d["diff_max_over_ref_range"] = d["diff_max"] / rng
        d["diff_min_over_ref_range"] = d["diff_min"] / rng
        d["t_max_ref_s"] = float(ref["t_s"][int(np.argmax(r))])
        d["t_max_model_s"] = float(cols["t_s"][int(np.argmax(y))])
        w = np.asarray(window)
        d["nrmse"] = float(np.sqrt(np.mean((y[w] - r[w]) ** 2)) / max(float(np.ptp(r[w])), 1e-12))
        out.append(d)
    return out


def airborne_s(cols: dict) -> float:
    """Time (s) with no normal force of the road on the tread."""
    t = np.asarray(cols["t_s"])
    return float(np.sum(np.asarray(cols["Fz_road_N"]) <= 0.0) * (t[1] - t[0]))


def compute(s: Settings, out_dir: Optional[str] = None, fits: Optional[dict] = None) -> dict:
    """Simulate every obstacle with the flexible ring and each model; compare (no files but a fallback fit)."""
    source = {"folder": None, "how": "given"}
    if fits is None:
        fits, source = fitted_couplings(s, out_dir)
    labels = list(fits) + ["rrt10_start"]
    obstacles = {}
    for ob in s.obstacles:
        t0 = time.perf_counter()
        ref, ref_info = simulate_reference(s, ob)
        t_ref = time.perf_counter() - t0
        runs = {m: simulate_rigid(s, ob, m, fits[m]) for m in fits}
        runs["rrt10_start"] = simulate_rigid(s, ob, "rrt10", None)
        t_start = runs[labels[0]][1]["event_start_s"]
        window = np.asarray(ref["t_s"]) >= t_start
        obstacles[ob] = {"reference": ref, "reference_info": ref_info, "reference_s": t_ref,
                         "runs": {m: cols for m, (cols, _) in runs.items()},
                         "info": {m: info for m, (_, info) in runs.items()},
                         "comparisons": {m: compare(ref, runs[m][0], window) for m in labels},
                         "airborne_s": {"flexring": airborne_s(ref), **{m: airborne_s(runs[m][0]) for m in labels}},
                         "event_window_s": (t_start, s.duration), "wall_s": time.perf_counter() - t0}
        print(f"paper-quarter-car {ob}: flexring {t_ref:.0f} s; "
              + "; ".join(f"{m} NRMSE Fz {c[0]['nrmse']:.1%} az_axle {c[2]['nrmse']:.1%}"
                          for m, c in obstacles[ob]["comparisons"].items()), file=sys.stderr, flush=True)
    return {"settings": s, "fits": fits, "fit_source": source, "labels": labels, "obstacles": obstacles}


# ----------------------------------------------------------------------------- outputs

TABLE_KEYS = ("ref_max", "ref_min", "model_max", "model_min", "diff_max", "diff_min", "diff_max_over_ref_range",
              "diff_min_over_ref_range", "t_max_ref_s", "t_max_model_s", "nrmse")


def table(c: dict) -> tuple[list[str], list[list]]:
    """`paper_quarter_car.csv`: one row per obstacle, model and channel."""
    header = ["obstacle", "speed_kmh", "model", "channel"] + list(TABLE_KEYS)
    rows = []
    for ob, r in c["obstacles"].items():
        for m, comps in r["comparisons"].items():
            for d in comps:
                rows.append([ob, c["settings"].speed_kmh, m, d["channel"]] + [d[k] for k in TABLE_KEYS])
    return header, rows


def trace_columns_of(r: dict) -> dict:
    cols = {"t_s": r["reference"]["t_s"]}
    for name, key, _ in CHANNELS:
        cols[f"{name}_flexring"] = r["reference"][key]
        for m, run in r["runs"].items():
            cols[f"{name}_{m}"] = run[key]
    return cols


def plot_rows(c: dict) -> list[dict]:
    rows = []
    s = c["settings"]
    for ob, r in c["obstacles"].items():
        chans = []
        for name, key, ylabel in CHANNELS:
            series = {"flexring (reference)": r["reference"][key]}
            for m in c["labels"]:
                lab = f"{m.upper()} fitted" if m != "rrt10_start" else "RRT10 frey_ps2 (unfitted)"
                series[lab] = r["runs"][m][key]
            chans.append((ylabel, series))
        a, _ = r["event_window_s"]
        rows.append({"title": f"{OBSTACLES[ob]['label']}, {s.speed_kmh:g} km/h", "t": r["reference"]["t_s"],
                     "channels": chans, "window": (max(0.0, a - 0.03), s.duration)})
    return rows


def summary_dict(c: dict) -> dict:
    s = c["settings"]
    return {
        "experiment": "paper-quarter-car",
        "scenario": {"tyre": TYRE, "rig": "quarter-car", "load_N": LOAD_N, "speed_kmh": s.speed_kmh,
                     "speed_reason": SPEED_REASON, "duration_s": s.duration, "t_obstacle_s": s.t_obstacle,
                     "obstacles": {ob: {"road": OBSTACLES[ob]["road"], "options": dict(OBSTACLES[ob]["options"]),
                                        "label": OBSTACLES[ob]["label"]} for ob in s.obstacles}},
        "fit_source": c["fit_source"], "couplings": c["fits"],
        "definitions": {
            "diff": "model - flexring of the max (min) over the whole trace",
            "diff_over_ref_range": "the difference over the flexring channel's peak-to-peak",
            "nrmse": "RMS(model - flexring) / peak-to-peak(flexring) over the event window (from when the "
                     "contact point first meets the obstacle's effective road to the end)",
            "airborne_s": "time with no normal road force on the tread",
        },
        "obstacles": {ob: {"event_window_s": list(r["event_window_s"]), "airborne_s": r["airborne_s"],
                           "reference": r["reference_info"], "rigid": r["info"], "wall_s": r["wall_s"],
                           "comparisons": {m: {d["channel"]: {k: d[k] for k in TABLE_KEYS} for d in comps}
                                           for m, comps in r["comparisons"].items()}}
                      for ob, r in c["obstacles"].items()},
        "verdict": {ob: {m: {d["channel"]: round(d["nrmse"], 4) for d in comps}
                         for m, comps in r["comparisons"].items()} for ob, r in c["obstacles"].items()},
    }


def run(out_dir: str, **options) -> dict:
    """Compute, then write paper_quarter_car.csv, traces_*.csv, paper_quarter_car.png and summary.json."""
    from ..io.results import write_csv, write_json, write_table
    from ..plots import write_overlay_grid_png

    t0 = time.perf_counter()
    s = settings(**options)
    c = compute(s, out_dir)
    write_table(os.path.join(out_dir, "paper_quarter_car.csv"), *table(c))
    files = ["paper_quarter_car.csv", "paper_quarter_car.png", "summary.json"]
    for ob, r in c["obstacles"].items():
        write_csv(os.path.join(out_dir, f"traces_{ob}.csv"), trace_columns_of(r))
        files.append(f"traces_{ob}.csv")
    write_overlay_grid_png(os.path.join(out_dir, "paper_quarter_car.png"), plot_rows(c),
                           f"{TYRE} quarter car ({LOAD_N:g} N): flexible ring vs fitted "
                           f"{', '.join(m.upper() for m in c['fits'])}")
    summary = summary_dict(c)
    summary["files"] = files
    summary["wall_s"] = time.perf_counter() - t0
    write_json(os.path.join(out_dir, "summary.json"), summary)
    return summary


run.check_options = check_options
run.shards_population = True  # its fallback fit shards the population over the CPU's cores
