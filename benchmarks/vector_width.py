"""XLA's CPU vector width, side by side: the population path compiled at 256 and at 512 bits.

`jaxtyre.cpu.prefer_wide_vectors` asks XLA for 512-bit vectors on an AVX-512 CPU. This
measures what that buys: `jax.jit(jax.vmap(built.solver.run))` over the `make bench` population
(the default cleat test, couplings drawn as `benchmarks/run.py` draws them, sharded over one
XLA CPU device per core as `jaxtyre fit` runs), compiled twice in one process with the
per-compile option `xla_cpu_prefer_vector_width` = 256 (XLA's default) and 512, then called
in turn (`--rounds` pairs) so that the machine's drift moves both alike. Reports per
population: compile times, best and median call, the median of the pairs' time ratios, and
the largest force difference between the two (0 when bitwise the same).

    .venv/bin/python benchmarks/vector_width.py --out docs/results/vector_width.json
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--populations", type=int, nargs="+", default=[256, 1024, 2048])
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)

    import jaxtyre  # noqa: F401  (float64; the import-time width is overridden per compile below)
    from jaxtyre.cpu import has_avx512
    from jaxtyre.fit import default_cpu_devices

    import jax

    n_dev = default_cpu_devices()
    if n_dev:
        jax.config.update("jax_num_cpu_devices", n_dev)
    import numpy as np

    import run as R
    from jaxtyre.scenario import Scenario
    from jaxtyre.models import build

    b = build(Scenario())
    rows = []
    for n in a.populations:
        P, axes, road = R.shard(R.make_population(b, n), b.road)
        fv = jax.jit(jax.vmap(b.solver.run, in_axes=(axes, None, None)))
        comp, outs, times = {}, {}, {}
        for w in (256, 512):
            t0 = time.perf_counter()
            comp[w] = fv.lower(P, None, road).compile({"xla_cpu_prefer_vector_width": str(w)})
            c = time.perf_counter() - t0
            outs[w] = jax.block_until_ready(comp[w](P, None, road))
            times[w] = {"compile_s": c, "calls_s": []}
        for _ in range(a.rounds):
            for w in (256, 512):
                t0 = time.perf_counter()
                jax.block_until_ready(comp[w](P, None, road))
                times[w]["calls_s"].append(time.perf_counter() - t0)
        pair = [x / y for x, y in zip(times[256]["calls_s"], times[512]["calls_s"])]
        diff = max(float(np.max(np.abs(np.asarray(outs[256].Fz) - np.asarray(outs[512].Fz)))),
                   float(np.max(np.abs(np.asarray(outs[256].Fx) - np.asarray(outs[512].Fx)))))
        row = {"population": n, "devices": len(jax.devices()),
               **{f"w{w}": {**t, "best_s": min(t["calls_s"]), "median_s": float(np.median(t["calls_s"])),
                            "sims_per_s_best": n / min(t["calls_s"])} for w, t in times.items()},
               "speedup_median_of_pairs": float(np.median(pair)), "speedup_min": min(pair), "speedup_max": max(pair),
               "max_force_difference_N": diff}
        rows.append(row)
        print(f"population {n:>5} on {row['devices']} device(s): 256-bit best {row['w256']['best_s']:.3f} s "
              f"(median {row['w256']['median_s']:.3f}), 512-bit best {row['w512']['best_s']:.3f} s "
              f"(median {row['w512']['median_s']:.3f}); 512 is {row['speedup_median_of_pairs']:.2f}x "
              f"(pairs {row['speedup_min']:.2f}-{row['speedup_max']:.2f}); force difference {diff:.3g} N", flush=True)
    out = {"stamp": _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ"),
           "command": " ".join([os.path.relpath(sys.executable, os.path.dirname(HERE))] + sys.argv),
           "machine": R.machine(), "avx512": has_avx512(), "versions": R.versions(), "rounds": a.rounds,
           "scenario": "Scenario() defaults: RRT10, frey_ps2, fixed axle, cleat, 10 km/h, 5778 N, 0.5 s",
           "rows": rows}
    if a.out:
        tmp = a.out + ".tmp"
        with open(tmp, "w") as fh:
            json.dump(out, fh, indent=1)
        os.replace(tmp, a.out)
        print(f"wrote {a.out}")
    return out


if __name__ == "__main__":
    main()
