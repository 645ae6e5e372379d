r"""The seed paper's Fig. 5 analogue: RRT10, RRT8 and RRT7 identified against the flexible ring.

The seed identified its rigid ring models against FTire / Frey's measured cleat tests. Here
the reference is the flexible ring model (`--model flexring`, frey_ps2, 100 segments x 5
blocks): the set written by `data/make_flexring_reference.py` into `data/flexring/`
(fixed axle, 9.5 x 19 mm cleat, 0.5 s, 2 kHz; 10, 20, 40 km/h at 4000 and 5778 N; its
`index.csv` lists the files).

**Identification**: exactly `jaxtyre fit` (`fit.run_fit` with `FitOptions`), one run per
model, started from the built-in `frey_ps2` tyre, the free parameters the couplings that
the model keeps (RRT10 ten, RRT8 eight, RRT7 seven) and the enveloping geometry in
dimensionless form (`GEOMETRY`, rebuilt at each test's load), as `make demo` fits: the
whole-trace loss, each test from its settled lead-in (`STEADY_S`), CMA-ES after a
Latin-hypercube start over the geometry, no refinement by default. By default the fit uses
the 10 and 40 km/h files at both loads and **holds out the 20 km/h files** (a speed inside
the fitted range the fit never saw); `fit_speeds="all"` fits on all six. The settings
(population, generations, refinement steps and starts, seed) are options and are written
to `summary.json`; the defaults keep the whole experiment within about 10 minutes on a
2-core CPU.

**Evaluation** (every file of the set, fitted and held out): the fitted couplings and
geometry are set on the frey_ps2 tyre *at that file's load* through a parameter file (as
`jaxtyre simulate --params` reads it: the cams and contact half length from the ratios at
that load, the tread mass of the tyre there), the file's test is simulated, and compared
with the reference as recorded:

- relative error $(f^{fit} - f^{ref}) / |f^{ref}|$ of the seed's peak features
  (`jaxtyre.features`): max and min of $F_x$ and max of $F_z$ over the test window and
  over the impact window (`Fx_max, Fx_min, Fz_max, Fx_max_imp, Fx_min_imp, Fz_max_imp`);
- NRMSE of $F_x$ and $F_z$ (`loss.nrmse`: RMS difference over the reference's range),
  also for the unfitted frey_ps2 start.

Writes `paper_fit.csv` (one row per model and file), `paper_fit_models.csv` (one row per
model: losses, mean and worst errors on fitted and held-out files, wall time),
`paper_fit_params.csv` (frey_ps2 and each model's fitted couplings), `paper_fit_traces.csv`
(every file's reference and fitted Fx, Fz), `fitted_MODEL.toml`
(every tyre parameter, as `jaxtyre fit` writes it: loadable with `--tyre` / `--params`),
`paper_fit.png` (reference vs the fitted models, Fx and Fz, around the impact, per file)
and `summary.json`.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import sys
import time
from typing import Optional

import numpy as np

from .. import features as feat
from ..identify import build_test
from ..loss import nrmse
from ..measurement import read_measured
from ..models import build
from ..models.rigid_ring.equations import MODELS
from ..models.rigid_ring.params import COUPLING_NAMES
from ..models.rigid_ring.step import check_step
from ..scenario import Scenario

TYRE = "frey_ps2"
MODEL_NAMES = ("rrt10", "rrt8", "rrt7")
#: the seed's peak features (max/min Fx, max Fz; test window and impact window)
FEATURES = ("Fx_max", "Fx_min", "Fz_max", "Fx_max_imp", "Fx_min_imp", "Fz_max_imp")
REFERENCE_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
                             "data", "flexring")
#: the load whose tyre parameters `run_fit` shares across its tests (its first test's): see `order_for_fit`
BASE_LOAD_N = 5778.0


#: The enveloping geometry fitted with the couplings, in MF-Swift's dimensionless form (as `make demo`)
GEOMETRY = ("ellips_length", "ellips_order", "ellips_shift", "q_ra1")
#: Each test compared from its settled lead-in before this time (s): `measurement.steady_offsets`
STEADY_S = 0.15


@dataclasses.dataclass(frozen=True)
class Settings:
    population: int = 32
    generations: int = 60
    refine_steps: int = 0
    n_starts: int = 2  # refinement starts (FitOptions.n_starts)
    seed: int = 0
    design: int = 4  # Latin-hypercube generations over the geometry (FitOptions.design)
    std0: float = 0.02
    restart_after: int = 10
    loss: str = "trace"
    fit_speeds: tuple = (10.0, 40.0)  # km/h of the files fitted on; () = every file
    models: tuple = MODEL_NAMES
    reference: str = REFERENCE_DIR
    progress: bool = False


#: option name (as --option) -> Settings field
OPTION_FIELDS = {"population": "population", "generations": "generations", "refine_steps": "refine_steps",
                 "refine_starts": "n_starts", "seed": "seed", "fit_speeds": "fit_speeds", "models": "models",
                 "reference": "reference"}

#: the command line's options for this experiment: name -> (type, help); `jaxtyre experiment`
#: builds its flags from every experiment's `OPTIONS` (see `jaxtyre.experiments.command_line_options`)
OPTIONS = {
    "population": (int, "paper-fit: CMA-ES population per model (default 32)"),
    "generations": (int, "paper-fit: CMA-ES generations, the 4 design generations included (default 60)"),
    "refine_steps": (int, "paper-fit: gradient refinement steps (default 0)"),
    "refine_starts": (int, "paper-fit: refinement starts (default 2)"),
    "seed": (int, "paper-fit: random seed (default 0)"),
    "fit_speeds": (str, "paper-fit: speeds (km/h) of the reference files fitted on, comma-separated, or 'all' "
                        "(default 10,40; the other files are held out)"),
    "models": (str, "paper-fit: comma list of rrt10, rrt8, rrt7 (default all)"),
    "reference": (str, "paper-fit: folder of the flexible ring reference set with index.csv (default data/flexring)"),
}
assert set(OPTIONS) == set(OPTION_FIELDS)


def _int(name, v, lo):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
        raise ValueError(f"--{name.replace('_', '-')} = {v!r} must be an integer >= {lo}")
    return int(v)


def parse_speeds(v) -> tuple:
    """`"10,40"` -> (10.0, 40.0); `"all"` -> () (fit on every file)."""
    if isinstance(v, str):
        if v.strip().lower() == "all":
            return ()
        try:
            v = tuple(float(x) for x in v.split(",") if x.strip())
        except ValueError:
            raise ValueError(f"--fit-speeds = {v!r} must be 'all' or comma-separated speeds in km/h") from None
        if not v:
            raise ValueError("--fit-speeds = '' must be 'all' or comma-separated speeds in km/h")
    v = tuple(float(x) for x in v)
    for x in v:
        if not (math.isfinite(x) and x > 0):
            raise ValueError(f"--fit-speeds: {x!r} must be a finite speed > 0 km/h")
    return v


def parse_models(v, allowed=MODEL_NAMES) -> tuple:
    names = tuple(s.strip() for s in v.split(",") if s.strip()) if isinstance(v, str) else tuple(v)
    if not names:
        raise ValueError(f"--models: at least one of {', '.join(allowed)} is needed")
    for n in names:
        if n not in allowed:
            raise ValueError(f"--models {n!r} is unknown: choose from {', '.join(allowed)}")
    if len(set(names)) != len(names):
        raise ValueError(f"--models {','.join(names)}: a model is given twice")
    return names


def reject_unknown(experiment: str, kw: dict, fields) -> None:
    """ValueError (one line) for an option the experiment does not take."""
    unknown = [k for k in kw if k not in fields]
    if unknown:
        raise ValueError(f"--{unknown[0].replace('_', '-')} does not apply to experiment {experiment} "
                         f"(it takes {', '.join('--' + k.replace('_', '-') for k in fields)})")


def check_options(**kw) -> dict:
    """Validate the command line's options (ValueError, one line); returns `run`'s keywords."""
    reject_unknown("paper-fit", kw, OPTION_FIELDS)
    return dataclasses.asdict(settings(**kw))


def settings(**kw) -> Settings:
    d = {OPTION_FIELDS.get(k, k): v for k, v in kw.items()}
    s = Settings(**d)
    s = dataclasses.replace(
        s, population=_int("population", s.population, 2), generations=_int("generations", s.generations, 0),
        refine_steps=_int("refine_steps", s.refine_steps, 0), n_starts=_int("refine_starts", s.n_starts, 1),
        seed=_int("seed", s.seed, 0), fit_speeds=parse_speeds(s.fit_speeds), models=parse_models(s.models))
    split(read_index(s.reference), s.fit_speeds)  # the set must exist and be complete before anything runs
    return s


# ----------------------------------------------------------------------------- the reference set

def read_index(ref_dir: str) -> list[dict]:
    """Rows of `ref_dir/index.csv`: file, path, speed_kmh, load_N (every file checked to exist)."""
    idx = os.path.join(ref_dir, "index.csv")
    if not os.path.isfile(idx):
        raise ValueError(f"--reference {ref_dir!r}: no index.csv there (make the set with "
                         f".venv/bin/python data/make_flexring_reference.py)")
    with open(idx, newline="") as fh:
        rows = list(csv.DictReader(fh))
    out = []
    for r in rows:
        try:
            path = os.path.join(ref_dir, r["file"])
            speed, load = float(r["speed_kmh"]), float(r["load_N"])
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"--reference {idx}: a row lacks file, speed_kmh or load_N: {r!r}") from None
        if not os.path.isfile(path):
            raise ValueError(f"--reference {idx}: {r['file']} is listed but missing")
        out.append({"file": r["file"], "path": path, "speed_kmh": speed, "load_N": load})
    if not out:
        raise ValueError(f"--reference {idx}: lists no files")
    return out


def split(rows: list[dict], fit_speeds: tuple) -> tuple[list[dict], list[dict]]:
    """(fitted, held out): files at `fit_speeds` (all when empty) and the rest."""
    if not fit_speeds:
        return list(rows), []
    fit = [r for r in rows if any(abs(r["speed_kmh"] - v) < 1e-9 for v in fit_speeds)]
    missing = [v for v in fit_speeds if not any(abs(r["speed_kmh"] - v) < 1e-9 for r in rows)]
    if missing:
        have = ", ".join(f"{v:g}" for v in sorted({r["speed_kmh"] for r in rows}))
        raise ValueError(f"--fit-speeds: no reference file at {missing[0]:g} km/h (the set has {have})")
    return fit, [r for r in rows if r not in fit]


def order_for_fit(rows: list[dict]) -> list[dict]:
    """Files at `BASE_LOAD_N` first: `run_fit` writes `fitted.toml` on its first test's tyre, so
    the fitted files carry frey_ps2's load-dependent parameters at the reference load."""
    return sorted(rows, key=lambda r: (abs(r["load_N"] - BASE_LOAD_N) > 1e-9, r["load_N"], r["speed_kmh"]))


