"""`jaxtyre fit` as a function: measured tests in, fitted parameters and a report out.

Builds one `identify.Test` per measured file (its scenario from the common options
and its own `@key=value` options), runs the population search and the refinement
(Levenberg-Marquardt or Adam), evaluates the result exactly and estimates its uncertainty
(`jaxtyre.uncertainty`: the residual Jacobian at the result). No file is written here.

Compiled once each: the population evaluator (which also returns every member's
forces, so the start's loss and the report's traces need no compile of their own),
evosax's `ask` and `tell`, the refinement (Adam's step: smooth value, forward-mode
gradient and exact loss from one simulation; or the whole Levenberg-Marquardt solve) and
the residual Jacobian; the last two compile while the search runs.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from typing import Callable, Optional

import jax
import jax.numpy as jnp
import numpy as np

from . import features as feat
from .failure import check_trace
from . import distributed
from . import uncertainty as unc
from .identify import (
    PRECISIONS, REFINERS, Background, CompileAhead, Space, build_test, lm_solve, make_force_residuals,
    make_objective, make_residuals, member, population_evaluator, refine, refine_lm, refine_step,
    residual_jacobian, search
)
from .io.results import FolderLock
from .loss import DEFAULT_TAU_REL, nrmse
from .measurement import parse_measured_arg, read_measured
from .models import build, get_model
from .scenario import Scenario


@dataclasses.dataclass
class FitOptions:
    measured: tuple  # of "file.csv[@key=value,...]"
    scenario: Scenario  # common options (model, tyre, rig, road, speed, load, params)
    free: Optional[tuple] = None  # None: the model's default_free()
    bounds: Optional[dict] = None
    population: int = 256
    generations: int = 40
    refine_steps: int = 100  # at most this many refinement steps (0: no refinement)
    refine: str = "lm"  # "lm" (Levenberg-Marquardt), "adam" or "none" (`identify.REFINERS`; docs/identification.md)
    seed: int = 0
    algorithm: str = "cma-es"
    loss: str = "both"
    std0: float = 0.05
    lr: float = 3e-3
    n_starts: int = 4
    refine_patience: int = 10  # stop the refinement after this many steps without progress (0: never)
    validate: tuple = ()  # held-out tests "file.csv[@key=value,...]": simulated with the result, not fitted
    design: Optional[int] = None  # Latin-hypercube generations over the free geometry ratios (None: 2 if any)
    restart_after: int = 0  # restart the strategy after this many generations without progress (0: never)
    series: tuple = ()  # ((a, b), ...): free springs in series searched as series stiffness and ratio
    search_precision: str = "float64"  # "float32": the population search's solves in float32 (reports stay float64)
    refine_tol: float = 1e-3  # progress: the best smooth loss falls by this fraction
    tau_rel: float = DEFAULT_TAU_REL
    uncertainty: bool = True  # the linearised covariance at the result (`jaxtyre.uncertainty`)
    checkpoint: Optional[str] = None
    resume: bool = False
    progress: bool = True
    #: called (on process 0) once the input is checked, before anything is written: the CLI
    #: locks --out here (`io.results.FolderLock`); None: the checkpoint's folder is locked
    #: for the run when there is a checkpoint
    on_start: Optional[Callable[[], object]] = None


def default_cpu_devices() -> Optional[int]:
    """One XLA CPU device per core, unless the user chose (or it is too late to choose).

    None (leave JAX's default) when `XLA_FLAGS` sets `--xla_force_host_platform_device_count`,
    `JAX_NUM_CPU_DEVICES` is set, `jax_num_cpu_devices` was configured, JAX's backends have
    already started, or there is a single core. On an accelerator the CPU devices are
    unused, so the choice is harmless there. The fit's results are bitwise the same on
    any number of devices (`test_identify.py`).
    """
    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return None
    if os.environ.get("JAX_NUM_CPU_DEVICES"):
        return None
    try:
        if int(jax.config.jax_num_cpu_devices) > 0:
            return None
        from jax._src import xla_bridge

        if xla_bridge.backends_are_initialized():
            return None
    except Exception:  # a JAX without these internals: leave its default
        return None
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        n = os.cpu_count() or 1
    return n if n > 1 else None


MAX_POPULATION = 1_000_000  # members per generation (memory: every member's trace is kept for one step)
MAX_COUNT = 1_000_000  # generations, refinement steps, patience


def _positive_int(name, v, lo=1, hi=MAX_COUNT):
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ValueError(f"--{name} = {v!r} must be an integer in {lo} .. {hi}")
    return v


ROAD_OPTION_NAMES = ("height", "length", "bevel", "depth", "width", "period", "count")


def test_scenario(base: Scenario, t, own: dict, where: str) -> Scenario:
    """The scenario of one measured test: `base` with the test's own options (`own`, names as
    the command line's) and its duration and sample rate from its times `t` (s)."""
    t = np.asarray(t, dtype=float)
    rate = 1.0 / float(np.median(np.diff(t)))
    kw = {"speed_kmh": own.get("speed", base.speed_kmh), "load": own.get("load", base.load),
          "rig": own.get("rig", base.rig), "road": own.get("road", base.road),
          "duration": own.get("duration", float(t[-1])), "t_obstacle": own.get("t_obstacle", base.t_obstacle),
          "sample_rate": rate}
    road_opts = dict(base.road_options)
    road_opts.update({k: v for k, v in own.items() if k in ROAD_OPTION_NAMES})
    scn = dataclasses.replace(base, road_options=tuple(sorted(road_opts.items())), **kw)
    if scn.duration < float(t[-1]) - 1e-12:
        raise ValueError(f"{where}: duration {scn.duration:g} s is shorter than the measurement ({float(t[-1]):g} s)")
    return scn


def build_for_fit(scn: Scenario, free, bounds: Optional[dict] = None):
    """`build(scn)`, with the cams rebuilt inside the solve when `free` names any of them
    (the lengths `a_e`, `b_e`, `c_e`, `l_s` or the dimensionless `ellips_*`, `q_ra*` of
    `models.rigid_ring_ratios`).

    Their bounds come from `bounds` or the defaults (`rigid_ring_geometry.default_bounds`,
    `rigid_ring_ratios.default_bounds`), and the search space takes the same ones (the
    geometry window is sized for the largest cams they allow).
    """
    geometry = _fit_geometry(scn, free, bounds)
    return build(scn) if geometry is None else get_model(scn.model).build(scn, geometry=geometry)


def _fit_geometry(scn: Scenario, free, bounds: Optional[dict] = None) -> Optional[dict]:
    """The free parameters that reshape `scn`'s build, with their bounds (`AbstractTyreModel.fit_geometry`)."""
    return None if free is None else get_model(scn.model).fit_geometry(scn, free, bounds)


def _alike_key(scn: Scenario) -> Scenario:
    """What tests built alike share: the scenario but for speed and load."""
    return dataclasses.replace(scn, speed_kmh=0.0, load=0.0, max_speed_kmh=None)


def build_for_fit_alike(scns, free, bounds: Optional[dict] = None) -> list:
    """`build_for_fit` of each scenario, those that differ only in speed and load built alike
    (`AbstractTyreModel.build_alike`: one solver, so the fit solves them as one vmapped
    solve; `identify.make_objective`). Scenarios whose free cams' bounds differ (ratios at
    different loads) are built apart."""
    from .models import get_model

    scns = list(scns)
    out = [None] * len(scns)
    groups = {}
    for i, s in enumerate(scns):
        groups.setdefault(_alike_key(s), []).append(i)
    for idx in groups.values():
        geos = [_fit_geometry(scns[i], free, bounds) for i in idx]
        if len(idx) == 1 or any(g != geos[0] for g in geos):
            for i in idx:
                out[i] = build_for_fit(scns[i], free, bounds)
            continue
        for i, b in zip(idx, get_model(scns[idx[0]].model).build_alike([scns[i] for i in idx], geos[0])):
            out[i] = b
    return out


def build_tests(opts: FitOptions, args=None, flag: str = "--measured"):
    """One `identify.Test` per `args` (default `opts.measured`)."""
    tests, read = [], []
    for arg in opts.measured if args is None else args:
        path, own = parse_measured_arg(arg)
        data = read_measured(path)
        read.append((path, own, data, test_scenario(opts.scenario, data["t_s"], own, f"{flag} {arg}")))
    builts = build_for_fit_alike([r[3] for r in read], opts.free, opts.bounds)
    for (path, own, data, _), b in zip(read, builts):
        tests.append(build_test(path, b, data["t_s"], data["Fx_N"], data["Fz_N"], own.get("steady")))
    if not tests and args is None:
        raise ValueError("--measured: at least one measured test is needed")
    return tests


def validate(tests, space, u) -> list[dict]:
    """Held-out tests simulated with the fitted point `u` (each at its own load and speed, the
    geometry ratios rebuilt there): NRMSE of Fx and Fz against the measurement."""
    out = []
    for t in tests:
        p = space.to_params(jnp.asarray(u), t.built.params, t.built.scenario.load)
        fx, fz, ok = (np.asarray(x) for x in t.forces(p))
        tg = t.target
        out.append({"file": t.name, "speed_kmh": t.built.scenario.speed_kmh, "load_N": t.built.scenario.load,
                    "nrmse_Fx": nrmse(fx, tg.fx), "nrmse_Fz": nrmse(fz, tg.fz), "ok": bool(ok),
                    "steady_offset_N": {"Fx": t.offset[0], "Fz": t.offset[1]},
                    "nrmse_Fx_raw": nrmse(fx, np.asarray(tg.fx) - t.offset[0]),
                    "nrmse_Fz_raw": nrmse(fz, np.asarray(tg.fz) - t.offset[1])})
    return out


def run_fit(opts: FitOptions) -> dict:
    """Run the identification; returns everything the CLI writes (see cli.cmd_fit)."""
    t0 = time.perf_counter()
    check_counts(opts)
    tests = build_tests(opts)
    return fit_tests(tests, opts, t0, build_tests(opts, opts.validate, "--validate"))


def check_counts(opts: FitOptions) -> None:
    """The fit's numeric options, all checked before anything is built or written."""
    _positive_int("population", opts.population, 2, MAX_POPULATION)
    _positive_int("generations", opts.generations, 0)
    _positive_int("refine-steps", opts.refine_steps, 0)
    _positive_int("refine-patience", opts.refine_patience, 0)
    if opts.refine not in REFINERS:
        raise ValueError(f"--refine {opts.refine!r} is unknown: choose one of {', '.join(REFINERS)}")
    _positive_int("seed", opts.seed, 0, 2**32 - 1)
    if opts.design is not None:
        _positive_int("design", opts.design, 0, max(opts.generations, 0))
    _positive_int("restart-after", opts.restart_after, 0)
    _positive_int("refine-starts", opts.n_starts, 1, 1024)
    if isinstance(opts.std0, bool) or not isinstance(opts.std0, (int, float)) or not (math.isfinite(opts.std0)
                                                                                      and 0 < opts.std0 <= 1):
        raise ValueError(f"--std0 = {opts.std0!r} must be a number in (0, 1]")
    if isinstance(opts.lr, bool) or not isinstance(opts.lr, (int, float)) or not (math.isfinite(opts.lr) and opts.lr > 0):
        raise ValueError(f"--lr = {opts.lr!r} must be a finite number > 0")


def fit_tests(tests, opts: FitOptions, t0: Optional[float] = None, held_out=()) -> dict:
    """The identification over built tests (`identify.Test`s): search, refinement, report.

    Every test's `built` is a `model.Built` of one model; `opts.free` are checked by it
    (names the model lacks or removes are dropped when they are the defaults).
    """
    t0 = time.perf_counter() if t0 is None else t0
    model = tests[0].built.model
    base = tests[0].built.params
    free = model.fit_names(model.default_free() if opts.free is None else opts.free)
    geometry = model.free_geometry()
    # the cams may follow the dimensionless geometry at each test's load (the rigid ring's ratios)
    ratios = model.geometry_ratios(tests[0].built.scenario, base, geometry)
    space = Space.make(base, free, {**geometry, **(opts.bounds or {})} or None, check=model.check_free, ratios=ratios,
                       series=tuple(opts.series), bounds_of=model.default_bounds)
    if opts.search_precision not in PRECISIONS:
        raise ValueError(f"--search-precision {opts.search_precision!r} must be one of {', '.join(PRECISIONS)}")
    # one compiled evaluator for everything exact: it returns each member's forces too
    exact = make_objective(tests, space, base, opts.loss, with_forces=True)
    evaluate = population_evaluator(exact, opts.population)
    u0 = space.from_params(base)
    one = evaluate  # what reports a point: float64

    if opts.search_precision != "float64":  # the search in float32; start and result re-evaluated in float64
        evaluate = population_evaluator(make_objective(tests, space, base, opts.loss, with_forces=True,
                                                       precision=opts.search_precision), opts.population)
        one = population_evaluator(exact, evaluate.devices)

    def evaluate_one(u):
        """Exact float64 loss and forces of one point (the population all at u: no compile of its own)."""
        n = opts.population if one is evaluate else one.devices
        losses, forces = one(np.tile(np.asarray(u, float), (n, 1)))
        return float(np.asarray(losses)[0]), member(one, forces, 0)

    loss_initial, forces_initial = evaluate_one(u0)
    for t, (fx, fz, ok) in zip(tests, forces_initial):  # members may fail; the start may not
        check_trace(t.target.t, fx, fz, ok, f"{t.built.info_dict['solver']}, step {t.built.dt:g} s",
                    f"--measured {t.name} at the initial parameters")
    t_setup = time.perf_counter()
    meta = {"measured": list(opts.measured), "free": list(free), "loss": opts.loss, "model": opts.scenario.model,
            "tyre": opts.scenario.tyre, "generations_total": opts.generations,
            **({"series": [list(p) for p in opts.series]} if opts.series else {})}
    own_lock = None
    if opts.on_start is None and opts.checkpoint:  # the Python API: one run per checkpoint folder
        own_lock = FolderLock(os.path.dirname(os.path.abspath(opts.checkpoint)), "checkpoint folder",
                              (os.path.basename(opts.checkpoint),))
    # input is valid now: lock (and make) the output folder, on process 0 only
    distributed.on_main(opts.on_start if opts.on_start is not None else
                        (own_lock.acquire if own_lock is not None else (lambda: None)))
    try:
        return _search_refine_report(tests, opts, t0, t_setup, space, base, free, evaluate, evaluate_one, u0,
                                     loss_initial, forces_initial, meta, held_out)
    finally:
        if own_lock is not None:
            own_lock.release()


def _search_refine_report(tests, opts, t0, t_setup, space, base, free, evaluate, evaluate_one, u0, loss_initial,
                          forces_initial, meta, held_out=()):
    geo_dims = tuple(i for i, n in enumerate(space.names) if n in dict(space.ratios))
    design = (2 if geo_dims else 0) if opts.design is None else opts.design
    smooth, step = None, None
    method = "none" if opts.refine_steps == 0 else opts.refine
    one_shape = jax.ShapeDtypeStruct((space.dim,), jnp.result_type(float))
    if method == "adam":  # the refinement's step compiles while the search runs
        smooth = make_objective(tests, space, base, opts.loss, smooth_tau=opts.tau_rel, forward_mode=True,
                                with_exact=True, with_forces=True)
        starts_shape = jax.ShapeDtypeStruct((max(1, opts.n_starts), space.dim), jnp.result_type(float))
        step = CompileAhead(refine_step(smooth), starts_shape)
    elif method == "lm":  # Levenberg-Marquardt on the smooth loss's residuals, compiled while the search runs
        lm = lm_solve(make_residuals(tests, space, opts.loss, smooth_tau=opts.tau_rel), opts.refine_steps)
        step = CompileAhead(lm, one_shape)
    # so does the residual Jacobian the uncertainty is estimated from
    force_residuals = make_force_residuals(tests, space) if opts.uncertainty else None
    jac = CompileAhead(residual_jacobian(force_residuals), one_shape) if opts.uncertainty else None
    # the held-out tests' solves compile (a first solve at the start) while the search runs too
    # (with parameters made as `validate` makes them: the same types, so its call finds the compiled solve)
    warm = Background(lambda: [jax.block_until_ready(t.forces(space.to_params(jnp.asarray(u0), t.built.params,
                                                                              t.built.scenario.load)))
                               for t in held_out]) if held_out else None
    res = search(evaluate, u0, opts.population, opts.generations, opts.seed, opts.algorithm, opts.std0,
                 opts.checkpoint, opts.resume, meta, opts.progress, design=min(design, opts.generations),
                 design_dims=geo_dims or None, stall=opts.restart_after)
    t_search = time.perf_counter()
    u_best, loss_best, forces_best = res.best_u, res.best_loss, res.best_aux
    if opts.search_precision != "float64":  # the report and the refinement's start in float64
        loss_best, forces_best = evaluate_one(u_best)
    loss_search = float(loss_best)
    if loss_best >= loss_initial:
        u_best, loss_best, forces_best = u0, loss_initial, forces_initial
    refined = None
    if method == "lm":
        refined = refine_lm(step.result(), evaluate_one, u_best)
    elif method == "adam":
        _positive_int("refine-patience", opts.refine_patience, 0)
        # the best member and the next best distinct draws are the starts (one vmapped call)
        starts = np.stack([u_best] + [np.clip(u_best + 0.01 * np.random.default_rng(opts.seed + k).standard_normal(len(u_best)), 0, 1)
                                      for k in range(1, opts.n_starts)])
        refined = refine(smooth, None, starts, opts.refine_steps, opts.lr, opts.progress,
                         patience=opts.refine_patience, tol=opts.refine_tol, step=step.result())
    if refined is not None and distributed.process_count() > 1:  # replicated on every process; process 0's decides
        u_r, loss_r = distributed.broadcast((np.asarray(refined.u), np.asarray(refined.loss)))
        refined = dataclasses.replace(refined, u=np.asarray(u_r), loss=float(loss_r))
    t_refine = time.perf_counter()
    u_final, loss_final, forces_final = u_best, loss_best, forces_best
    # kept only if it beats the search (by more than rounding: its first iterate is the search's best)
    if refined is not None and refined.loss < loss_best * (1.0 - 1e-12):
        u_final, loss_final, forces_final = refined.u, refined.loss, refined.aux
    if forces_final is None:  # a finished search resumed: its best member's forces were not kept
        _, forces_final = evaluate_one(u_final)
    # plain floats, on the first test's tyre at its load
    p_final = jax.tree_util.tree_map(float, space.to_params(u_final, base, tests[0].built.scenario.load))
    geometry_final = {n: float(v) for n, v in space.geometry(u_final).items()}

    per_test = []
    for t, (fx, fz, ok), (fx0, fz0, _) in zip(tests, forces_final, forces_initial):
        tg = t.target
        v_m, tm = feat.exact_features(tg.t, tg.fx, tg.fz, tg.windows)
        v_f, tf = feat.exact_features(tg.t, fx, fz, tg.windows)
        per_test.append({
            "file": t.name, "speed_kmh": t.built.scenario.speed_kmh, "load_N": t.built.scenario.load,
            "features_measured": feat.as_dict(v_m, tm), "features_fitted": feat.as_dict(v_f, tf),
            "nrmse_Fx": nrmse(fx, tg.fx), "nrmse_Fz": nrmse(fz, tg.fz),
            "nrmse_Fx_initial": nrmse(fx0, tg.fx), "nrmse_Fz_initial": nrmse(fz0, tg.fz),
            "steady_offset_N": {"Fx": t.offset[0], "Fz": t.offset[1]},
            "nrmse_Fx_raw": nrmse(fx, np.asarray(tg.fx) - t.offset[0]),
            "nrmse_Fz_raw": nrmse(fz, np.asarray(tg.fz) - t.offset[1]),
            "ok": bool(ok),
            "trace": {"t_s": np.asarray(tg.t), "Fx_meas": np.asarray(tg.fx), "Fz_meas": np.asarray(tg.fz),
                      "Fx_fit": np.asarray(fx), "Fz_fit": np.asarray(fz)},
        })
    if warm is not None:
        warm.result()
    validation = validate(held_out, space, u_final)
    t_unc = time.perf_counter()
    uncertainty, uncertainty_error = None, None
    if jac is not None:
        try:  # a fit stands without its intervals (a failed solve at the result, too few samples)
            uncertainty = uncertainty_at(space, u_final, jac.result(), force_residuals)
        except ValueError as e:
            uncertainty_error = str(e)
    if uncertainty is not None:
        for i, t in enumerate(per_test):  # the noise groups: (test, Fx), (test, Fz), test after test
            nx, nz = uncertainty["noise"][2 * i:2 * i + 2]
            t["noise_sigma_N"] = {"Fx": nx["sigma"], "Fz": nz["sigma"]}
    wall = time.perf_counter() - t0
    return {
        "params": p_final, "geometry": geometry_final, "free": free, "space": space, "base": base,
        "history": res.history, "refine_history": refined.history if refined else [],
        "tests": per_test, "uncertainty": uncertainty,
        "summary": {
            "loss_initial": loss_initial, "loss_search": loss_search,
            "search_precision": opts.search_precision,
            **({"loss_search_in_search_precision": float(res.best_loss)} if opts.search_precision != "float64" else {}),
            "loss_refined": refined.loss if refined else None, "loss_final": loss_final,
            "refinement_gain": (loss_search - loss_final) / loss_search if refined and loss_search > 0 else 0.0,
            "evaluations": res.evaluations + (refined.evaluations if refined else 0),
            "population": opts.population, "generations": opts.generations, "refine_steps": opts.refine_steps,
            "refine": method,
            "algorithm": opts.algorithm, "loss": opts.loss, "tau_rel": opts.tau_rel, "seed": opts.seed,
            "design_generations": design, "restart_after": opts.restart_after, "std0": opts.std0,
            "series": [list(p) for p in opts.series],
            "free": list(free), "devices": evaluate.devices, "processes": distributed.process_count(),
            "refine_stopped_at": refined.stopped_at if refined else None,
            "fitted": {n: float(geometry_final[n]) if n in geometry_final else float(getattr(p_final, n)) for n in free},
            "initial": {n: float(dict(space.ratios)[n]) if n in dict(space.ratios) else float(getattr(base, n))
                        for n in free},
            "geometry": geometry_final or None,
            "validation": validation,
            **uncertainty_report(uncertainty),
            **({"uncertainty_error": uncertainty_error} if uncertainty_error else {}),
            "setup_s": t_setup - t0, "search_s": t_search - t_setup, "refine_s": t_refine - t_search,
            "uncertainty_s": time.perf_counter() - t_unc if uncertainty is not None else 0.0, "wall_s": wall,
        },
    }


#: u is kept this far inside [0, 1] where the Jacobian is taken (the clip at the bounds has half a slope there)
JACOBIAN_EDGE = 1e-9


def uncertainty_at(space: Space, u, jacobian, residuals) -> dict:
    """`uncertainty.summarise` at the fitted point `u`: `jacobian` is
    `identify.residual_jacobian(residuals)` (compiled or not), `residuals` the
    `identify.make_force_residuals` it differentiates; x = ln theta (theta for a linear
    coordinate) and dx/du from the space itself, so series pairs and geometry ratios come out
    in ln-parameter terms too."""
    u = np.asarray(u, dtype=float)
    ue = jnp.asarray(np.clip(u, JACOBIAN_EDGE, 1.0 - JACOBIAN_EDGE))
    r, J, ok = jacobian(ue)
    if not bool(ok):
        raise ValueError("uncertainty: the solve failed at the fitted parameters")
    lin = np.array(space.linear if space.linear else (False,) * space.dim, dtype=bool)

    def x(v):
        vals = space.values(v)
        a = jnp.stack([vals[n] for n in space.names])
        return jnp.where(lin, a, jnp.log(jnp.where(lin, 1.0, a)))

    T = np.asarray(jax.jacfwd(x)(ue))
    values = np.asarray(jnp.stack(list(space.values(ue).values())))
    return unc.summarise(np.asarray(J), np.asarray(r), residuals.groups, space.names, values, u, T, lin,
                         residuals.group_names)


def uncertainty_report(u: Optional[dict]) -> dict:
    """The summary.json keys of `uncertainty_at`'s result: `uncertainty` ({name: value, std_log,
    ci95, identifiable, at_bound, bound, determined, linear}), `correlation`, `free_directions` and
    `uncertainty_method` (the rules, the noise per test and channel, the singular values)."""
    if u is None:
        return {}
    keep = ("value", "std_log", "ci95", "identifiable", "at_bound", "bound", "determined", "linear")
    return {"uncertainty": {n: {k: e[k] for k in keep} for n, e in u["parameters"].items()},
            "correlation": u["correlation"], "free_directions": u["free_directions"],
            "uncertainty_method": {**u["method"], "noise": u["noise"], "singular_values": u["singular_values"]}}


# ----------------------------------------------------------------------------- the Python API

@dataclasses.dataclass(frozen=True, eq=False)
class FitResult:
    """What `fit` found: `params` (the fitted pytree), `loss` (exact, final), `loss_initial`,
    `history` (one dict per generation and refinement step: phase 0 search / 1 refinement,
    step, best_loss, mean_loss, diverged, wall_s), `free`, `summary` (as the CLI's
    summary.json) and `tests` (per test: features, NRMSE, traces).

    The uncertainty at the result (`jaxtyre.uncertainty`; None when it could not be had, see
    `summary["uncertainty_error"]`): `std_log` {name: std of ln value (inf: not determined)},
    `ci95` {name: (lower, upper) or None}, `identifiable` {name: bool}, `correlation` (p x p,
    in `free`'s order; nan where a parameter is not determined), `free_directions` (dicts:
    `text`, `combination`, `std_log`, `undetermined`)."""

    params: object
    loss: float
    loss_initial: float
    history: list
    free: tuple
    summary: dict
    tests: list
    geometry: Optional[dict] = None  # the six dimensionless geometry ratios, when the fit used them
    std_log: Optional[dict] = None
    ci95: Optional[dict] = None
    identifiable: Optional[dict] = None
    correlation: Optional[np.ndarray] = None
    free_directions: Optional[list] = None


def fit(b, measurements, free=None, population: int = 64, generations: int = 20, refine_steps: int = 50,
        seed: int = 0, *, refine: str = "lm", loss: str = "both", bounds: Optional[dict] = None,
        algorithm: str = "cma-es",
        lr: float = 3e-3, refine_patience: int = 10, checkpoint: Optional[str] = None, resume: bool = False,
        progress: bool = False, design: Optional[int] = None, restart_after: int = 0, std0: float = 0.05,
        series: tuple = ()) -> FitResult:
    r"""Identify `free` parameters of the built test `b`'s model from `measurements`.

    Each `jaxtyre.Measurement` is simulated with `b`'s scenario at its own speed, load and
    options (`b` itself where they agree), over its duration and sample rate. The search
    (evosax CMA-ES or GA, `population` x `generations`, vmapped and sharded over the JAX
    devices) runs in normalised log coordinates (`series` pairs of springs as series stiffness and
    ratio, `identify.Space`); at most `refine_steps` of the `refine` refinement on the smoothed
    loss follow ("lm": Levenberg-Marquardt on its residuals, optimistix; "adam": Adam, optax;
    "none"), and the uncertainty at the result (`FitResult.std_log`, ...; `jaxtyre.uncertainty`). `free` defaults to the model's `default_free()`. Same engine as
    `jaxtyre fit` (see `docs/identification.md`); the result is bitwise reproducible for a seed.
    """
    from .identify import build_test
    from .measurement import Measurement

    t0 = time.perf_counter()
    measurements = list(measurements)
    if not measurements:
        raise ValueError("measurements: at least one Measurement is needed")
    scns, owns = [], []
    for i, m in enumerate(measurements):
        if not isinstance(m, Measurement):
            raise ValueError(f"measurements[{i}] is a {type(m).__name__}, not a jaxtyre.Measurement")
        own = dict(m.options)
        if m.speed_kmh is not None:
            own["speed"] = m.speed_kmh
        if m.load is not None:
            own["load"] = m.load
        scns.append(test_scenario(b.scenario, m.t, own, f"measurements[{i}] ({m.name})"))
        owns.append(own)
    unknown_to_b = set(free or ()) - set(b.model.param_names())  # e.g. cams b was built without
    names = tuple(free) if free is not None else b.model.default_free()
    # `b` itself where a test is its scenario; the others (several speeds and loads) built alike
    same = [s == b.scenario and not unknown_to_b for s in scns]
    others = iter(build_for_fit_alike([s for s, x in zip(scns, same) if not x], names, bounds))
    builts = [b if x else next(others) for x in same]
    tests = [build_test(m.name, bm, m.t, m.Fx, m.Fz, own.get("steady"))
             for m, bm, own in zip(measurements, builts, owns)]
    free = tuple(b.model.default_free() if free is None else free)
    opts = FitOptions(measured=tuple(m.name for m in measurements), scenario=b.scenario, free=free, bounds=bounds,
                      population=population, generations=generations, refine_steps=refine_steps, seed=seed,
                      refine=refine,
                      algorithm=algorithm, loss=loss, lr=lr, refine_patience=refine_patience,
                      checkpoint=checkpoint, resume=resume, progress=progress, design=design,
                      restart_after=restart_after, std0=std0, series=tuple(series))
    check_counts(opts)
    r = fit_tests(tests, opts, t0)
    rows = [dict(phase=0, step=int(g), best_loss=float(best), mean_loss=float(mean), diverged=int(div), wall_s=float(w))
            for g, best, mean, div, w in r["history"]]
    rows += [dict(phase=1, step=int(k), best_loss=float(best), mean_loss=float("nan"), diverged=0, wall_s=float("nan"))
             for k, best in r["refine_history"]]
    s = r["summary"]
    u = r["uncertainty"]
    extra = {}
    if u is not None:
        ps = u["parameters"]
        extra = dict(std_log={n: math.inf if e["std_log"] is None else e["std_log"] for n, e in ps.items()},
                     ci95={n: None if e["ci95"] is None else tuple(e["ci95"]) for n, e in ps.items()},
                     identifiable={n: e["identifiable"] for n, e in ps.items()},
                     correlation=np.array([[np.nan if c is None else c for c in row]
                                           for row in u["correlation"]["matrix"]], dtype=float),
                     free_directions=list(u["free_directions"]))
    return FitResult(r["params"], float(s["loss_final"]), float(s["loss_initial"]), rows, tuple(r["free"]), s,
                     r["tests"], r["geometry"] or None, **extra)
