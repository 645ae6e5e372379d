"""`jaxtyre` command line: argument parsing and file writing only.

## Exit status

| status | meaning |
|---|---|
| 0 | done: every output file written |
| 2 | bad input: one line on stderr naming the value and the rule; nothing written into --out |
| 3 | the simulation failed (a force non-finite or beyond `jaxtyre.trace.MAX_FORCE`, or the solver stopped): one line on stderr naming what failed, where and when; `simulate` withholds its trace (no trace.csv, no trace.png) and writes only `summary.json` with `"ok": false` and that line as `"failure"` |
| 4 | an output could not be written (full disk, no permission, a file where --out's folder should be): one line on stderr, `jaxtyre CMD: error: cannot write --out DIR: REASON`; no temporary file is left, and `simulate` and `fit` remove the result files they had already replaced in this run (a folder never mixes two runs; `fit` keeps `checkpoint.npz` for `--resume`) |

Two processes never write one --out at once: each command holds `--out/.jaxtyre.lock`
(`flock`; released by the kernel even when the process is killed) while it writes, `fit`
for its whole run (its `checkpoint.npz` is rewritten every generation). The second one
ends with status 2: `--out DIR is in use by another jaxtyre process (pid N)`.

Bad input ends a command with exit status 2 and one line on stderr that names the
value and the rule; every output file is written to a unique temporary name and renamed
(`jaxtyre.io.results`), and nothing is written before all input has been checked. A
library `SimulationFailed` (`jaxtyre.failure`) ends it with exit status 3. No traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time

from .failure import SimulationFailed, check_trace, describe_failure
from .io.results import FolderLock, OutputError, write_csv, write_json, write_table  # noqa: F401 (also importable from here)
from .io.tir import is_tir, write_tir

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_SIMULATION_FAILED = 3
EXIT_OUTPUT_FAILED = 4


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse's default prints the usage too)
        sys.stderr.write(f"jaxtyre: error: {message}\n")
        sys.exit(2)


def _enable_compilation_cache() -> None:
    import jax

    path = os.environ.get("JAXTYRE_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache", "jaxtyre", "xla"))
    os.makedirs(path, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


# ----------------------------------------------------------------------------- writing

#: the --out locks this process holds (released when the command returns: `_run`)
_HELD_LOCKS: dict = {}


def _lock_out(path: str, names=()) -> FolderLock:
    """Make --out and lock it for this command (once per folder; see the module docstring)."""
    key = os.path.realpath(path)
    if key not in _HELD_LOCKS:
        _HELD_LOCKS[key] = FolderLock(path, "--out", names).acquire()
    return _HELD_LOCKS[key]


def _prepare_out(path: str, names=()) -> str:
    if os.path.exists(path) and not os.path.isdir(path):
        raise ValueError(f"--out {path!r} exists and is not a folder")
    _lock_out(path, names)
    return path


@contextlib.contextmanager
def _writing(out: str, names):
    """Write results; on an `OSError` remove the files of `names` this run may already have
    replaced (so --out never holds a mix of two runs) and raise `OutputError`."""
    try:
        yield
    except OSError as e:
        _withhold(out, names)
        raise e if isinstance(e, OutputError) else OutputError(e.errno, e.strerror or str(e), out) from None


def _run(command, a) -> int:
    """Run one command: an unwritable output ends it with status 4 and one line; the
    command's --out locks are released whatever happens."""
    try:
        return command(a)
    except OutputError as e:
        sys.stderr.write(f"jaxtyre {a.command}: error: cannot write --out {a.out}: {e.strerror}\n")
        return EXIT_OUTPUT_FAILED
    finally:
        while _HELD_LOCKS:
            _HELD_LOCKS.popitem()[1].release()


# ----------------------------------------------------------------------------- arguments