def measured_arg(r: dict) -> str:
    return f"{r['path']}@speed={r['speed_kmh']:g},load={r['load_N']:g},steady={STEADY_S:g}"


# ----------------------------------------------------------------------------- fit and evaluation

def free_names(model: str) -> tuple:
    """The couplings `model` keeps, then the geometry ratios (`GEOMETRY`)."""
    return tuple(n for n in COUPLING_NAMES if n not in MODELS[model].removed) + GEOMETRY


def fit_model(model: str, rows: list[dict], s: Settings) -> dict:
    """`fit.run_fit` for one model on `rows` (what `jaxtyre fit` runs)."""
    from ..fit import FitOptions, run_fit

    opts = FitOptions(measured=tuple(measured_arg(r) for r in order_for_fit(rows)),
                      scenario=Scenario(model=model, tyre=TYRE, rig="fixed-axle", road="cleat"),
                      free=free_names(model), population=s.population, generations=s.generations,
                      refine_steps=s.refine_steps, n_starts=s.n_starts, seed=s.seed, progress=s.progress,
                      design=min(s.design, s.generations), std0=s.std0, restart_after=s.restart_after,
                      loss=s.loss)
    return run_fit(opts)


def fitted_params_file(path: str, fitted: dict, geometry: Optional[dict]) -> str:
    """A parameter file at `path` with the fitted couplings and the fitted `geometry` ratios
    (`[geometry]`: the cams and contact half length rebuilt at each run's load), as `jaxtyre
    simulate --params` reads it; returns `path`."""
    lines = [f"{n} = {float(v)!r}" for n, v in fitted.items() if n in COUPLING_NAMES]
    if geometry:
        lines += ["[geometry]"] + [f"{n} = {float(v)!r}" for n, v in geometry.items()]
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    return path


