"""The fit's population evaluator over several tests: compile time and one generation's time.

The demo's six cleat tests (`make demo`: `data/flexring/`, 10/20/40 km/h at 5778 and 4000 N, from
the settled lead-in) at population 32 (`--population`), with the cams free as in the demo and with
the ten couplings only. For each, the evaluator as the fit builds it (tests built alike, one flat
batch of members x tests: `model.solve_stacked_flat`) and with the tests as a `vmap` inside each
member (`FLAT_TILE_BYTES = 0`: `solve_stacked`), their calls alternating. On a checkout before `build_alike` (run it with
`benchmarks/at_checkout.py`) only the evaluator as that checkout builds it is timed.

    .venv/bin/python benchmarks/fit_batch.py --out docs/results/fit_batch.json
    git worktree add /tmp/old 0fa334f
    .venv/bin/python benchmarks/at_checkout.py /tmp/old benchmarks/fit_batch.py --out /tmp/fit_batch_old.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import jaxtyre.cpu  # noqa: E402

jaxtyre.cpu.configure()  # the command line's settings (jaxtyre/cpu.py), before JAX starts

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REF, STEADY = "data/flexring", "steady=0.15"
COUPLINGS = ("k_x", "c_x", "k_z", "c_z", "k_theta", "c_theta", "k_vr", "c_vr", "k_cr", "c_cr")
CAMS = ("ellips_length", "ellips_order", "ellips_shift", "q_ra1")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--population", type=int, default=32)
    ap.add_argument("--calls", type=int, default=7, help="timed calls after the first (best and median kept)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()

    import jax

    import jaxtyre
    from jaxtyre.fit import FitOptions, build_tests, default_cpu_devices

    n = default_cpu_devices()
    if n:
        jax.config.update("jax_num_cpu_devices", n)
    import numpy as np

    import jaxtyre.model as model
    from jaxtyre.identify import Space, make_objective, population_evaluator
    from jaxtyre.models.rigid_ring.ratios import tyre_ratios
    from jaxtyre.scenario import Scenario

    os.chdir(ROOT)
    meas = tuple(f"{REF}/cleat_{v}kmh_{w}N.csv@speed={v},load={w},{STEADY}" for w in (5778, 4000) for v in (10, 20, 40))
    scn = Scenario(model="rrt10", tyre="frey_ps2", rig="fixed-axle", road="cleat")
    rows = []
    for label, free in (("cams free (the demo)", COUPLINGS + CAMS), ("the ten couplings", COUPLINGS)):
        t = time.perf_counter()
        tests = build_tests(FitOptions(measured=meas, scenario=scn, free=free, loss="trace"))
        t_build = time.perf_counter() - t
        b0 = tests[0].built
        geometry = dict((g, (lo, hi)) for g, lo, hi in b0.model.geometry)
        space = Space.make(b0.params, free, geometry or None, check=b0.model.check_free, bounds_of=b0.model.default_bounds,
                           ratios=tyre_ratios(b0.scenario, b0.params) if geometry else None)
        u0 = space.from_params(b0.params)
        U = np.clip(np.tile(u0, (a.population, 1))
                    + 0.001 * np.random.default_rng(0).standard_normal((a.population, u0.size)), 0, 1)
        modes = [("as built", None)]
        if hasattr(model, "FLAT_TILE_BYTES"):
            modes = [("flat batch", model.FLAT_TILE_BYTES), ("nested vmap", 0)]
        evs, firsts = {}, {}
        for mode, limit in modes:  # FLAT_TILE_BYTES is read when the evaluator is traced (its first call)
            if limit is not None:
                model.FLAT_TILE_BYTES = limit
            evs[mode] = population_evaluator(make_objective(tests, space, b0.params, "trace", with_forces=True),
                                             a.population)
            t = time.perf_counter()
            jax.block_until_ready(evs[mode](U))
            firsts[mode] = time.perf_counter() - t
        calls = {m: [] for m in evs}
        for _ in range(a.calls):  # alternating, so that the machine's drift touches every mode alike
            for m, ev in evs.items():
                t = time.perf_counter()
                jax.block_until_ready(ev(U))
                calls[m].append(time.perf_counter() - t)
        for m, c in calls.items():
            rows.append({"free": label, "evaluator": m, "build_s": t_build, "compile_and_first_s": firsts[m],
                         "generation_best_s": min(c), "generation_median_s": float(np.median(c)), "calls_s": c,
                         "devices": evs[m].devices})
            print(f"{label:22s} {m:12s}: compile+first {firsts[m]:5.2f} s, generation best {min(c):.3f} s, "
                  f"median {np.median(c):.3f} s ({evs[m].devices} devices)", flush=True)
    rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=os.path.dirname(os.path.dirname(jaxtyre.__file__)),
                         capture_output=True, text=True).stdout.strip()
    out = {"population": a.population, "tests": list(meas), "rows": rows, "jaxtyre_revision": rev,
           "jaxtyre_path": os.path.dirname(jaxtyre.__file__), "cpu_count": os.cpu_count(),
           "machine": platform.platform(), "python": sys.version.split()[0], "jax": jax.__version__,
           "stamp_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    if a.out:
        tmp = a.out + ".tmp"
        with open(tmp, "w") as fh:
            json.dump(out, fh, indent=1)
        os.replace(tmp, a.out)


if __name__ == "__main__":
    main()