def _add_scenario_args(p: argparse.ArgumentParser, need_rig=True, flexring=True) -> None:
    from .models import DEFAULT_MODEL, model_names

    p.add_argument("--model", default=DEFAULT_MODEL, help=f"tyre model: {', '.join(model_names())}")
    p.add_argument("--tyre", default="frey_ps2",
                   help="built-in tyre name, an MF-Swift property file (.tir) or a parameter TOML file")
    p.add_argument("--params", dest="params_file", default=None, help="TOML file overriding parameters")
    p.add_argument("--load", type=float, default=None,
                   help="static vertical wheel load, N (default: the tyre's nominal load: frey_ps2 5778, "
                        "tno_205_60r15 and a .tir file their FNOMIN, van_225_70r15c 5616.225; a parameter "
                        "TOML file 5778)")
    if need_rig:
        p.add_argument("--rig", default="fixed-axle", help="fixed-axle, quarter-car or drum (SAE J2730: --drum-radius)")
        p.add_argument("--drum-radius", type=float, default=None,
                       help="rig drum: the drum's outer radius, m (>= the tyre's unloaded radius; inf: a flat belt)")
        p.add_argument("--road", default="cleat",
                       help="cleat, step, bump, rumble, flat, or a road file: CSV (x_m, z_m), OpenCRG (.crg), "
                            "2-D road data file (.rdf)")
        p.add_argument("--crg-v", type=float, default=None,
                       help="an OpenCRG road: the lateral position of the profile, m (left positive; default 0)")
        p.add_argument("--speed", type=float, default=10.0, help="forward speed, km/h")
        p.add_argument("--duration", type=float, default=0.5, help="simulated time, s")
        p.add_argument("--t-obstacle", type=float, default=None,
                       help="time at which the wheel centre passes the obstacle centre, s (default duration/2)")
        p.add_argument("--sample-rate", type=float, default=2000.0, help="output samples per second")
        p.add_argument("--dt", type=float, default=None,
                       help="integration step, s, rounded down to divide the output interval (default: the rigid "
                            "ring's cheapest stable RKC2 step of at most 1e-4 s and at most one output interval, "
                            "its stages from the same rule; flexring: the longest stable step)")
        p.add_argument("--torque", type=float, default=0.0,
                       help="drive (+) or brake (-) torque on the rim, N m, a step at --torque-time (rigid ring)")
        p.add_argument("--torque-time", type=float, default=0.0, help="time of the torque step, s")
        p.add_argument("--slip-ratio", type=float, default=None,
                       help="prescribed slip ratio (r_eff w - V) / V, a step from 0 at --slip-time: the rim's "
                            "spin is set from the forward speed (rigid ring)")
        p.add_argument("--slip-time", type=float, default=0.0, help="time of the slip-ratio step, s")
        p.add_argument("--contact", default="cams",
                       help="rigid ring: its effective road from the two cams (cams) or the area contact (area: "
                            "docs/area_contact.md)")
        if flexring:
            p.add_argument("--segments", type=int, default=100, help="flexring: belt segments (50 .. 360)")
            p.add_argument("--blocks", type=int, default=5, help="flexring: tread blocks per segment (1 .. 20)")
        for name, kind in (("height", float), ("length", float), ("bevel", float), ("depth", float),
                           ("width", float), ("period", float), ("count", int)):
            p.add_argument(f"--{name}", type=kind, default=None, help=f"road option ({name}, SI units)")
    p.add_argument("--out", default="out", help="output folder")


def _scenario(a):
    from .scenario import Scenario

    opts = tuple((k, getattr(a, k)) for k in ("height", "length", "bevel", "depth", "width", "period", "count")
                 if getattr(a, k, None) is not None)
    return Scenario(model=a.model, tyre=a.tyre, rig=a.rig, road=a.road, speed_kmh=a.speed, load=a.load,
                    duration=a.duration, params_file=a.params_file, road_options=opts,
                    t_obstacle=a.t_obstacle, sample_rate=a.sample_rate, dt=a.dt,
                    segments=getattr(a, "segments", 100), blocks=getattr(a, "blocks", 5),
                    torque=getattr(a, "torque", 0.0), torque_time=getattr(a, "torque_time", 0.0),
                    slip_ratio=getattr(a, "slip_ratio", None), slip_time=getattr(a, "slip_time", 0.0),
                    crg_v=getattr(a, "crg_v", None), drum_radius=getattr(a, "drum_radius", None),
                    contact=getattr(a, "contact", "cams"))


#: (flag, dest) of the options that name a file (or, for --tyre and --road, a built-in name)
FILE_FLAGS = (("--tyre", "tyre"), ("--road", "road"), ("--params", "params_file"), ("--bounds", "bounds"),
              ("--measured", "measured"), ("--validate", "validate"))


def _looks_like_file(value: str) -> bool:
    """A path separator or a file extension (`.csv`, `.tir`, ...): meant as a file, not a built-in name."""
    import re

    return (os.sep in value or "/" in value
            or re.fullmatch(r"\.[A-Za-z][A-Za-z0-9]{0,7}", os.path.splitext(value)[1]) is not None)


def _check_files(a) -> None:
    """A value meant as a file that does not exist: `--road 'x.csv': no such file` (before any work)."""
    for flag, dest in FILE_FLAGS:
        values = getattr(a, dest, None)
        for v in values if isinstance(values, list) else (values,):
            if v is None:
                continue
            path = v.partition("@")[0] if dest in ("measured", "validate") else v  # FILE.csv[@key=value,...]
            if (dest in ("measured", "validate", "params_file", "bounds") or _looks_like_file(path)) \
                    and not os.path.exists(path):
                raise ValueError(f"{flag} {path!r}: no such file")