def evaluate(model: str, couplings: dict, rows: list[dict], geometry: Optional[dict] = None) -> list[dict]:
    """Simulate every file's test with `couplings` (and the fitted `geometry` ratios, rebuilt at
    the file's load) on the tyre at the file's load; the start too.

    Returns per file: reference and fitted features, relative errors, NRMSE against the file as
    recorded (fitted and start), and the traces.
    """
    import tempfile

    out = []
    with tempfile.TemporaryDirectory() as tmp:
        fitted_file = fitted_params_file(os.path.join(tmp, "fitted.toml"), couplings, geometry)
        for r in rows:
            out.append(_evaluate_one(model, r, fitted_file))
    return out


def _evaluate_one(model: str, r: dict, fitted_file: str) -> dict:
    """One file: the fitted tyre (built from `fitted_file`, so its effective road and quiet lead-in
    are the fitted cams') and the start."""
    data = read_measured(r["path"])
    t = data["t_s"]
    scn = Scenario(model=model, tyre=TYRE, rig="fixed-axle", road="cleat", speed_kmh=r["speed_kmh"],
                   load=r["load_N"], duration=float(t[-1]), sample_rate=1.0 / float(np.median(np.diff(t))))
    b0 = build(scn)
    scn_fit = dataclasses.replace(scn, params_file=fitted_file)
    b = build(scn_fit)
    dt = check_step(scn_fit, b.params, b.model.couplings)  # the fitted tyre may be stiffer than the start
    if dt < b.dt * (1 - 1e-12):
        b = build(dataclasses.replace(scn_fit, dt=dt))
    test = build_test(r["file"], b, t, data["Fx_N"], data["Fz_N"])
    fx, fz, ok = (np.asarray(x) for x in test.forces(b.params))
    fx0, fz0, _ = (np.asarray(x) for x in build_test(r["file"], b0, t, data["Fx_N"], data["Fz_N"]).forces(b0.params))
    tg = test.target
    v_ref, t_ref = feat.exact_features(tg.t, tg.fx, tg.fz, tg.windows)
    v_fit, t_fit = feat.exact_features(tg.t, fx, fz, tg.windows)
    ref, fit = feat.as_dict(v_ref, t_ref), feat.as_dict(v_fit, t_fit)
    imp = np.asarray(tg.windows.impact)
    return {
        "file": r["file"], "speed_kmh": r["speed_kmh"], "load_N": r["load_N"], "ok": bool(ok), "dt_s": b.dt,
        "features_ref": ref, "features_fit": fit,
        "rel_err": {f: (fit[f] - ref[f]) / abs(ref[f]) for f in FEATURES},
        "nrmse_Fx": nrmse(fx, data["Fx_N"]), "nrmse_Fz": nrmse(fz, data["Fz_N"]),
        "nrmse_Fx_start": nrmse(fx0, data["Fx_N"]), "nrmse_Fz_start": nrmse(fz0, data["Fz_N"]),
        "impact_window_s": (float(t[imp].min()), float(t[imp].max())),
        "trace": {"t_s": t, "Fx_ref": data["Fx_N"], "Fz_ref": data["Fz_N"], "Fx_fit": fx, "Fz_fit": fz},
    }


