"""The flexible ring's two integration schemes on the default cleat pass: accuracy and the step limit.

frey_ps2, 100 segments x 5 blocks, fixed axle, the default 9.5 x 19 mm cleat, 10 km/h, 5778 N,
`--duration` s at 2000 Hz (the impact at 0.0745 s). Each run is compared with velocity Verlet
at a tenth of Verlet's own limit step (the reference): the largest difference of Fx and Fz over
the trace, and of the peak Fz and the Fx extremes. Then the `"imex"` scheme at its predicted step
limit times 1.0, 1.1, 1.25 (one step a sample): whether it stays finite.

    .venv/bin/python benchmarks/flexring_schemes.py [--duration 0.2] [--out docs/results/flexring_schemes.json]

Writes the JSON (temporary file, then rename) and prints the Markdown table of
`docs/results/flexring_schemes.md`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import jaxtyre.cpu  # noqa: E402

jaxtyre.cpu.configure()  # the command line's settings (jaxtyre/cpu.py), before JAX starts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=0.2)
    ap.add_argument("--out", default="docs/results/flexring_schemes.json")
    args = ap.parse_args()

    import jax
    import numpy as np

    import jaxtyre as jt
    from jaxtyre.models.flexring.scenario import build_flex
    from jaxtyre.models.flexring.integrator import make_flex_simulator
    from jaxtyre.models.flexring.static import longest_step

    dur = args.duration
    b = build_flex(jt.Scenario(model="flexring", duration=dur))
    p, road, q0, qd0, rig = b["params"], b["road"], b["q0"], b["qd0"], b["rig"]
    limit = {"imex": b["dt_limit"], "verlet": longest_step(p, road, q0, scheme="verlet")[0]}

    def run(scheme, dt, rate=2000.0):
        sim = make_flex_simulator(p, rig, dur, rate, dt, scheme=scheme)
        outs, _ = jax.jit(sim)(p, road, q0, qd0)
        return sim.dt, np.asarray(outs.Fx), np.asarray(outs.Fz)

    h_ref, fx_ref, fz_ref = run("verlet", limit["verlet"] / 10.0)
    rows = []
    for scheme, dt in (("verlet", 5e-5), ("imex", 5e-5), ("imex", 1e-4), ("imex", 1.25e-4), ("imex", 0.5e-3 / 3)):
        h, fx, fz = run(scheme, dt)
        rows.append({"scheme": scheme, "dt_s": h, "default": h == stable(scheme, limit),
                     "max_dFx_N": float(np.abs(fx - fx_ref).max()), "max_dFz_N": float(np.abs(fz - fz_ref).max()),
                     "d_peak_Fz_N": float(fz.max() - fz_ref.max()), "d_max_Fx_N": float(fx.max() - fx_ref.max()),
                     "d_min_Fx_N": float(fx.min() - fx_ref.min())})
    beyond = []
    for factor in (1.0, 1.1, 1.25):
        # one step a sample: a whole number of samples over the duration, the interval at most the step
        n = math.ceil(dur / (factor * limit["imex"]))
        h, fx, fz = run("imex", dur / n, rate=n / dur)
        bad = np.nonzero(~np.isfinite(fz) | (np.abs(fz) > 1e5))[0]
        beyond.append({"factor": h / limit["imex"], "dt_s": h, "finite": bool(bad.size == 0),
                       "blew_up_at_s": float(bad[0] * h) if bad.size else None})
    rec = {"scenario": {"tyre": "frey_ps2", "segments": 100, "blocks": 5, "rig": "fixed-axle", "road": "cleat",
                        "speed_kmh": 10.0, "load_N": 5778.0, "duration_s": dur, "sample_rate_hz": 2000.0},
           "reference": {"scheme": "verlet", "dt_s": h_ref},
           "peaks": {"Fz_N": float(fz_ref.max()), "Fx_max_N": float(fx_ref.max()), "Fx_min_N": float(fx_ref.min())},
           "stability_limit_s": limit, "runs": rows, "beyond_the_limit": beyond,
           "command": "python benchmarks/flexring_schemes.py --duration %g" % dur,
           "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    tmp = args.out + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(rec, fh, indent=1)
    os.replace(tmp, args.out)
    print("| scheme | step (s) | max abs dFx (N) | max abs dFz (N) | peak Fz (N) | max Fx (N) | min Fx (N) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print("| %s%s | %.4g | %.3g | %.3g | %+.3g | %+.3g | %+.3g |" % (
            r["scheme"], " (default)" if r["default"] else "", r["dt_s"], r["max_dFx_N"], r["max_dFz_N"],
            r["d_peak_Fz_N"], r["d_max_Fx_N"], r["d_min_Fx_N"]))
    print()
    print("reference: verlet at %.4g s; limits (s):" % h_ref, {k: round(v, 10) for k, v in limit.items()})
    for r in beyond:
        print("imex at %.3f x the limit (%.4g s): %s" % (r["factor"], r["dt_s"],
              "finite" if r["finite"] else "blew up at %.4f s" % r["blew_up_at_s"]))


def stable(scheme, limit):
    from jaxtyre.models.flexring.integrator import stable_step

    return stable_step(limit[scheme], 2000.0)


if __name__ == "__main__":
    main()