def _resolve_load(a) -> None:
    """`--load`, or the tyre's nominal load (`tyres.nominal_load`) when it is not given; sets
    `a.load`, `a.load_source` (for the JSON files) and `a.load_note` (for the terminal)."""
    if a.load is not None:
        a.load_source = a.load_note = "--load"
        return
    from .models.rigid_ring.tyres import nominal_load, nominal_load_source

    a.load = nominal_load(a.tyre)
    source = nominal_load_source(a.tyre)
    if source is not None:
        a.load_source, a.load_note = "default: tyre nominal", f"the tyre's nominal load, {source}"
    else:
        a.load_source, a.load_note = "default", "the default: a parameter file states no nominal load"


def _load_line(a) -> str:
    """The terminal's line on the load: `load: 4000 N (the tyre's nominal load, FNOMIN)`."""
    return f"load: {a.load:g} N ({a.load_note})"


def _with_load_source(d: dict, a) -> dict:
    """`d` with `"load_source"` beside its `"load_N"` (at the end if it has none)."""
    out = {}
    for k, v in d.items():
        out[k] = v
        if k == "load_N":
            out["load_source"] = a.load_source
    out.setdefault("load_source", a.load_source)
    return out


# ----------------------------------------------------------------------------- commands

def _solver_text(solver) -> str | None:
    """`summary["solver"]` in words: "RKC2 (3 stages), fixed step 0.0001 s" (None: the model gives none)."""
    if not isinstance(solver, dict) or "dt_s" not in solver:
        return None
    method = solver.get("method", solver.get("kind", "?"))
    if "stages" in solver:
        method = f"{method} ({solver['stages']} stages)"
    kind = " fixed" if solver.get("kind") == "fixed" else ""
    return f"{method},{kind} step {solver['dt_s']:g} s"


def _withhold(out: str, names) -> None:
    """Remove earlier results that a failed run does not replace (they would pass for its own)."""
    for name in names:
        try:
            os.unlink(os.path.join(out, name))
        except OSError:  # absent, or the folder itself is not writable
            pass


def cmd_simulate(a) -> int:
    from .plots import save as save_figure
    from .plots import write_trace_png
    from .simulate import simulate

    t0 = time.perf_counter()
    if os.path.exists(a.out) and not os.path.isdir(a.out):  # before the solve, not after it
        raise ValueError(f"--out {a.out!r} exists and is not a folder")
    scn = _scenario(a)
    cols, summary, b = simulate(scn)
    summary = _with_load_source(summary, a)
    failure = describe_failure(cols["t_s"], cols["Fx_N"], cols["Fz_N"], summary["ok"], _solver_text(summary.get("solver")))
    names = ("trace.csv", "trace.tdx", "trace.png", "belt.png", "summary.json")
    out = _prepare_out(a.out, names)
    if failure is not None:
        # the trace is withheld; summary.json says what happened (ok false, the stderr line)
        line = f"jaxtyre simulate: simulation failed: {failure}"
        _withhold(out, ("trace.csv", "trace.png", "belt.png"))
        summary["ok"] = False
        summary["failure"] = line
        summary["wall_s"] = time.perf_counter() - t0
        with _writing(out, names):
            write_json(os.path.join(out, "summary.json"), summary)
        sys.stderr.write(line + "\n")
        return EXIT_SIMULATION_FAILED
    summary["wall_s"] = time.perf_counter() - t0
    with _writing(out, names):
        write_csv(os.path.join(out, "trace.csv"), cols)
        if getattr(a, "tydex", False):  # the same trace as a TYDEX file (io.tydex)
            from .io.tydex import write_tydex

            write_tydex(os.path.join(out, "trace.tdx"), cols, speed_kmh=a.speed, load=a.load,
                        comments=(f"jaxtyre simulate --model {a.model} --tyre {a.tyre} --rig {a.rig} "
                                  f"--road {a.road} --speed {a.speed:g} --load {a.load:g}",))
        else:
            _withhold(out, ("trace.tdx",))  # never an earlier run's beside this one's trace.csv
        write_trace_png(os.path.join(out, "trace.png"), cols,
                        f"{a.model} {a.tyre} {a.rig} {a.road} {a.speed:g} km/h {a.load:g} N")
        for name, fig in b.model.figures(b, b()).items():  # the model's own figures (e.g. the belt's shape)
            save_figure(fig, os.path.join(out, name))
        summary["wall_s"] = time.perf_counter() - t0
        write_json(os.path.join(out, "summary.json"), summary)
    f = summary["features"]
    print(_load_line(a))
    print(f"{a.model} {a.tyre}: Fz static {f['Fz_static_N']:.1f} N, max {f['Fz_max_N']:.1f} N; "
          f"Fx {f['Fx_min_N']:.1f} .. {f['Fx_max_N']:.1f} N; compile {summary['compile_s']:.2f} s, "
          f"run {summary['run_s']:.3f} s -> {out}")
    return EXIT_OK