def _stats(rows: list[dict]) -> dict:
    if not rows:
        return {"n": 0, "mean_nrmse_Fx": None, "mean_nrmse_Fz": None, "max_abs_rel_err": None, "worst": None}
    errs = [(abs(e["rel_err"][f]), f, e["file"]) for e in rows for f in FEATURES]
    worst = max(errs)
    return {"n": len(rows), "mean_nrmse_Fx": float(np.mean([e["nrmse_Fx"] for e in rows])),
            "mean_nrmse_Fz": float(np.mean([e["nrmse_Fz"] for e in rows])),
            "mean_nrmse_Fx_start": float(np.mean([e["nrmse_Fx_start"] for e in rows])),
            "mean_nrmse_Fz_start": float(np.mean([e["nrmse_Fz_start"] for e in rows])),
            "mean_abs_rel_err": float(np.mean([x[0] for x in errs])),
            "max_abs_rel_err": float(worst[0]), "worst": f"{worst[1]} on {worst[2]}"}


def compute(s: Settings) -> dict:
    """Fit every model and evaluate it on every file (no files written)."""
    rows = read_index(s.reference)
    fit_rows, held_rows = split(rows, s.fit_speeds)
    fitted = {r["file"] for r in fit_rows}
    results = {}
    for m in s.models:
        t0 = time.perf_counter()
        r = fit_model(m, fit_rows, s)
        t_fit = time.perf_counter() - t0
        ev = evaluate(m, r["summary"]["fitted"], rows, r.get("geometry") or None)
        for e in ev:
            e["role"] = "fit" if e["file"] in fitted else "held-out"
        results[m] = {"fit": r, "evaluation": ev, "fit_s": t_fit, "wall_s": time.perf_counter() - t0,
                      "stats_fit": _stats([e for e in ev if e["role"] == "fit"]),
                      "stats_held_out": _stats([e for e in ev if e["role"] == "held-out"])}
        st = results[m]
        print(f"paper-fit {m}: loss {r['summary']['loss_initial']:.4g} -> {r['summary']['loss_final']:.4g}; "
              f"NRMSE Fx/Fz fit {st['stats_fit']['mean_nrmse_Fx']:.3%}/{st['stats_fit']['mean_nrmse_Fz']:.3%}; "
              f"{st['wall_s']:.0f} s", file=sys.stderr, flush=True)
    return {"settings": s, "rows": rows, "fit_files": [r["file"] for r in order_for_fit(fit_rows)],
            "held_out_files": [r["file"] for r in held_rows], "results": results}


