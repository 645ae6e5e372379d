"""Which fixed step: RKC2 against Tsit5, on the cleat, against the tight reference.

For three cleat tests (frey_ps2; 10 km/h at 5778 N, 40 km/h at 5778 N, 40 km/h at 4000 N,
where the tread leaves the road behind the cleat) and a population of 16 parameter sets
(the ten couplings log-uniform in [0.7, 1.3] x frey_ps2, member 0 = frey_ps2: the bench's
population), every candidate fixed-step solve (`jaxtyre.models.rigid_ring.simulate.Solver`) is compared
with adaptive Tsit5 at rtol 1e-10 (`benchmarks/solver_choice.REF_SOLVER`) from t = 0:

- `peak_err`: max over members of max over (max Fz, min Fx, max Fx) of the relative error;
- `trace_err`: max over members of the largest |error| of Fx, Fz over their range;
- `rhs_per_sim_s`: right-hand-side evaluations per simulated second (the cost's driver);
- `cpu_us_per_member_step` (JSON only): CPU time of one vmapped call / (members x steps); at 16
  members the kernel launches dominate it, so it is no measure of cost: `make bench` measures
  the throughput of RKC2 and Tsit5 side by side at the production population.

    .venv/bin/python scripts/step_methods.py docs/results   # ~3 min on 2 cores

Writes `step_methods.json` and `step_methods.md` in the folder given.
"""

from __future__ import annotations

import json
import os
import sys
import time

import jax
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "benchmarks"))

import jaxtyre.cpu  # noqa: E402

jaxtyre.cpu.configure()  # the command line's settings (jaxtyre/cpu.py), before JAX starts

import jaxtyre as jt  # noqa: E402
from jaxtyre.models.rigid_ring.simulate import Solver, make_simulator  # noqa: E402

CASES = ((10.0, 5778.0), (40.0, 5778.0), (40.0, 4000.0))
CANDIDATES = (("tsit5", 6, 1e-4), ("rkc", 2, 1e-4), ("rkc", 3, 1e-4), ("rkc", 4, 1e-4), ("rkc", 3, 5e-4 / 4),
              ("rkc", 4, 2.5e-4), ("rkc", 5, 2.5e-4), ("rkc", 6, 5e-4), ("rkc", 7, 5e-4))
MEMBERS = 16


def features(fz, fx):
    return np.stack([fz.max(-1), fx.min(-1), fx.max(-1)], axis=-1)


def case(speed, load):
    from run import make_population
    from solver_choice import REF_SOLVER

    b = jt.build(jt.Scenario(speed_kmh=speed, load=load))
    P, axes = make_population(b, MEMBERS)
    dur, sr = b.scenario.duration, b.scenario.sample_rate
    ref = jax.jit(jax.vmap(make_simulator(b.rig, b.model.couplings, dur, sr, REF_SOLVER, return_states=True), in_axes=(axes, None, None)))
    R, ys = ref(P, None, b.road)
    fz_r, fx_r = np.asarray(R.Fz), np.asarray(R.Fx)
    f_ref = features(fz_r, fx_r)
    span = np.stack([np.ptp(fz_r, -1), np.ptp(fx_r, -1)], -1)
    lost = int(np.sum(np.asarray(R.Fz_road).min(-1) <= 0.0))
    rows = []
    for method, stages, dt in CANDIDATES:
        run = jax.jit(jax.vmap(make_simulator(b.rig, b.model.couplings, dur, sr, Solver(dt=dt, method=method, stages=stages),
                                              t_start=b.t_start), in_axes=(axes, None, None)))
        jax.block_until_ready(run(P, None, b.road))  # compile
        c0 = time.process_time()
        tr = jax.block_until_ready(run(P, None, b.road))
        cpu = time.process_time() - c0
        fz, fx = np.asarray(tr.Fz), np.asarray(tr.Fx)
        ok = bool(np.all(np.asarray(tr.ok)))
        steps = (dur - b.t_start) / dt
        row = {"method": method, "stages": stages, "dt_s": dt, "rhs_per_sim_s": stages / dt, "ok": ok,
               "cpu_us_per_member_step": 1e6 * cpu / (MEMBERS * steps)}
        if ok:
            row["peak_err"] = float(np.max(np.abs(features(fz, fx) - f_ref) / np.abs(f_ref)))
            row["trace_err"] = float(max(np.max(np.abs(fz - fz_r).max(-1) / span[:, 0]),
                                         np.max(np.abs(fx - fx_r).max(-1) / span[:, 1])))
        rows.append(row)
        print(f"{speed:4.0f} km/h {load:5.0f} N {method:5s} s={stages} dt={dt:.2e}: peak {row.get('peak_err', np.nan):.2e} "
              f"trace {row.get('trace_err', np.nan):.2e} cpu {row['cpu_us_per_member_step']:.3f} us", flush=True)
    return {"speed_kmh": speed, "load_N": load, "members_losing_contact": lost, "build_stages": b.solver.spec.stages,
            "rows": rows}