def _add_simulate_args(p: argparse.ArgumentParser) -> None:
    _add_scenario_args(p)
    p.add_argument("--tydex", action="store_true",
                   help="also write the trace as a TYDEX file, trace.tdx (RUNTIME, DISTANCE, FX, FZW, ...; SI)")


def cmd_modes(a) -> int:
    from .model import modes
    from .models import build
    from .scenario import Scenario, _positive

    t0 = time.perf_counter()
    _positive("load", a.load)
    b = build(Scenario(model=a.model, tyre=a.tyre, load=a.load, params_file=a.params_file))
    result = {"model": a.model, "tyre": a.tyre, "load_N": a.load, "load_source": a.load_source, **modes(b)}
    out = _prepare_out(a.out)
    result["wall_s"] = time.perf_counter() - t0
    write_json(os.path.join(out, "modes.json"), result)
    print(_load_line(a))
    width = max([32] + [len(m["name"]) for cond in ("unloaded", "loaded") for m in result[cond]])
    for cond in ("unloaded", "loaded"):
        print(f"{cond} ({'clamped rim, no road' if cond == 'unloaded' else f'fixed axle at {a.load:g} N'}):")
        print(f"  {'mode':{width}s} {'f_n [Hz]':>9s} {'zeta':>7s}")
        for m in result[cond]:
            print(f"  {m['name']:{width}s} {m['frequency_hz']:9.2f} {m['damping_ratio']:7.3f}")
    return 0


def _add_fit_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--measured", action="append", required=True, metavar="FILE.csv[@key=value,...]",
                   help="measured test (t_s, Fx_N, Fz_N); repeat for several tests; own rig options after @")
    p.add_argument("--validate", action="append", default=[], metavar="FILE.csv[@key=value,...]",
                   help="held-out test: simulated with the fitted parameters and reported (summary.json "
                        "'validation'), not fitted; repeat for several")
    _add_scenario_args(p)
    p.add_argument("--free", default=None, help="comma-separated parameters to fit (default: the ten couplings)")
    p.add_argument("--bounds", default=None, help="TOML file: name = [lower, upper]")
    p.add_argument("--population", type=int, default=256)
    p.add_argument("--generations", type=int, default=40)
    p.add_argument("--refine", default="lm",
                   help="the refinement after the search: lm (Levenberg-Marquardt on the residuals, optimistix), "
                        "adam (optax) or none (default lm)")
    p.add_argument("--refine-steps", type=int, default=100, help="at most this many refinement steps (0: none)")
    p.add_argument("--refine-patience", type=int, default=10,
                   help="adam: stop the refinement after this many steps in which the best smooth loss fell by "
                        "less than 0.1 %% (0: run every step; default 10); lm stops on its own tolerances")
    p.add_argument("--refine-starts", type=int, default=4,
                   help="adam's refinement starts: the search's best and this many - 1 draws near it, in one "
                        "vmapped call (lm starts from the search's best)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--design", type=int, default=None,
                   help="generations of a Latin-hypercube start over the free geometry ratios' bounds before "
                        "the evolution strategy (default: 2 when a geometry ratio is free, else 0)")
    p.add_argument("--restart-after", type=int, default=0,
                   help="restart the evolution strategy from the best member after this many generations "
                        "without a 0.1 %% gain (0: never)")
    p.add_argument("--std0", type=float, default=0.05, help="initial step of the search in normalised coordinates")
    p.add_argument("--series", default=None,
                   help="spring pairs in series searched as series stiffness and ratio, a:b[,c:d] "
                        "(e.g. k_z:k_vr,k_x:k_cr; default none)")
    p.add_argument("--search-precision", default="float64",
                   help="float64 or float32: the population search's solves in float32 (about 2x the members a "
                        "second); the start, the result, the refinement and every report stay float64")
    p.add_argument("--algorithm", default="cma-es", help="cma-es or ga")
    p.add_argument("--loss", default="both", help="peaks, trace or both")
    p.add_argument("--lr", type=float, default=3e-3, help="--refine adam: the learning rate in normalised log space")
    p.add_argument("--resume", action="store_true", help="continue from --out/checkpoint.npz")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--cpu-devices", type=_cpu_devices, default="auto",
                   help="split the CPU into this many JAX devices to shard the population (default: one per "
                        "core, unless XLA_FLAGS or JAX_NUM_CPU_DEVICES already set it)")
    p.add_argument("--coordinator", default=None, metavar="HOST:PORT",
                   help="several processes (jax.distributed): process 0's address (default $JAXTYRE_COORDINATOR; "
                        "under srun, SLURM's)")
    p.add_argument("--num-processes", type=int, default=None,
                   help="how many processes share the population (default $JAXTYRE_NUM_PROCESSES, SLURM_NTASKS, 1)")
    p.add_argument("--process-id", type=int, default=None,
                   help="this process, 0 .. N-1; process 0 writes --out (default $JAXTYRE_PROCESS_ID, SLURM_PROCID)")