# ----------------------------------------------------------------------------- tables

def error_table(c: dict) -> tuple[list[str], list[list]]:
    """`paper_fit.csv`: one row per model and file."""
    header = ["model", "file", "speed_kmh", "load_N", "role"]
    for f in FEATURES:
        header += [f"{f}_ref_N", f"{f}_fit_N", f"{f}_rel_err"]
    header += ["nrmse_Fx", "nrmse_Fz", "nrmse_Fx_start", "nrmse_Fz_start", "ok"]
    rows = []
    for m, res in c["results"].items():
        for e in res["evaluation"]:
            row = [m, e["file"], e["speed_kmh"], e["load_N"], e["role"]]
            for f in FEATURES:
                row += [e["features_ref"][f], e["features_fit"][f], e["rel_err"][f]]
            row += [e["nrmse_Fx"], e["nrmse_Fz"], e["nrmse_Fx_start"], e["nrmse_Fz_start"], e["ok"]]
            rows.append(row)
    return header, rows


def model_table(c: dict) -> tuple[list[str], list[list]]:
    """`paper_fit_models.csv`: one row per model."""
    header = ["model", "n_free", "loss_start", "loss_search", "loss_final", "evaluations",
              "fit_mean_nrmse_Fx", "fit_mean_nrmse_Fz", "fit_mean_abs_rel_err", "fit_max_abs_rel_err",
              "held_out_mean_nrmse_Fx", "held_out_mean_nrmse_Fz", "held_out_mean_abs_rel_err",
              "held_out_max_abs_rel_err", "start_mean_nrmse_Fx_all", "start_mean_nrmse_Fz_all", "wall_s"]
    rows = []
    blank = ""
    for m, res in c["results"].items():
        s = res["fit"]["summary"]
        a, h = res["stats_fit"], res["stats_held_out"]
        allst = _stats(res["evaluation"])
        val = lambda d, k: blank if d.get(k) is None else d[k]  # noqa: E731
        rows.append([m, len(s["free"]), s["loss_initial"], s["loss_search"], s["loss_final"], s["evaluations"],
                     val(a, "mean_nrmse_Fx"), val(a, "mean_nrmse_Fz"), val(a, "mean_abs_rel_err"),
                     val(a, "max_abs_rel_err"), val(h, "mean_nrmse_Fx"), val(h, "mean_nrmse_Fz"),
                     val(h, "mean_abs_rel_err"), val(h, "max_abs_rel_err"),
                     allst["mean_nrmse_Fx_start"], allst["mean_nrmse_Fz_start"], res["wall_s"]])
    return header, rows