def table(res) -> str:
    out = ["# Fixed steps: RKC2 against Tsit5 on the cleat",
           "",
           "Regenerate: `.venv/bin/python scripts/step_methods.py docs/results` (this page and "
           "`step_methods.json`). frey_ps2, cleat, 0.5 s, 2 kHz output, 16 parameter sets (the ten couplings "
           "log-uniform in [0.7, 1.3] x nominal); errors against adaptive Tsit5 at rtol 1e-10, the worst member. "
           "The cost is the right-hand-side evaluations per simulated second; the throughput of the chosen RKC2 "
           "and of Tsit5 side by side is `make bench`'s (docs/results/benchmarks.md).",
           ""]
    for c in res["cases"]:
        out += [f"## {c['speed_kmh']:.0f} km/h, {c['load_N']:.0f} N ({c['members_losing_contact']} of {MEMBERS} members' "
                f"treads leave the road; the build picks {c['build_stages']} stages)", "",
                "| method | stages | dt (s) | RHS per simulated s | peak error | trace error / range |",
                "|---|---|---|---|---|---|"]
        for r in c["rows"]:
            pe = f"{r['peak_err']:.2e}" if r["ok"] else "fails"
            te = f"{r['trace_err']:.2e}" if r["ok"] else "-"
            out.append(f"| {r['method']} | {r['stages']} | {r['dt_s']:.3g} | {r['rhs_per_sim_s']:.0f} | {pe} | {te} |")
        out.append("")
    out += ["## What it decided", "",
            "The default is RKC2 at 1e-4 s with the stages the spectrum asks for (3 here): half the right-hand "
            "sides of Tsit5 at the same step. Where the contact stays closed its peak error is a few 1e-4 (the "
            "issue's limit is 5e-3); where the tread leaves the road, every fixed step's error is that of the "
            "contact switches, and RKC2's is no worse than Tsit5's. Longer steps (2.5e-4 s with 4 or 5 stages) "
            "would halve the cost again on a closed contact but miss a peak by 20-25 % where it opens: the step "
            "stays 1e-4 s, and a user who knows the contact stays closed may pass `--dt`.", ""]
    return "\n".join(out)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    folder = argv[0] if argv else "."
    res = {"cases": [case(v, f) for v, f in CASES], "members": MEMBERS,
           "reference": "adaptive Tsit5 PID rtol 1e-10 atol 1e-12 from t = 0"}
    os.makedirs(folder, exist_ok=True)
    for name, text in (("step_methods.json", json.dumps(res, indent=1)), ("step_methods.md", table(res) + "\n")):
        tmp = os.path.join(folder, name + ".tmp")
        with open(tmp, "w") as fh:
            fh.write(text)
        os.replace(tmp, os.path.join(folder, name))
    print(table(res))


if __name__ == "__main__":
    main()
