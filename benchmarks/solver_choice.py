"""Which integration scheme should jaxtyre use by default?  A CPU benchmark.

Scenario: `Scenario()` defaults (RRT10, frey_ps2, fixed axle, default cleat,
10 km/h, 5778 N, 0.5 s, 2000 Hz output).

1. Reference: adaptive Tsit5, `Solver(kind="adaptive", rtol=1e-10, atol=1e-12, dt=1e-6)`
   through `make_simulator`; its own uncertainty is estimated against Tsit5 at
   rtol 1e-11 and Dopri8 at rtol 1e-10 (local replicas of the diffeqsolve call).
2. Variants: fixed-step Tsit5 at several dt, adaptive Tsit5 + PID at several rtol
   (atol = ATOL_OVER_RTOL * rtol, see below). For each: peak-feature error against
   the reference, Fz-trace error, stability, compile time, wall time single and under
   `jax.jit(jax.vmap(run, in_axes=(0, None, None)))` over populations whose ten
   couplings are drawn log-uniformly in [0.7, 1.3] x frey_ps2 (fixed key). For
   adaptive solves the step counts come from a local replica of `make_simulator`'s
   diffeqsolve call that also returns `sol.stats` (jaxtyre/ is not modified).
3. Stiffness robustness: the largest stable fixed dt for frey_ps2 and for a stiff
   member with k_vr and k_contact at 10x frey's (bisection in log dt, traced dt); and
   every variant on a mixed population (the smallest population with member 0
   replaced by that stiff member): does it stay stable and accurate, what does it cost.
4. Writes benchmarks/results/solver_choice-<UTC timestamp>.json and prints a
   Markdown table.

Run:  .venv/bin/python benchmarks/solver_choice.py            (about 6-9 min on 2 cores)
      .venv/bin/python benchmarks/solver_choice.py --pops 16 64 --repeats 2   (quicker)

atol: the PID controller's error norm is an RMS over the 16 state components,
scaled by atol + rtol |y|. Deflection states (ring offset dx, twist phi, tread
deflection) are ~1e-3 m or rad, velocities ~0.1-1 m/s, spins ~8 rad/s, and z_b is
an absolute height ~0.34 m. We choose atol = 1e-3 * rtol, so the absolute part
matches rtol for the ~1e-3 deflection states (rtol * 1e-2 would make them 10x
looser than the velocities); the smallest states (u ~1e-4 m, bristle s ~2e-5 m)
are then held to ~1e-3 * rtol m absolute, i.e. < 0.02 N of bristle force at rtol
1e-6. A small atol sensitivity study at rtol = 1e-6 is recorded as well.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import sys
import time

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

import jaxtyre.cpu  # noqa: E402

jaxtyre.cpu.configure()  # the command line's settings (jaxtyre/cpu.py), before JAX starts

import jaxtyre  # noqa: F401  (enables float64)
from jaxtyre.models.rigid_ring.params import COUPLING_NAMES
from jaxtyre.scenario import Scenario
from jaxtyre.models import build
from jaxtyre.models.rigid_ring.simulate import Solver, _outputs, make_simulator
from jaxtyre.trace import sample_times

FIXED_DTS = (1.25e-5, 2.5e-5, 5e-5, 1e-4, 1.5e-4, 2e-4)
ADAPTIVE_RTOLS = (1e-4, 1e-6, 1e-8)
ATOL_OVER_RTOL = 1e-3  # m-ish, see the module docstring
REF_SOLVER = Solver(kind="adaptive", rtol=1e-10, atol=1e-12, dt=1e-6)
SPREAD = 0.30  # couplings drawn log-uniformly in [1 - SPREAD, 1 + SPREAD] x nominal
KEY = 20240601
ACC_TOL = 1e-3  # 0.1 % on peak features: the accuracy requirement for the default


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------

def loadavg():
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def features(fz, fx):
    """Peak features of one trace (numpy 1-D) or of a batch (numpy 2-D, per row)."""
    fz, fx = np.asarray(fz), np.asarray(fx)
    return np.stack([fz.max(-1), fx.min(-1), fx.max(-1)], axis=-1)  # (..., 3)


def feat_err(f, f_ref):
    """Largest relative error of the three peak features (per member if batched)."""
    return np.max(np.abs(f - f_ref) / np.abs(f_ref), axis=-1)


def trace_err(fz, fz_ref):
    """max |Fz - Fz_ref| / (max Fz_ref - min Fz_ref) (per member if batched)."""
    fz, fz_ref = np.asarray(fz), np.asarray(fz_ref)
    return np.max(np.abs(fz - fz_ref), axis=-1) / np.ptp(fz_ref, axis=-1)


def nan_to_inf(x):
    x = np.asarray(x, dtype=float)
    return np.where(np.isfinite(x), x, np.inf)


def num(x):
    """JSON-safe float."""
    x = float(x)
    return x if math.isfinite(x) else None


def time_compiled(compiled, args, repeats, warm_up=True):
    """One warm-up call, then the best of `repeats` timed calls."""
    if warm_up:
        jax.block_until_ready(compiled(*args))
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)
    return out, min(times), times


def compile_and_time(fn, args, repeats):
    """AOT-compile `fn` (jitted) on args, then `time_compiled`. Returns the compiled object too."""
    t0 = time.perf_counter()
    compiled = fn.lower(*args).compile()
    t_compile = time.perf_counter() - t0
    out, best, times = time_compiled(compiled, args, repeats)
    return out, t_compile, best, times, compiled


def make_local(b, solver_obj, controller, dt0, max_steps, traced_dt=False):
    """Replica of `make_simulator`'s run that also returns `sol.stats`.

    Same diffeqsolve call (flat state vector, SaveAt(ts), throw=False); `solver_obj`
    and `controller` are diffrax objects. With `traced_dt`, `run(p, qc, road, dt)` takes
    the (fixed) step as a traced argument so one compile serves a dt scan.
    """
    rig, cfg, duration = b.rig, b.model.couplings, b.scenario.duration
    ts = sample_times(duration, b.scenario.sample_rate)

    def run(p, qc, road, dt=dt0):
        p = cfg.apply(p)
        y0, setup = rig.initial(p, qc)
        y0_flat, unravel = ravel_pytree(y0)

        def vector_field(t, v, args):
            p_, road_, setup_, qc_ = args
            dy, _ = rig.rhs(t, unravel(v), p_, cfg, road_, setup_, qc_)
            return ravel_pytree(dy)[0]

        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(vector_field), solver_obj, 0.0, duration, dt, y0_flat,
            args=(p, road, setup, qc), saveat=diffrax.SaveAt(ts=ts),
            stepsize_controller=controller, max_steps=max_steps, throw=False,
        )
        ys = jax.vmap(unravel)(sol.ys)
        tr = _outputs(rig, cfg, p, qc, road, setup, ts, ys, sol.result == diffrax.RESULTS.successful)
        stats = {k: sol.stats[k] for k in ("num_steps", "num_accepted_steps", "num_rejected_steps")}
        return tr, stats

    if traced_dt:
        return run
    return lambda p, qc, road: run(p, qc, road)


def population(p, n, key):
    """`n` members: the ten couplings log-uniform in [1-SPREAD, 1+SPREAD] x nominal."""
    lo, hi = math.log(1 - SPREAD), math.log(1 + SPREAD)
    factors = jnp.exp(jax.random.uniform(key, (n, len(COUPLING_NAMES)), minval=lo, maxval=hi))
    idx = {name: i for i, name in enumerate(COUPLING_NAMES)}

    def leaf(path, x):
        name = path[-1].name
        x = jnp.broadcast_to(jnp.asarray(x, dtype=float), (n,))
        return x * factors[:, idx[name]] if name in idx else x

    return jax.tree_util.tree_map_with_path(leaf, p), np.asarray(factors)


def take(P, n):
    return jax.tree_util.tree_map(lambda x: x[:n], P)


def g3(x):
    return "none" if x is None else f"{x:.3g}"


def variant_label(v):
    if v["kind"] == "fixed":
        return f"fixed Tsit5 dt={v['dt']:g}"
    return f"adaptive Tsit5 PID rtol={v['rtol']:g} atol={v['atol']:g}"


# ---------------------------------------------------------------------------
# stiffness scan
# ---------------------------------------------------------------------------

def stability_scan(b, p, ref_fz, ref_feat, dt_lo=2.5e-5, dt_hi=1e-3, iters=10):
    """Largest fixed dt that stays stable (and that meets ACC_TOL), by bisection in log dt.

    stable: the solve finished, Fz and Fx are finite and max |Fz - Fz_ref| is below the
    reference's Fz range (an unstable Tsit5 step blows up, so this is not a fine line).
    """
    dt_min = min(dt_lo, *FIXED_DTS)
    run = jax.jit(make_local(b, diffrax.Tsit5(), diffrax.ConstantStepSize(), dt_min,
                             int(b.scenario.duration / dt_min) + 10, traced_dt=True))
    cache = {}

    def probe(dt):
        if dt not in cache:
            tr, _ = run(p, None, b.road, jnp.asarray(dt))
            fz, fx = np.asarray(tr.Fz), np.asarray(tr.Fx)
            ok = bool(tr.ok) and bool(np.all(np.isfinite(fz))) and bool(np.all(np.isfinite(fx)))
            te = float(trace_err(fz, ref_fz)) if ok else math.inf
            fe = float(feat_err(features(fz, fx), ref_feat)) if ok else math.inf
            cache[dt] = {"dt": dt, "finite": ok, "stable": bool(ok and te < 1.0), "feat_err": fe, "trace_err": te}
        return cache[dt]

    grid = sorted(set(FIXED_DTS) | {7.5e-5, 2.5e-4, 3e-4, 4e-4})
    grid_res = [probe(dt) for dt in grid]

    def bisect(pred):
        lo, hi = dt_lo, dt_hi
        if not pred(probe(lo)):
            return None
        if pred(probe(hi)):
            return hi
        for _ in range(iters):
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if pred(probe(mid)) else (lo, mid)
        return lo

    dt_stable = bisect(lambda r: r["stable"])
    dt_acc = bisect(lambda r: r["feat_err"] <= ACC_TOL)
    # monotonicity check on the grid: any stable dt above the first unstable one?
    first_bad = next((r["dt"] for r in grid_res if not r["stable"]), None)
    nonmono = [r["dt"] for r in grid_res if first_bad is not None and r["dt"] > first_bad and r["stable"]]
    return {
        "largest_stable_dt": dt_stable,
        "largest_dt_peak_err_le_0.1pct": dt_acc,
        "grid": [{k: (num(v) if isinstance(v, float) else v) for k, v in r.items()} for r in grid_res],
        "stable_again_above_first_unstable": nonmono,
    }


# ---------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------

def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pops", type=int, nargs="+", default=[64, 256], help="population sizes for vmap")
    ap.add_argument("--repeats", type=int, default=3, help="timed calls after the warm-up (best is kept)")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results"))
    ap.add_argument("--skip-stiff", action="store_true")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    pops = sorted(args.pops)

    scn = Scenario()
    b = build(scn)
    p = b.params
    meta = {
        "utc": stamp, "jax": jax.__version__, "diffrax": diffrax.__version__,
        "python": sys.version.split()[0], "platform": platform.platform(),
        "processor": platform.processor(), "cpu_count": os.cpu_count(),
        "cpu_affinity": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "jax_devices": [str(d) for d in jax.devices()], "x64": bool(jax.config.jax_enable_x64),
        "loadavg_start": loadavg(),
        "scenario": {k: getattr(scn, k) for k in ("model", "tyre", "rig", "road", "speed_kmh", "load",
                                                   "duration", "sample_rate")},
        "population": {"sizes": pops, "spread": f"log-uniform in [{1 - SPREAD}, {1 + SPREAD}] x frey_ps2",
                       "couplings": list(COUPLING_NAMES), "key": KEY,
                       "nesting": "the smaller populations are the first members of the largest"},
        "timing": f"AOT compile (lower+compile), 1 warm-up call, best of {args.repeats}",
        "stable": "finite and max|Fz - Fz_ref| < Fz_ref range (Trace.ok alone misses finite blow-ups)",
        "atol_rule": f"atol = {ATOL_OVER_RTOL:g} * rtol",
    }
    print(f"# solver_choice  jax {jax.__version__}  diffrax {diffrax.__version__}  "
          f"cpus {os.cpu_count()}  load {meta['loadavg_start']}", flush=True)

    P_all, factors = population(p, pops[-1], jax.random.PRNGKey(KEY))
    meta["population"]["factor_min"] = float(factors.min())
    meta["population"]["factor_max"] = float(factors.max())

    # ---- 1. reference -------------------------------------------------------
    ref_run = make_simulator(b.rig, b.model.couplings, scn.duration, scn.sample_rate, REF_SOLVER)
    tr_ref, ref_compile, ref_wall, _, _ = compile_and_time(jax.jit(ref_run), (p, None, b.road), 1)
    ref_fz, ref_fx = np.asarray(tr_ref.Fz), np.asarray(tr_ref.Fx)
    ref_feat = features(ref_fz, ref_fx)
    ref_t = np.asarray(tr_ref.t)
    loc = jax.jit(make_local(b, diffrax.Tsit5(), diffrax.PIDController(rtol=REF_SOLVER.rtol, atol=REF_SOLVER.atol),
                             REF_SOLVER.dt, REF_SOLVER.max_steps))
    tr_loc, st_ref = loc(p, None, b.road)
    replica_identical = bool(np.array_equal(np.asarray(tr_loc.Fz), ref_fz) and np.array_equal(np.asarray(tr_loc.Fx), ref_fx))
    checks = {}
    for name, solver_obj, rtol, atol in (("tsit5_rtol1e-11", diffrax.Tsit5(), 1e-11, 1e-13),
                                         ("dopri8_rtol1e-10", diffrax.Dopri8(), 1e-10, 1e-12)):
        f = jax.jit(make_local(b, solver_obj, diffrax.PIDController(rtol=rtol, atol=atol), 1e-6, REF_SOLVER.max_steps))
        tr_c, st_c = f(p, None, b.road)
        fc = features(tr_c.Fz, tr_c.Fx)
        checks[name] = {"feat_err_vs_ref": float(feat_err(fc, ref_feat)),
                        "fz_trace_err_vs_ref": float(trace_err(tr_c.Fz, ref_fz)),
                        "num_steps": int(st_c["num_steps"])}
    reference = {
        "solver": "adaptive Tsit5 PID rtol=1e-10 atol=1e-12 dt0=1e-6 (make_simulator)",
        "ok": bool(tr_ref.ok), "Fz_static_N": float(ref_fz[0]),
        "Fz_max_N": float(ref_feat[0]), "t_Fz_max_s": float(ref_t[np.argmax(ref_fz)]),
        "Fx_min_N": float(ref_feat[1]), "t_Fx_min_s": float(ref_t[np.argmin(ref_fx)]),
        "Fx_max_N": float(ref_feat[2]), "t_Fx_max_s": float(ref_t[np.argmax(ref_fx)]),
        "Fz_range_N": float(np.ptp(ref_fz)),
        "num_steps": int(st_ref["num_steps"]), "num_accepted_steps": int(st_ref["num_accepted_steps"]),
        "num_rejected_steps": int(st_ref["num_rejected_steps"]),
        "compile_s": ref_compile, "wall_s": ref_wall, "local_replica_identical": replica_identical,
        "cross_checks": checks,
    }
    print(f"reference: Fz_max {ref_feat[0]:.4f} N  Fx_min {ref_feat[1]:.4f} N  Fx_max {ref_feat[2]:.4f} N  "
          f"steps {reference['num_steps']}  checks {checks}", flush=True)

    # population reference (same tight adaptive solve, vmapped) for the population errors
    ref_v = jax.jit(jax.vmap(ref_run, in_axes=(0, None, None)))
    t0 = time.perf_counter()
    tr_pref = jax.block_until_ready(ref_v(P_all, None, b.road))
    pop_ref = {"wall_incl_compile_s": time.perf_counter() - t0, "all_ok": bool(np.all(tr_pref.ok))}
    pref_fz = np.asarray(tr_pref.Fz)
    pref_feat = features(pref_fz, tr_pref.Fx)
    reference["population"] = pop_ref
    print(f"population reference ({pops[-1]} members): {pop_ref}", flush=True)

    # the stiff member (k_vr, k_contact 10x) and its own tight reference
    p_stiff = p.replace(k_vr=10 * p.k_vr, k_contact=10 * p.k_contact)
    tight = jax.jit(make_local(b, diffrax.Tsit5(), diffrax.PIDController(rtol=1e-10, atol=1e-12),
                               1e-6, REF_SOLVER.max_steps))
    tr_s, st_s = tight(p_stiff, None, b.road)
    stiff_ref_fz = np.asarray(tr_s.Fz)
    stiff_ref_feat = features(stiff_ref_fz, tr_s.Fx)
    stiff_ref = {"ok": bool(tr_s.ok), "Fz_max_N": float(stiff_ref_feat[0]), "Fx_min_N": float(stiff_ref_feat[1]),
                 "Fx_max_N": float(stiff_ref_feat[2]), "num_steps": int(st_s["num_steps"])}
    # mixed population: the smallest population with member 0 replaced by the stiff member
    n_mix = pops[0]
    P_mix = jax.tree_util.tree_map(lambda x, y: x.at[0].set(y), take(P_all, n_mix), p_stiff)

    # ---- 2. variants --------------------------------------------------------
    variants = [{"kind": "fixed", "dt": dt} for dt in FIXED_DTS]
    variants += [{"kind": "adaptive", "rtol": r, "atol": ATOL_OVER_RTOL * r} for r in ADAPTIVE_RTOLS]
    results = []
    for v in variants:
        tv = time.perf_counter()
        if v["kind"] == "fixed":
            solver = Solver(kind="fixed", dt=v["dt"])
        else:
            solver = Solver(kind="adaptive", rtol=v["rtol"], atol=v["atol"], dt=REF_SOLVER.dt)
        run = make_simulator(b.rig, b.model.couplings, scn.duration, scn.sample_rate, solver)
        res = {"label": variant_label(v), **v, "loadavg_before": loadavg()}

        tr, c_s, w_s, all_s, _ = compile_and_time(jax.jit(run), (p, None, b.road), args.repeats)
        fz, fx = np.asarray(tr.Fz), np.asarray(tr.Fx)
        finite = bool(tr.ok) and bool(np.all(np.isfinite(fz)) and np.all(np.isfinite(fx)))
        f = features(fz, fx)
        # stable: finite AND max |Fz - Fz_ref| below the reference's Fz range (a blown-up
        # Tsit5 solve can stay finite for 0.5 s, and Trace.ok only checks finiteness)
        stable = finite and float(nan_to_inf(trace_err(fz, ref_fz))) < 1.0
        res["single"] = {
            "ok": stable, "finite": finite, "Fz_max_N": num(f[0]), "Fx_min_N": num(f[1]), "Fx_max_N": num(f[2]),
            "feat_err": num(nan_to_inf(feat_err(f, ref_feat))),
            "feat_err_each": [num(x) for x in nan_to_inf(np.abs(f - ref_feat) / np.abs(ref_feat))],
            "fz_trace_err": num(nan_to_inf(trace_err(fz, ref_fz))),
            "compile_s": c_s, "wall_s": w_s, "wall_all_s": all_s,
        }
        if v["kind"] == "fixed":
            res["single"]["num_steps"] = int(math.ceil(scn.duration / v["dt"] - 1e-9))
        else:
            ctrl = diffrax.PIDController(rtol=v["rtol"], atol=v["atol"])
            loc = jax.jit(make_local(b, diffrax.Tsit5(), ctrl, REF_SOLVER.dt, solver.max_steps))
            tr_l, st = loc(p, None, b.road)
            res["single"].update({k: int(x) for k, x in st.items()})
            res["single"]["local_replica_identical"] = bool(np.array_equal(np.asarray(tr_l.Fz), fz))

        if v["kind"] == "fixed":
            fv = jax.jit(jax.vmap(run, in_axes=(0, None, None)))
        else:
            # the local replica (the same diffeqsolve call, verified identical above) also
            # returns the per-member step counts, so one compile serves timing and stats
            fv = jax.jit(jax.vmap(make_local(b, diffrax.Tsit5(), ctrl, REF_SOLVER.dt, solver.max_steps),
                                  in_axes=(0, None, None)))
        res["vmap"] = {}

        def summarise(outv, ref_fz_b, ref_feat_b):
            trv, stv = outv if v["kind"] == "adaptive" else (outv, None)
            fzv, fxv = np.asarray(trv.Fz), np.asarray(trv.Fx)
            finv = np.asarray(trv.ok) & np.all(np.isfinite(fzv), -1) & np.all(np.isfinite(fxv), -1)
            fe = nan_to_inf(feat_err(features(fzv, fxv), ref_feat_b))
            te = nan_to_inf(trace_err(fzv, ref_fz_b))
            okv = finv & (te < 1.0)  # stable: finite and bounded (see the single-run note)
            r = {"ok_fraction": float(okv.mean()), "finite_fraction": float(finv.mean()),
                 "feat_err_max": num(fe.max()), "fz_trace_err_max": num(te.max()),
                 "feat_err_member0": num(fe[0]), "ok_member0": bool(okv[0]), "finite_member0": bool(finv[0])}
            if stv is not None:
                ns = np.asarray(stv["num_steps"])
                r.update({"num_steps_mean": float(ns.mean()), "num_steps_min": int(ns.min()),
                          "num_steps_max": int(ns.max()),
                          "num_rejected_mean": float(np.asarray(stv["num_rejected_steps"]).mean()),
                          "loop_iterations": int(ns.max())})
            else:
                r["loop_iterations"] = res["single"]["num_steps"]
            return r

        for n in pops:
            P = take(P_all, n)
            outv, c_s, w_s, all_s, compiled = compile_and_time(fv, (P, None, b.road), args.repeats)
            r = {"n": n, **summarise(outv, pref_fz[:n], pref_feat[:n]), "compile_s": c_s, "wall_s": w_s,
                 "wall_per_member_ms": 1e3 * w_s / n, "wall_all_s": all_s}
            res["vmap"][str(n)] = r
            if n == n_mix:  # same shapes: reuse the compiled (and already warm) function
                outm, w_m, all_m = time_compiled(compiled, (P_mix, None, b.road), args.repeats, warm_up=False)
                rf = np.concatenate([stiff_ref_fz[None], pref_fz[1:n]])
                rft = np.concatenate([stiff_ref_feat[None], pref_feat[1:n]])
                res["vmap_mixed"] = {"n": n, "member0": "stiff (k_vr, k_contact x10)",
                                     **summarise(outm, rf, rft), "wall_s": w_m,
                                     "wall_per_member_ms": 1e3 * w_m / n, "wall_all_s": all_m}
        res["loadavg_after"] = loadavg()
        res["variant_total_s"] = time.perf_counter() - tv
        results.append(res)
        s = res["single"]
        print(f"{res['label']:<48} err {s['feat_err'] if s['feat_err'] is None else format(s['feat_err'], '.2e')} ok {s['ok']}  single {s['wall_s']:.3f}s  "
              + "  ".join(f"vmap{n} {res['vmap'][str(n)]['wall_s']:.2f}s" for n in pops)
              + f"  ({res['variant_total_s']:.0f}s, load {res['loadavg_after']})", flush=True)

    # atol sensitivity at rtol 1e-6 (single runs, local replica for the step counts)
    atol_study = []
    for atol in (1e-8, 1e-9, 1e-10):
        loc = jax.jit(make_local(b, diffrax.Tsit5(), diffrax.PIDController(rtol=1e-6, atol=atol),
                                 REF_SOLVER.dt, REF_SOLVER.max_steps))
        tr_a, st = loc(p, None, b.road)
        atol_study.append({"rtol": 1e-6, "atol": atol,
                           "feat_err": num(nan_to_inf(feat_err(features(tr_a.Fz, tr_a.Fx), ref_feat))),
                           "fz_trace_err": num(nan_to_inf(trace_err(tr_a.Fz, ref_fz))),
                           **{k: int(x) for k, x in st.items()}})

    # ---- 3. stiffness robustness -------------------------------------------
    stiff = {}
    if not args.skip_stiff:
        members = {"frey_ps2": p, "stiff_kvr_kcontact_x10": p_stiff}
        for name, pm in members.items():
            tr_m, st_m = tight(pm, None, b.road)
            fz_m = np.asarray(tr_m.Fz)
            feat_m = features(fz_m, tr_m.Fx)
            ad6 = jax.jit(make_local(b, diffrax.Tsit5(), diffrax.PIDController(rtol=1e-6, atol=1e-9),
                                     1e-6, REF_SOLVER.max_steps))
            tr_6, st_6 = ad6(pm, None, b.road)
            scan = stability_scan(b, pm, fz_m, feat_m)
            stiff[name] = {
                "k_vr": float(pm.k_vr), "k_contact": float(pm.k_contact),
                "reference": {"ok": bool(tr_m.ok), "Fz_max_N": float(feat_m[0]), "Fx_min_N": float(feat_m[1]),
                              "Fx_max_N": float(feat_m[2]), "num_steps": int(st_m["num_steps"])},
                "adaptive_rtol1e-6": {"num_steps": int(st_6["num_steps"]),
                                      "num_rejected_steps": int(st_6["num_rejected_steps"]),
                                      "feat_err": num(nan_to_inf(feat_err(features(tr_6.Fz, tr_6.Fx), feat_m)))},
                **scan,
            }
            print(f"stability {name}: largest stable dt {g3(scan['largest_stable_dt'])} s, "
                  f"largest dt with peak err <= 0.1 %: {g3(scan['largest_dt_peak_err_le_0.1pct'])} s, "
                  f"adaptive rtol 1e-6 steps {st_6['num_steps']}", flush=True)

    meta["loadavg_end"] = loadavg()
    meta["total_s"] = time.perf_counter() - t_start
    reference["stiff_member"] = stiff_ref
    out = {"meta": meta, "reference": reference, "variants": results, "atol_sensitivity": atol_study,
           "stiffness": stiff}
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, f"solver_choice-{stamp}.json")
    with open(path, "w") as fh:
        json.dump(out, fh, indent=1)

    # ---- 4. Markdown ---------------------------------------------------------
    print()
    print(f"Reference (adaptive Tsit5, rtol 1e-10, atol 1e-12): Fz_max {reference['Fz_max_N']:.3f} N, "
          f"Fx_min {reference['Fx_min_N']:.3f} N, Fx_max {reference['Fx_max_N']:.3f} N, "
          f"{reference['num_steps']} steps ({reference['num_rejected_steps']} rejected)")
    print()
    head = ["scheme", "peak err (single)", "Fz err / range", "stable 1 / pop", f"pop peak err (n={pops[-1]})",
            "steps 1 / pop mean / pop max", "compile s (1/" + "/".join(map(str, pops)) + ")", "wall 1 (s)"]
    head += [f"vmap{n} (s)" for n in pops] + [f"vmap{n} per member (ms)" for n in pops]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in results:
        s = r["single"]
        big = r["vmap"][str(pops[-1])]
        if r["kind"] == "fixed":
            steps = f"{s['num_steps']}"
        else:
            steps = f"{s['num_steps']} / {big['num_steps_mean']:.0f} / {big['num_steps_max']}"
        fmt = lambda x: "inf" if x is None else f"{x:.1e}"  # noqa: E731
        cells = [r["label"].replace("adaptive Tsit5 PID", "adaptive"), fmt(s["feat_err"]), fmt(s["fz_trace_err"]),
                 f"{'yes' if s['ok'] else 'NO'} / {min(r['vmap'][str(n)]['ok_fraction'] for n in pops):.0%}",
                 fmt(big["feat_err_max"]), steps,
                 "/".join(f"{x:.1f}" for x in [s["compile_s"]] + [r["vmap"][str(n)]["compile_s"] for n in pops]),
                 f"{s['wall_s']:.3f}"]
        cells += [f"{r['vmap'][str(n)]['wall_s']:.2f}" for n in pops]
        cells += [f"{r['vmap'][str(n)]['wall_per_member_ms']:.1f}" for n in pops]
        print("| " + " | ".join(cells) + " |")
    print()
    print(f"Mixed population: the first {n_mix} members with member 0 replaced by the stiff member "
          "(k_vr, k_contact x10); its error is against its own adaptive rtol 1e-10 reference. "
          "Timed on the already-compiled, warm function (best of the repeats, no extra warm-up).")
    print()
    print("| scheme | stable (all) | stiff member stable / finite | stiff member peak err | loop iterations | "
          f"vmap{n_mix} mixed (s) | vmap{n_mix} nominal (s) | ratio |")
    print("|---|---|---|---|---|---|---|---|")
    for r in results:
        m, nom = r["vmap_mixed"], r["vmap"][str(n_mix)]
        fe = "inf" if m["feat_err_member0"] is None else f"{m['feat_err_member0']:.1e}"
        print(f"| {r['label'].replace('adaptive Tsit5 PID', 'adaptive')} | {m['ok_fraction']:.0%} | "
              f"{'yes' if m['ok_member0'] else 'NO'} / {'yes' if m['finite_member0'] else 'no'} | {fe} | {m['loop_iterations']} | {m['wall_s']:.2f} | "
              f"{nom['wall_s']:.2f} | {m['wall_s'] / nom['wall_s']:.2f} |")
    if stiff:
        print()
        print("| member | k_vr (N/m) | k_contact (N/m) | largest stable fixed dt (s) | largest dt, peak err <= 0.1 % (s) | adaptive rtol 1e-6 steps |")
        print("|---|---|---|---|---|---|")
        for name, sres in stiff.items():
            print(f"| {name} | {sres['k_vr']:.3g} | {sres['k_contact']:.3g} | {g3(sres['largest_stable_dt'])} | "
                  f"{g3(sres['largest_dt_peak_err_le_0.1pct'])} | {sres['adaptive_rtol1e-6']['num_steps']} |")
    print()
    print("atol sensitivity (rtol 1e-6): " + ", ".join(
        f"atol {a['atol']:g}: err {a['feat_err'] if a['feat_err'] is None else format(a['feat_err'], '.1e')}, {a['num_steps']} steps" for a in atol_study))
    print(f"\nwrote {path}  (total {meta['total_s']:.0f} s, load {meta['loadavg_start']} -> {meta['loadavg_end']})")
    return out


if __name__ == "__main__":
    main()