def params_table(c: dict) -> tuple[list[str], list[list]]:
    """`paper_fit_params.csv`: the couplings of frey_ps2 and of each fitted model (blank: removed)."""
    models = list(c["results"])
    header = ["parameter", TYRE] + models
    start = next(iter(c["results"].values()))["fit"]["base"]
    rows = []
    for n in COUPLING_NAMES:
        row = [n, float(getattr(start, n))]
        for m in models:
            fitted = c["results"][m]["fit"]["summary"]["fitted"]
            row.append(fitted[n] if n in fitted else "")
        rows.append(row)
    return header, rows


def plot_rows(c: dict) -> list[dict]:
    """Panels for `plots.write_overlay_grid_png`: per file, Fx and Fz, reference and every model."""
    out = []
    models = list(c["results"])
    for i, r in enumerate(c["rows"]):
        evs = [c["results"][m]["evaluation"][i] for m in models]
        e0 = evs[0]
        tr = e0["trace"]
        a, b = e0["impact_window_s"]
        chans = []
        for ch in ("Fx", "Fz"):
            series = {"flexring (reference)": tr[f"{ch}_ref"]}
            series.update({f"{m.upper()} fitted": e["trace"][f"{ch}_fit"] for m, e in zip(models, evs)})
            chans.append((f"{ch} [N]", series))
        titles = [f"{r['file']} ({e0['role']}): NRMSE {ch} "
                  + ", ".join(f"{m.upper()} {100 * e['nrmse_' + ch]:.1f}" for m, e in zip(models, evs)) + " %"
                  for ch in ("Fx", "Fz")]
        out.append({"titles": titles, "t": tr["t_s"], "channels": chans, "window": (max(0.0, a - 0.01), b + 0.04)})
    return out


def traces_table(c: dict) -> tuple[list[str], list[list]]:
    """`paper_fit_traces.csv`: per file and sample, the reference and every fitted model's Fx, Fz (N)."""
    models = list(c["results"])
    header = ["file", "t_s", "Fx_ref_N", "Fz_ref_N"] + [f"{ch}_{m}_N" for m in models for ch in ("Fx", "Fz")]
    rows = []
    for i, r in enumerate(c["rows"]):
        evs = [c["results"][m]["evaluation"][i]["trace"] for m in models]
        tr = evs[0]
        for k in range(len(tr["t_s"])):
            rows.append([r["file"], tr["t_s"][k], tr["Fx_ref"][k], tr["Fz_ref"][k]]
                        + [e[f"{ch}_fit"][k] for e in evs for ch in ("Fx", "Fz")])
    return header, rows


