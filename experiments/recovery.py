"""Recovery of known RRT10 parameters from synthetic cleat tests (the identification's acceptance).

    .venv/bin/python experiments/recovery.py [--draws 3] [--population 256] [--generations 40]
                                             [--refine-steps 100] [--refine-patience 10]
                                             [--cpu-devices N] [--out out/recovery]

For each draw: truth = frey_ps2 with its ten couplings multiplied by factors drawn
log-normally (sigma 0.2, seed = draw), a synthetic test (fixed axle, default cleat,
10 km/h, 5778 N, 0.5 s, 2 kHz) with 1 % Gaussian noise (sigma = 1 % of each channel's
peak-to-peak range); the fit starts from frey_ps2 itself. Reported per draw: the final
loss against the noise floor (the loss the truth scores on the same noisy data), the
NRMSE of the refitted trace against the clean one, which parameters come back within
10 %, and the wall time of the whole fit including compilation. The fit runs on one XLA
CPU device per core (as `jaxtyre fit`) unless `--cpu-devices` or XLA_FLAGS say otherwise.
"""

import argparse
import json
import os
import time

import jax
import numpy as np

import jaxtyre  # noqa: F401
from jaxtyre.fit import FitOptions, build_tests, run_fit
from jaxtyre.identify import Space, make_objective
from jaxtyre.loss import nrmse
from jaxtyre.params import COUPLING_NAMES
from jaxtyre.scenario import Scenario, simulate
from jaxtyre.tyres import tyre


def make_draw(k, folder, noise=0.01):
    base = tyre("frey_ps2", 5778.0)
    rng = np.random.default_rng(k)
    factors = {n: float(np.clip(np.exp(0.2 * rng.standard_normal()), 0.6, 1.6)) for n in COUPLING_NAMES}
    truth = os.path.join(folder, f"truth_{k}.toml")
    with open(truth, "w") as fh:
        fh.writelines(f"{n} = {float(getattr(base, n)) * f!r}\n" for n, f in factors.items())
    cols, _, _ = simulate(Scenario(params_file=truth))
    fx = cols["Fx_N"] + noise * np.ptp(cols["Fx_N"]) * rng.standard_normal(cols["t_s"].size)
    fz = cols["Fz_N"] + noise * np.ptp(cols["Fz_N"]) * rng.standard_normal(cols["t_s"].size)
    meas = os.path.join(folder, f"measured_{k}.csv")
    np.savetxt(meas, np.column_stack([cols["t_s"], fx, fz]), delimiter=",", header="t_s,Fx_N,Fz_N", comments="")
    return truth, meas, cols, factors


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--draws", type=int, default=3)
    ap.add_argument("--first", type=int, default=1)
    ap.add_argument("--population", type=int, default=256)
    ap.add_argument("--generations", type=int, default=40)
    ap.add_argument("--refine-steps", type=int, default=100)
    ap.add_argument("--refine-patience", type=int, default=10, help="as jaxtyre fit (0: every refinement step)")
    ap.add_argument("--loss", default="both")
    ap.add_argument("--cpu-devices", type=int, default=None, help="XLA CPU devices (default: one per core)")
    ap.add_argument("--out", default="out/recovery")
    a = ap.parse_args()
    from jaxtyre.fit import default_cpu_devices

    n_cpu = a.cpu_devices or default_cpu_devices()
    if n_cpu:
        jax.config.update("jax_num_cpu_devices", n_cpu)  # before JAX starts
    os.makedirs(a.out, exist_ok=True)
    rows = []
    for k in range(a.first, a.first + a.draws):
        truth, meas, clean, factors = make_draw(k, a.out)
        t0 = time.perf_counter()
        r = run_fit(FitOptions(measured=(meas,), scenario=Scenario(), population=a.population,
                               generations=a.generations, refine_steps=a.refine_steps, seed=k, loss=a.loss,
                               refine_patience=a.refine_patience, progress=False))
        wall = time.perf_counter() - t0
        # the noise floor: the truth's exact loss on the same noisy data
        opts = FitOptions(measured=(meas,), scenario=Scenario(), loss=a.loss)
        tests = build_tests(opts)
        base = tests[0].built.params
        space = Space.make(base, COUPLING_NAMES)
        p_true = base.replace(**{n: float(getattr(base, n)) * f for n, f in factors.items()})
        floor = float(jax.jit(make_objective(tests, space, base, a.loss))(space.from_params(p_true)))
        tr = r["tests"][0]["trace"]
        fitted = r["summary"]["fitted"]
        ratio = {n: fitted[n] / float(getattr(p_true, n)) for n in COUPLING_NAMES}
        row = {
            "draw": k, "truth_factors": factors, "wall_s": wall, "loss_initial": r["summary"]["loss_initial"],
            "loss_search": r["summary"]["loss_search"], "loss_final": r["summary"]["loss_final"],
            "noise_floor": floor, "loss_over_floor": r["summary"]["loss_final"] / floor,
            "nrmse_Fz_vs_clean": nrmse(tr["Fz_fit"], clean["Fz_N"]), "nrmse_Fx_vs_clean": nrmse(tr["Fx_fit"], clean["Fx_N"]),
            "fitted_over_truth": ratio, "within_10pct": [n for n, q in ratio.items() if abs(q - 1) <= 0.1],
            "evaluations": r["summary"]["evaluations"], "search_s": r["summary"]["search_s"],
            "refine_s": r["summary"]["refine_s"], "setup_s": r["summary"]["setup_s"],
            "loss_refined": r["summary"]["loss_refined"], "refine_stopped_at": r["summary"]["refine_stopped_at"],
            "devices": r["summary"]["devices"],
        }
        rows.append(row)
        print(f"draw {k}: loss {row['loss_initial']:.3g} -> {row['loss_search']:.3g} -> {row['loss_final']:.3g} "
              f"(floor {floor:.3g}, x{row['loss_over_floor']:.2f}); NRMSE Fz {100 * row['nrmse_Fz_vs_clean']:.2f} % "
              f"Fx {100 * row['nrmse_Fx_vs_clean']:.2f} %; within 10 %: {', '.join(row['within_10pct'])}; "
              f"wall {wall:.1f} s (setup {row['setup_s']:.1f}, search {row['search_s']:.1f}, refine {row['refine_s']:.1f}"
              f", refinement {'-' if row['loss_refined'] is None else format(row['loss_refined'], '.3g')} "
              f"stopped at step {row['refine_stopped_at']}; "
              f"{row['devices']} device(s))",
              flush=True)
    with open(os.path.join(a.out, "recovery.json"), "w") as fh:
        json.dump({"devices": len(jax.devices()), "refine_patience": a.refine_patience, "cpu_count": os.cpu_count(), "draws": rows}, fh, indent=2)


if __name__ == "__main__":
    main()