def _cpu_devices(s: str):
    """`--cpu-devices N`; the default "auto" (argparse converts a string default only when
    `fit` runs) is one device per core, or None where JAX's own setting stands (see
    `fit.default_cpu_devices`); main() applies it before JAX starts."""
    if s == "auto":
        from .fit import default_cpu_devices

        return default_cpu_devices()
    return int(s)


_cpu_devices.__name__ = "int"  # argparse's message for a bad value: "invalid int value"


FIT_FILES = ("fitted.toml", "history.csv", "summary.json", "fit.png", "fitted.tir")


def _series(text):
    """`a:b,c:d` -> (("a", "b"), ("c", "d"))."""
    if text is None:
        return ()
    pairs = []
    for item in (s.strip() for s in text.split(",") if s.strip()):
        parts = tuple(x.strip() for x in item.split(":"))
        if len(parts) != 2 or not all(parts):
            raise ValueError(f"--series {item!r}: a pair is two free springs written a:b (e.g. k_z:k_vr)")
        pairs.append(parts)
    return tuple(pairs)


def cmd_fit(a) -> int:
    from . import distributed
    from .fit import FitOptions, run_fit
    from .identify import load_bounds

    t0 = time.perf_counter()
    if os.path.exists(a.out) and not os.path.isdir(a.out):
        raise ValueError(f"--out {a.out!r} exists and is not a folder")
    free = None if a.free is None else tuple(s.strip() for s in a.free.split(",") if s.strip())
    opts = FitOptions(measured=tuple(a.measured), scenario=_scenario(a), free=free, validate=tuple(a.validate),
                      bounds=load_bounds(a.bounds) if a.bounds else None, population=a.population,
                      generations=a.generations, refine_steps=a.refine_steps, refine=a.refine,
                      refine_patience=a.refine_patience, seed=a.seed, design=a.design,
                      restart_after=a.restart_after, std0=a.std0, n_starts=a.refine_starts,
                      series=_series(a.series), search_precision=a.search_precision,
                      algorithm=a.algorithm, loss=a.loss, lr=a.lr,
                      checkpoint=os.path.join(a.out, "checkpoint.npz"), resume=a.resume,
                      progress=not a.no_progress and distributed.is_main(),
                      # --out is locked (on process 0) for the whole run once the input is checked
                      on_start=lambda: _lock_out(a.out, FIT_FILES + ("checkpoint.npz",)))
    r = run_fit(opts)
    # process 0 writes; the others wait for it and end with its outcome
    distributed.on_main(lambda: _write_fit(a, r, t0))
    return EXIT_OK