def summary_dict(c: dict) -> dict:
    s = c["settings"]
    res = c["results"]
    return {
        "experiment": "paper-fit",
        "reference": {"folder": s.reference, "model": "flexring", "tyre": TYRE, "rig": "fixed-axle",
                      "road": "cleat 9.5 x 19 mm", "files": [r["file"] for r in c["rows"]]},
        "fit_files": c["fit_files"], "held_out_files": c["held_out_files"],
        "settings": {"population": s.population, "generations": s.generations, "refine_steps": s.refine_steps,
                     "refine_starts": s.n_starts, "seed": s.seed, "algorithm": "cma-es", "loss": "both",
                     "fit_speeds_kmh": list(s.fit_speeds) or "all", "models": list(s.models),
                     "start": TYRE, "devices": {m: r["fit"]["summary"]["devices"] for m, r in res.items()}},
        "features": list(FEATURES),
        "definitions": {
            "rel_err": "(fitted - reference) / |reference| of each peak feature (jaxtyre.features; _imp: impact window)",
            "nrmse": "RMS(fitted - reference) / peak-to-peak(reference) over the whole 0.5 s trace",
            "evaluation": "the fitted couplings on frey_ps2 at each file's own load (contact length, cam shift, "
                          "tread mass of that load)",
            "fit_loss": "run_fit's exact loss (both: peaks + trace) summed over the fitted files, each file's "
                        "free parameters on the tyre at that file's own load",
        },
        "models": {m: {"free": r["fit"]["summary"]["free"], "removed": list(MODELS[m].removed),
                       "loss_start": r["fit"]["summary"]["loss_initial"],
                       "loss_search": r["fit"]["summary"]["loss_search"],
                       "loss_final": r["fit"]["summary"]["loss_final"],
                       "refinement_gain": r["fit"]["summary"]["refinement_gain"],
                       "refine_stopped_at": r["fit"]["summary"]["refine_stopped_at"],
                       "evaluations": r["fit"]["summary"]["evaluations"],
                       "fitted": r["fit"]["summary"]["fitted"], "start": r["fit"]["summary"]["initial"],
                       "fit_files": r["stats_fit"], "held_out_files": r["stats_held_out"],
                       "fit_s": r["fit_s"], "wall_s": r["wall_s"],
                       "per_file": [{k: v for k, v in e.items() if k != "trace"} for e in r["evaluation"]]}
                   for m, r in res.items()},
    }


def run(out_dir: str, **options) -> dict:
    """Fit, evaluate, then write the tables, fitted_MODEL.toml, paper_fit.png and summary.json."""
    from ..io.results import write_json, write_table
    from ..models.rigid_ring.paramfile import write_params_file
    from ..plots import write_overlay_grid_png

    t0 = time.perf_counter()
    s = settings(**options)
    c = compute(s)
    write_table(os.path.join(out_dir, "paper_fit.csv"), *error_table(c))
    write_table(os.path.join(out_dir, "paper_fit_models.csv"), *model_table(c))
    write_table(os.path.join(out_dir, "paper_fit_params.csv"), *params_table(c))
    write_table(os.path.join(out_dir, "paper_fit_traces.csv"), *traces_table(c))
    for m, r in c["results"].items():
        write_params_file(os.path.join(out_dir, f"fitted_{m}.toml"), r["fit"]["params"], None,
                          f"jaxtyre experiment paper-fit: {m} fitted to the flexible ring on {', '.join(c['fit_files'])}\n"
                          f"fitted: {', '.join(r['fit']['summary']['free'])}; the rest is {TYRE} at "
                          f"{BASE_LOAD_N:g} N; loss {r['fit']['summary']['loss_final']:.6g}",
                          geometry=r["fit"].get("geometry") or None)
    write_overlay_grid_png(os.path.join(out_dir, "paper_fit.png"), plot_rows(c),
                           f"{TYRE}, cleat: flexible ring vs fitted {', '.join(m.upper() for m in c['results'])}\n"
                           f"fitted on {', '.join(c['fit_files'])}")
    summary = summary_dict(c)
    summary["files"] = ["paper_fit.csv", "paper_fit_models.csv", "paper_fit_params.csv", "paper_fit_traces.csv",
                        "paper_fit.png",
                        "summary.json"] + [f"fitted_{m}.toml" for m in c["results"]]
    summary["verdict"] = {m: {"held_out_nrmse_Fx": r["stats_held_out"]["mean_nrmse_Fx"],
                              "held_out_nrmse_Fz": r["stats_held_out"]["mean_nrmse_Fz"],
                              "fit_nrmse_Fx": r["stats_fit"]["mean_nrmse_Fx"],
                              "fit_nrmse_Fz": r["stats_fit"]["mean_nrmse_Fz"]} for m, r in c["results"].items()}
    summary["wall_s"] = time.perf_counter() - t0
    write_json(os.path.join(out_dir, "summary.json"), summary)
    return summary


run.check_options = check_options
run.shards_population = True  # the CLI splits the CPU into one JAX device per core for it
