"""Recovery of known RRT10 parameters from synthetic cleat tests (the identification's acceptance).

    .venv/bin/python scripts/recovery.py [--sigma 0.3] [--draws 5] [--first 1]
                                             [--population 128] [--generations 40]
                                             [--refine-steps 30] [--refine-patience 10]
                                             [--std0 0.05] [--restart-after 0] [--design N]
                                             [--free k_x,c_x,...] [--geometry-sigma 0]
                                             [--loss trace] [--cpu-devices N] [--out out/recovery]

For each draw: truth = frey_ps2 with its free couplings (default all ten) multiplied by
factors drawn log-normally (`--sigma`, seed = draw) and clipped to [exp(-2 sigma), exp(2 sigma)]; a
synthetic test (fixed axle, default cleat, 10 km/h, 5778 N, 0.5 s, 2 kHz) with 1 % Gaussian
noise (sigma = 1 % of each channel's peak-to-peak range); the fit (`jaxtyre.fit.run_fit`)
starts from frey_ps2 itself and frees `--free` (default the ten couplings).

When `--free` names geometry ratios (ellips_*, q_ra*), the truth carries the tyre's six
ratios as its `[geometry]` (so its cams follow apply_ratios at the load, as the fit's do),
the free ratios among them multiplied by log-normal factors of `--geometry-sigma` (default 0:
the tyre's own; seed 1000 + draw), clipped to the fit's bounds.

Reported per draw: the final loss against the noise floor (the loss the truth scores on the
same noisy data), the NRMSE of the refitted trace against the clean one, fitted/truth of
every free parameter, which come back within 10 % (and whether k_z, k_x and k_vr all do),
and the wall time of the whole fit including compilation; last, "k_z, k_x, k_vr within 10 %
in N of M draws". The fit runs on one XLA CPU device per core (as `jaxtyre fit`) unless
`--cpu-devices` or XLA_FLAGS say otherwise. Everything goes to `--out`/recovery.json.
"""

import argparse
import json
import os
import time

import jax
import numpy as np

import jaxtyre.cpu  # noqa: E402

jaxtyre.cpu.configure()  # the command line's settings (jaxtyre/cpu.py), before JAX starts

import jaxtyre  # noqa: F401
from jaxtyre.fit import FitOptions, build_tests, run_fit
from jaxtyre.identify import make_objective
from jaxtyre.loss import nrmse
from jaxtyre.models.rigid_ring.ratios import RATIO_NAMES, default_bounds as ratio_bounds, tyre_ratios
from jaxtyre.models.rigid_ring.params import COUPLING_NAMES
from jaxtyre.scenario import Scenario
from jaxtyre.simulate import simulate
from jaxtyre.models.rigid_ring.tyres import tyre

KEY = ("k_z", "k_x", "k_vr")  # the acceptance: these within 10 % in at least 4 of 5 draws