def _write_fit(a, r, t0) -> None:
    from .models.rigid_ring.paramfile import write_params_file
    from .plots import write_fit_png
    from .uncertainty import comment as uncertainty_comment

    out = _prepare_out(a.out, FIT_FILES)
    s = r["summary"]
    tir_text = None
    if is_tir(a.tyre):  # the starting tyre came from a property file: fitted.tir beside fitted.toml
        from .models.rigid_ring.tir import fitted_tir

        try:
            tir_text, report = fitted_tir(a.tyre, r["params"], r.get("geometry") or None)
            s["fitted_tir"] = {"file": "fitted.tir", "from": a.tyre, **report}
        except ValueError as e:  # the fit stands; only its .tir form cannot be had
            s["fitted_tir"] = {"file": None, "from": a.tyre, "not_written": str(e)}
    with _writing(out, FIT_FILES):
        unc = r.get("uncertainty")
        write_params_file(os.path.join(out, "fitted.toml"), r["params"], None,
                          f"jaxtyre fit: {a.model} on {', '.join(a.measured)}; loss {s['loss_final']:.6g}",
                          geometry=r.get("geometry") or None,
                          comments={n: uncertainty_comment(e) for n, e in unc["parameters"].items()} if unc else None)
        if tir_text is not None:
            write_tir(os.path.join(out, "fitted.tir"), tir_text)
        else:
            _withhold(out, ("fitted.tir",))  # never an earlier run's beside this one's fitted.toml
        rows = {"phase": [], "step": [], "best_loss": [], "mean_loss": [], "diverged": [], "wall_s": []}
        for g, best, mean, div, wall in r["history"]:
            for k, v in zip(rows, (0, g, best, mean, div, wall)):
                rows[k].append(v)
        for k_step, best in r["refine_history"]:
            for k, v in zip(rows, (1, k_step, best, float("nan"), 0, float("nan"))):
                rows[k].append(v)
        write_csv(os.path.join(out, "history.csv"), rows)
        write_fit_png(os.path.join(out, "fit.png"), r["tests"], r["history"], r["refine_history"],
                      s.get("uncertainty"), s.get("initial"))
        s["tests"] = [{k: v for k, v in t.items() if k != "trace"} for t in r["tests"]]
        s["load_N"], s["load_source"] = a.load, a.load_source  # the tests' load where no @load= sets one
        s["wall_s"] = time.perf_counter() - t0
        write_json(os.path.join(out, "summary.json"), s)
    print(_load_line(a))
    print(f"fit {a.model}: loss {s['loss_initial']:.4g} -> {s['loss_search']:.4g} (search) -> {s['loss_final']:.4g}; "
          f"{s['evaluations']} evaluations, {s['wall_s']:.1f} s -> {out}")
    def line(t):
        text = f"NRMSE Fx {100 * t['nrmse_Fx']:.1f} %, Fz {100 * t['nrmse_Fz']:.1f} %"
        off = t.get("steady_offset_N") or {}
        if off.get("Fx") or off.get("Fz"):
            text += (f" from the steady lead-in (shifted {off['Fx']:+.1f} N, {off['Fz']:+.1f} N; as recorded: "
                     f"Fx {100 * t['nrmse_Fx_raw']:.1f} %, Fz {100 * t['nrmse_Fz_raw']:.1f} %)")
        return text

    for t in s["tests"]:
        print(f"  fitted    {os.path.basename(t['file'])}: {line(t)}")
    ft = s.get("fitted_tir")
    if ft and ft["file"]:
        print(f"  fitted.tir: {a.tyre} with the fitted MF-Swift quantities; read back, the couplings are within "
              f"{ft['max_rel_error']:.2g} (relative) of the fit")
    elif ft:
        sys.stderr.write(f"jaxtyre fit: fitted.tir not written: {ft['not_written']}\n")
    for t in s.get("validation") or ():
        print(f"  held out  {os.path.basename(t['file'])} ({t['speed_kmh']:g} km/h, {t['load_N']:g} N): {line(t)}")
    if s.get("uncertainty"):
        _print_uncertainty(s)
    elif s.get("uncertainty_error"):
        sys.stderr.write(f"jaxtyre fit: no uncertainty: {s['uncertainty_error']}\n")


def _print_uncertainty(s) -> None:
    """The fitted parameters' 1-sigma errors and 95 % intervals as a short table (summary.json 'uncertainty')."""
    from .uncertainty import spread

    u = s["uncertainty"]
    width = max(len(n) for n in u)
    print("  uncertainty (1 sigma of ln value; 95 % interval):")
    for n, e in u.items():
        if not e["determined"]:
            note = f"{'not determined':>24s}  {'':21s}"
        else:
            lo, hi = e["ci95"]
            note = f"{spread(e['std_log'], e.get('linear')):>24s}  {f'[{lo:.4g}, {hi:.4g}]':21s}"
        flag = f"at the {e['bound']} bound" if e["at_bound"] else "identifiable" if e["identifiable"] else \
            "not identifiable"
        print(f"    {n:{width}s} {e['value']:11.5g} {note}  {flag}")
    for d in s.get("free_directions") or ():
        print(f"  free: {d['text']}")


def _add_modes_args(p: argparse.ArgumentParser) -> None:
    _add_scenario_args(p, need_rig=False)


