"""The flexible ring's speed: one run, and a batch of runs of one build (`flexring.batch`).

The scenario is `benchmarks/run.py`'s flexring section: frey_ps2, 100 segments x 5 blocks,
fixed axle, the default 9.5 x 19 mm cleat, 10 km/h, 5778 N, through the model interface
(`jt.build(...)()`: the traced steady-rolling start and the integrator's scan), `duration` s.

- `flexring_rtf`: the single run's wall time / simulated time (s per simulated s), best of
  3 after the compiling first call;
- `flexring_batch_rtf`: a batch of `batch` members (`build_batch`: speeds and loads on a grid,
  10 .. 40 km/h x 4000 .. 5778 N, each member's own static start; one common step), wall
  time / (`batch` x `duration`): per member and simulated second, best of `repeats` after the
  first call (`build_batch` compiles the simulations while it solves the starts: `batch_build_s`
  holds both, `batch_compile_s` what the first call took beyond a run). The batch's simulations
  are split over the process's JAX devices
  (`--cpu-devices N` makes N XLA CPU devices; JAX's default CPU client has one; `make bench`
  measures both ways).

Wall times on shared cores are noisy: the load average before and after and the CPU time
of this process come with them. `measure()` returns a dict; as a script it prints it as JSON:

    .venv/bin/python benchmarks/flexring_bench.py [--batch 64] [--duration 0.5] [--cpu-devices 2] [--one-thread]
"""

from __future__ import annotations

import os

# one BLAS thread: the static solves' LU (LAPACK via OpenBLAS) takes 1 ms alone but 20-70 ms when its
# threads share 2 busy cores with XLA and other jobs; before NumPy or JAX load it
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import os
import time

import jaxtyre.cpu  # noqa: E402

jaxtyre.cpu.configure()  # the command line's settings (jaxtyre/cpu.py), before JAX starts


def _load():
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def _grid(batch: int, lo: float, hi: float, lo2: float, hi2: float):
    """`batch` (speed, load) pairs on a near-square grid over [lo, hi] x [lo2, hi2]."""
    import math

    import numpy as np

    n1 = max(1, int(math.floor(math.sqrt(batch))))
    while batch % n1:
        n1 -= 1
    n2 = batch // n1
    a = np.linspace(lo, hi, n2) if n2 > 1 else np.array([lo])
    b = np.linspace(lo2, hi2, n1) if n1 > 1 else np.array([hi2])
    return [(float(x), float(y)) for y in b for x in a]


def measure(batch: int = 64, duration: float = 0.5, repeats: int = 1, speeds=(10.0, 40.0),
            loads=(4000.0, 5778.0)) -> dict:
    """Time one flexring cleat run and a batch of `batch` (see the module docstring)."""
    import jax

    import jaxtyre as jt
    from jaxtyre.models.flexring.batch import build_batch

    out = {"scenario": {"model": "flexring", "tyre": "frey_ps2", "rig": "fixed-axle", "road": "cleat",
                        "speed_kmh": 10.0, "load_N": 5778.0, "segments": 100, "blocks": 5, "duration_s": duration},
           "loadavg_start": _load(), "devices": len(jax.devices()), "backend": jax.default_backend()}
    cpu0 = time.process_time()
    scn = jt.Scenario(model="flexring", segments=100, duration=duration)
    t0 = time.perf_counter()
    b = jt.build(scn)
    t1 = time.perf_counter()
    jax.block_until_ready(b())  # compiles and runs once
    t2 = time.perf_counter()
    runs = []
    for _ in range(3):
        t = time.perf_counter()
        jax.block_until_ready(b())
        runs.append(time.perf_counter() - t)
    steps = b.solver.run.steps_per_sample * round(scn.duration * scn.sample_rate)
    out.update(flexring_rtf=min(runs) / duration, build_s=t1 - t0, compile_s=max((t2 - t1) - min(runs), 0.0),
               run_s=runs, dt_s=b.dt, steps=steps, us_per_step=1e6 * min(runs) / steps)

    members = _grid(batch, speeds[0], speeds[1], loads[0], loads[1])
    t3 = time.perf_counter()
    fb = build_batch(b, speeds_kmh=[m[0] for m in members], loads=[m[1] for m in members])
    t4 = time.perf_counter()
    jax.block_until_ready(fb())
    t5 = time.perf_counter()
    bruns = []
    for _ in range(max(1, repeats)):
        t = time.perf_counter()
        tr = jax.block_until_ready(fb())
        bruns.append(time.perf_counter() - t)
    w = min(bruns)
    out.update(flexring_batch_rtf=w / (batch * duration), batch=batch, batch_build_s=t4 - t3,
               batch_compile_s=max((t5 - t4) - w, 0.0), batch_run_s=bruns, batch_dt_s=fb.dt, batch_steps=fb.steps,
               batch_us_per_member_step=1e6 * w / (batch * fb.steps), batch_devices=fb.devices,
               batch_ok=int(sum(bool(x) for x in jax.device_get(tr.ok))),
               batch_composition={"varied": ["speed_kmh", "load_N"],
                                  "speed_kmh": sorted({m[0] for m in members}),
                                  "load_N": sorted({m[1] for m in members}),
                                  "members": f"{len({m[0] for m in members})} speeds x {len({m[1] for m in members})} loads",
                                  "own_steps_s": sorted({m["dt_own_s"] for m in fb.members})},
               loadavg_end=_load(), cpu_s=time.process_time() - cpu0)
    return out


def main() -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--duration", type=float, default=0.5)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--cpu-devices", type=int, default=None, help="XLA CPU devices (default: JAX's, one)")
    ap.add_argument("--one-thread", action="store_true",
                    help="XLA's CPU pool of one thread, as `jaxtyre simulate` runs (jaxtyre/cpu.py)")
    a = ap.parse_args()
    if a.cpu_devices:
        import jax

        jax.config.update("jax_num_cpu_devices", a.cpu_devices)  # before the backend starts
    one = False
    if a.one_thread:
        from jaxtyre.cpu import one_thread

        one = one_thread()
    res = measure(a.batch, a.duration, a.repeats)
    res["one_thread_client"] = one
    print(json.dumps(res))
    return res


if __name__ == "__main__":
    main()