def make_draw(k, folder, sigma, free, geometry_sigma=0.0, noise=0.01):
    """Truth file, noisy measurement, clean columns, coupling factors, truth ratios (None without)."""
    base = tyre("frey_ps2", 5778.0)
    rng = np.random.default_rng(k)
    lo, hi = np.exp(-2 * sigma), np.exp(2 * sigma)
    # every coupling draws (the same draws whatever is free); those not free stay the tyre's
    factors = {n: float(np.clip(np.exp(sigma * rng.standard_normal()), lo, hi)) for n in COUPLING_NAMES}
    factors = {n: f if n in free else 1.0 for n, f in factors.items()}
    ratios = None
    lines = [f"{n} = {float(getattr(base, n)) * f!r}\n" for n, f in factors.items()]
    if any(n in RATIO_NAMES for n in free):
        ratios = tyre_ratios(Scenario(), base)
        g = np.random.default_rng(1000 + k)
        for n in RATIO_NAMES:  # the same order every time: draw for each, use the free ones
            e = g.standard_normal()
            if n in free and geometry_sigma > 0 and ratios[n] > 0:
                blo, bhi = ratio_bounds(n, ratios[n])
                ratios[n] = float(np.clip(ratios[n] * np.exp(geometry_sigma * e), blo, bhi))
        lines += ["\n[geometry]\n"] + [f"{n} = {float(v)!r}\n" for n, v in ratios.items()]
    truth = os.path.join(folder, f"truth_{k}.toml")
    with open(truth, "w") as fh:
        fh.writelines(lines)
    cols, _, _ = simulate(Scenario(params_file=truth))
    fx = cols["Fx_N"] + noise * np.ptp(cols["Fx_N"]) * rng.standard_normal(cols["t_s"].size)
    fz = cols["Fz_N"] + noise * np.ptp(cols["Fz_N"]) * rng.standard_normal(cols["t_s"].size)
    meas = os.path.join(folder, f"measured_{k}.csv")
    np.savetxt(meas, np.column_stack([cols["t_s"], fx, fz]), delimiter=",", header="t_s,Fx_N,Fz_N", comments="")
    return truth, meas, cols, factors, ratios


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sigma", type=float, default=0.3, help="log-normal sigma of the truth's coupling factors")
    ap.add_argument("--draws", type=int, default=5)
    ap.add_argument("--first", type=int, default=1)
    ap.add_argument("--population", type=int, default=128)
    ap.add_argument("--generations", type=int, default=40)
    ap.add_argument("--refine-steps", type=int, default=30)
    ap.add_argument("--refine-patience", type=int, default=10, help="as jaxtyre fit (0: every refinement step)")
    ap.add_argument("--std0", type=float, default=0.05, help="CMA-ES initial step (normalised coordinates)")
    ap.add_argument("--restart-after", type=int, default=0, help="restart after G stalled generations (0: never)")
    ap.add_argument("--design", type=int, default=None, help="Latin-hypercube generations over free geometry ratios")
    ap.add_argument("--free", default=",".join(COUPLING_NAMES), help="comma-separated (default the ten couplings)")
    ap.add_argument("--geometry-sigma", type=float, default=0.0, help="log-normal sigma of the truth's free ratios")
    ap.add_argument("--series", default="", help="spring pairs a:b[,c:d] searched as series stiffness and ratio")
    ap.add_argument("--loss", default="trace", help="trace (default: the measured choice), both or peaks")
    ap.add_argument("--cpu-devices", type=int, default=None, help="XLA CPU devices (default: one per core)")
    ap.add_argument("--out", default="out/recovery")
    a = ap.parse_args()
    from jaxtyre.fit import default_cpu_devices

    free = tuple(s.strip() for s in a.free.split(",") if s.strip())
    n_cpu = a.cpu_devices or default_cpu_devices()
    if n_cpu:
        jax.config.update("jax_num_cpu_devices", n_cpu)  # before JAX starts
    os.makedirs(a.out, exist_ok=True)
    setting = {"sigma": a.sigma, "clip": [float(np.exp(-2 * a.sigma)), float(np.exp(2 * a.sigma))],
               "population": a.population, "generations": a.generations, "refine_steps": a.refine_steps,
               "refine_patience": a.refine_patience, "std0": a.std0, "restart_after": a.restart_after,
               "design": a.design, "free": list(free), "geometry_sigma": a.geometry_sigma, "loss": a.loss,
               "series": a.series,
               "noise": 0.01}
    rows = []
    for k in range(a.first, a.first + a.draws):
        truth, meas, clean, factors, ratios_true = make_draw(k, a.out, a.sigma, free, a.geometry_sigma)
        opts = FitOptions(measured=(meas,), scenario=Scenario(), free=free, population=a.population,
                          generations=a.generations, refine_steps=a.refine_steps, seed=k, loss=a.loss,
                          refine_patience=a.refine_patience, std0=a.std0, restart_after=a.restart_after,
                          design=a.design, progress=False,
                          series=tuple(tuple(x.split(":")) for x in a.series.split(",") if x))
        t0 = time.perf_counter()
        r = run_fit(opts)
        wall = time.perf_counter() - t0
        # the noise floor: the truth's exact loss on the same noisy data, in the fit's own space
        tests = build_tests(opts)
        base, space = r["base"], r["space"]
        p_true = base.replace(**{n: float(getattr(base, n)) * f for n, f in factors.items()})
        u_true = space.from_params(p_true, ratios_true)
        floor = float(jax.jit(make_objective(tests, space, base, a.loss))(u_true))
        truth_vals = {n: float(ratios_true[n]) if n in RATIO_NAMES else float(getattr(p_true, n)) for n in free}
        tr = r["tests"][0]["trace"]
        fitted = r["summary"]["fitted"]
        ratio = {n: fitted[n] / truth_vals[n] if truth_vals[n] != 0 else float("nan") for n in free}
        within = [n for n, q in ratio.items() if abs(q - 1) <= 0.1]
        key_ok = {n: n in within for n in KEY if n in free}
        row = {
            "draw": k, "truth_factors": factors, "truth": truth_vals, "truth_ratios": ratios_true, "wall_s": wall,
            "loss_initial": r["summary"]["loss_initial"],
            "loss_search": r["summary"]["loss_search"], "loss_final": r["summary"]["loss_final"],
            "noise_floor": floor, "loss_over_floor": r["summary"]["loss_final"] / floor,
            "nrmse_Fz_vs_clean": nrmse(tr["Fz_fit"], clean["Fz_N"]), "nrmse_Fx_vs_clean": nrmse(tr["Fx_fit"], clean["Fx_N"]),
            "fitted": fitted, "fitted_over_truth": ratio, "within_10pct": within,
            "key_within_10pct": key_ok, "key_all_within_10pct": all(key_ok.values()) and len(key_ok) == len(KEY),
            "evaluations": r["summary"]["evaluations"], "search_s": r["summary"]["search_s"],
            "refine_s": r["summary"]["refine_s"], "setup_s": r["summary"]["setup_s"],
            "loss_refined": r["summary"]["loss_refined"], "refine_stopped_at": r["summary"]["refine_stopped_at"],
            "devices": r["summary"]["devices"],
        }
        rows.append(row)
        print(f"draw {k}: loss {row['loss_initial']:.3g} -> {row['loss_search']:.3g} -> {row['loss_final']:.3g} "
              f"(floor {floor:.3g}, x{row['loss_over_floor']:.2f}); NRMSE vs clean Fz {100 * row['nrmse_Fz_vs_clean']:.2f} % "
              f"Fx {100 * row['nrmse_Fx_vs_clean']:.2f} %; within 10 %: {', '.join(within) or '-'}; "
              + "; ".join(f"{n} {'yes' if ok else 'NO'} ({ratio[n]:.3f})" for n, ok in key_ok.items())
              + f"; wall {wall:.1f} s (setup {row['setup_s']:.1f}, search {row['search_s']:.1f}, refine {row['refine_s']:.1f}"
              f", refinement {'-' if row['loss_refined'] is None else format(row['loss_refined'], '.3g')} "
              f"stopped at step {row['refine_stopped_at']}; {row['devices']} device(s))",
              flush=True)
    n_ok = sum(r["key_all_within_10pct"] for r in rows)
    print(f"{', '.join(KEY)} within 10 % in {n_ok} of {len(rows)} draws")
    with open(os.path.join(a.out, "recovery.json"), "w") as fh:
        json.dump({"setting": setting, "devices": len(jax.devices()), "cpu_count": os.cpu_count(),
                   "key": list(KEY), "key_all_within_10pct_draws": n_ok, "draws": rows}, fh, indent=2)


if __name__ == "__main__":
    main()