def cmd_sensitivity(a) -> int:
    from . import sensitivity as sens
    from .models import build
    from .plots import write_model_comparison_png, write_sensitivity_png

    t0 = time.perf_counter()
    b = build(_scenario(a))
    names = sens.parse_free(a.free, b.params, sens.couplings_of(b))
    if a.n_least < 1:
        raise ValueError(f"--n-least = {a.n_least} must be >= 1")
    nominal = b.solver.run(b.params, b.extra, b.road)  # a study of a failed trace means nothing: exit 3 first
    check_trace(nominal.t, nominal.Fx, nominal.Fz, nominal.ok, _solver_text(b.model.summary(b)["solver"]),
                "the nominal trace")
    st = sens.analyse(b, names, mode=a.jacobian, n_least=a.n_least, nested=a.reduce)
    summary = {"model": a.model, "tyre": a.tyre, "rig": a.rig, "road": a.road, "speed_kmh": a.speed,
               "load_N": a.load, "load_source": a.load_source, "duration_s": a.duration, "sample_rate_hz": a.sample_rate,
               "reduce": bool(a.reduce), **sens.summary(st)}
    out = _prepare_out(a.out)
    write_table(os.path.join(out, "sensitivity.csv"), *sens.sensitivity_table(st))
    write_table(os.path.join(out, "modal_sensitivity.csv"), *sens.modal_table(st.modal, names))
    write_sensitivity_png(os.path.join(out, "sensitivity.png"), *sens.tornado_data(st),
                          f"{a.model} {a.tyre} {a.rig} {a.road} {a.speed:g} km/h {a.load:g} N: parameters by rank")
    files = ["sensitivity.csv", "summary.json", "sensitivity.png", "modal_sensitivity.csv"]
    if a.reduce:
        tr = st.full_trace
        cols = {"t_s": tr.t, f"Fx_N_{a.model}": tr.Fx, f"Fz_N_{a.model}": tr.Fz}
        for name, rt in st.check["traces"].items():
            cols.update({f"Fx_N_{name}": rt.Fx, f"Fz_N_{name}": rt.Fz})
        write_csv(os.path.join(out, "reduction.csv"), cols)
        traces = {a.model: (tr.Fx, tr.Fz), **{n: (rt.Fx, rt.Fz) for n, rt in st.check["traces"].items()}}
        write_model_comparison_png(os.path.join(out, "reduction.png"), tr.t, traces,
                                   f"{a.tyre} {a.road} {a.speed:g} km/h: full vs reduced models")
        files += ["reduction.csv", "reduction.png"]
    summary["files"] = files
    summary["wall_s"] = time.perf_counter() - t0
    write_json(os.path.join(out, "summary.json"), summary)
    r = summary["ranking"]
    red = summary["reduction"]
    print(_load_line(a))
    print(f"{a.model} {a.tyre}: ranking {', '.join(r['order'])}; least 3 by dlog {', '.join(r['least3_dlog'])}, "
          f"by +50 % {', '.join(r['least3_perturb50'])}; suggested deletions "
          f"{', '.join(u['unit'] for u in red['suggested_deletions']) or 'none'}; accepted model "
          f"{red['accepted_model'] or 'none'} -> {out}")
    return 0


def _add_sensitivity_args(p: argparse.ArgumentParser) -> None:
    _add_scenario_args(p, flexring=False)  # the study is the rigid ring's (its couplings)
    p.add_argument("--free", default=None,
                   help="comma list of parameters (default: the ten couplings the model keeps); any tyre parameter "
                        "except geometry and cams (r_eff, r_free, a_half, a_e, b_e, c_e, l_s), value > 0")
    p.add_argument("--reduce", action="store_true",
                   help="build and check each nested reduced model (writes reduction.csv, reduction.png)")
    p.add_argument("--n-least", type=int, default=3, help="least influential parameters the reduction considers")
    p.add_argument("--jacobian", choices=("forward", "reverse"), default="forward",
                   help="jacfwd through diffrax.ForwardMode (default) or jacrev with checkpointing")


def cmd_experiment(a) -> int:
    from .experiments import EXPERIMENTS, command_line_options

    if a.name not in EXPERIMENTS:
        raise ValueError(f"experiment {a.name!r} is unknown: choose one of {', '.join(EXPERIMENTS)}")
    fn = EXPERIMENTS[a.name]
    given = {k: getattr(a, k) for k in command_line_options() if getattr(a, k, None) is not None}
    check = getattr(fn, "check_options", None)
    if check is None:
        if given:
            raise ValueError(f"--{next(iter(given)).replace('_', '-')} does not apply to experiment {a.name} "
                             f"(it takes no options)")
        kw = {}
    else:
        kw = check(**given)  # every option checked before anything is written
    if a.cpu_devices is None and getattr(fn, "shards_population", False):
        from .fit import default_cpu_devices

        n_cpu = default_cpu_devices()  # as `fit`: one JAX CPU device per core, unless already chosen
        if n_cpu is not None:
            import jax

            jax.config.update("jax_num_cpu_devices", n_cpu)
    out = _prepare_out(a.out if a.out is not None else os.path.join("out", a.name))
    summary = fn(out, **kw)
    verdict = summary.get("verdict")
    print(f"experiment {a.name}: {json.dumps(verdict) if verdict is not None else 'done'}; "
          f"wall {summary['wall_s']:.1f} s -> {out}")
    return 0


def _add_experiment_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("name", help="experiment name: paper-reduction, rumble-strips, paper-fit, paper-quarter-car, "
                                "contact-methods (descriptions in jaxtyre.experiments.DESCRIPTIONS)")
    from .experiments import command_line_options  # each experiment declares its own (OPTIONS)

    p.add_argument("--out", default=None, help="output folder (default out/NAME)")
    for name, (kind, text) in command_line_options().items():
        p.add_argument("--" + name.replace("_", "-"), dest=name, type=kind, default=None,
                       help=text.replace("%", "%%"))  # argparse formats help: a bare % is no format here
    p.add_argument("--cpu-devices", type=int, default=None,
                   help="JAX CPU devices for the experiments that shard a population (default: one per core)")


#: name -> (help, add-arguments function, run function). A new command adds one line.
COMMANDS = {
    "simulate": ("simulate one test; writes trace.csv, summary.json, trace.png (and trace.tdx with --tydex)",
                 _add_simulate_args, cmd_simulate),
    "modes": ("modal frequencies of the linearised model; writes modes.json", _add_modes_args, cmd_modes),
    "fit": ("identify parameters from measured tests; writes fitted.toml, history.csv, summary.json, fit.png",
            _add_fit_args, cmd_fit),
    "sensitivity": ("autodiff Jacobians, +50 %% study, ranking, reduction; writes sensitivity.csv, summary.json, "
                    "sensitivity.png", _add_sensitivity_args, cmd_sensitivity),
    "experiment": ("reproduce a seed figure/table; writes its CSV, PNG, summary.json", _add_experiment_args,
                   cmd_experiment),
}


#: Scenario fields -> the flags that set them. The library's errors name the field
#: (`speed_kmh = -10 must be ...`); the command line says the flag (`--speed = -10 ...`).
FIELD_FLAGS = {
    "speed_kmh": "--speed", "sample_rate": "--sample-rate", "t_obstacle": "--t-obstacle", "dt": "--dt",
    "load": "--load", "duration": "--duration", "segments": "--segments", "blocks": "--blocks", "crg_v": "--crg-v",
    "drum_radius": "--drum-radius",
}
#: String-valued fields: `tyre = 'x'` reads `--tyre 'x'`.
FIELD_FLAGS_TEXT = {"tyre": "--tyre", "road": "--road", "rig": "--rig", "model": "--model", "params_file": "--params",
                    "contact": "--contact"}


def as_flags(msg: str) -> str:
    """A library message with its field names (`name = value`) as this command line's flags."""
    import re

    msg = re.sub(r"(?<![\w.-])(" + "|".join(FIELD_FLAGS) + r") = ", lambda m: FIELD_FLAGS[m.group(1)] + " = ", msg)
    msg = re.sub(r"(?<![\w.-])(" + "|".join(FIELD_FLAGS_TEXT) + r") = ", lambda m: FIELD_FLAGS_TEXT[m.group(1)] + " ", msg)
    return re.sub(r"(?<![\w.-])params_file:", "--params:", msg)


def main(argv=None) -> int:
    from .cpu import configure

    configure()  # EQX_ON_ERROR=nan (the persistent cache), wide vectors: before JAX starts (jaxtyre/cpu.py)
    parser = _Parser(prog="jaxtyre", description="differentiable in-plane tyre simulator")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    for name, (help_text, add_args, _) in COMMANDS.items():
        add_args(sub.add_parser(name, help=help_text))
    a = parser.parse_args(argv)
    if a.command is None:
        parser.error(f"a command is required: {', '.join(COMMANDS)}")
    for k, v in vars(a).items():  # `--lr=--`: argparse hands a single-valued option an empty list
        if isinstance(v, list) and k not in ("measured", "validate"):
            parser.error(f"argument --{k.replace('_', '-')}: expected one value, got {v!r}")
    try:
        n_cpu = getattr(a, "cpu_devices", None)
        if n_cpu is not None:
            if n_cpu < 1:
                raise ValueError(f"--cpu-devices = {n_cpu} must be >= 1")
            import jax

            jax.config.update("jax_num_cpu_devices", n_cpu)  # before the backend starts
        if a.command == "fit":  # several processes: join them before the backend starts too
            from .distributed import initialize

            initialize(a.coordinator, a.num_processes, a.process_id)
        if a.command == "simulate" and argv is None:  # the process's entry point, not an in-process call
            from .cpu import one_thread

            one_thread()  # one run: latency-bound, one XLA thread (jaxtyre/cpu.py says why)
        _check_files(a)  # a file that is not there: said so, before any work
        if a.command in ("simulate", "modes", "fit", "sensitivity"):
            _resolve_load(a)  # no --load: the tyre's own nominal load
        _enable_compilation_cache()
        return _run(COMMANDS[a.command][2], a)
    except (ValueError, FileNotFoundError, IsADirectoryError, PermissionError) as e:
        msg = as_flags(" ".join(str(e).split()))
        sys.stderr.write(f"jaxtyre {a.command}: error: {msg}\n")
        return EXIT_BAD_INPUT
    except SimulationFailed as e:
        msg = " ".join(str(e).split())
        sys.stderr.write(f"jaxtyre {a.command}: simulation failed: {msg}\n")
        return EXIT_SIMULATION_FAILED


if __name__ == "__main__":
    sys.exit(main())
