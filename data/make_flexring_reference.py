"""Make the flexible ring reference cleat test set (the virtual test rig the rigid ring models are fitted to).

Tyre frey_ps2 as a flexible ring (`--model flexring`, 100 segments x 5 blocks, the stored
calibration), fixed axle, the default 9.5 x 19 mm cleat, 0.5 s recorded at 2000 Hz, the
wheel centre over the cleat at 0.25 s; speeds 10, 20, 40 km/h; loads 4000 and 5778 N
(`data/flexring/`), and one held-out test that is not fitted, 30 km/h at 4900 N
(`data/flexring_holdout/`, to compare a fitted rigid ring with the flexible ring at a speed
and load it has not seen). No noise (the seeds compare against FTire simulations, not
measurements).

**Integrator.** The committed files were written with velocity Verlet at 5e-5 s (`models.flexring.integrator`'s
`"verlet"` scheme, the only one then). Since 2026-12-24 `jaxtyre simulate` and this script use the
`"imex"` scheme at 1.25e-4 s, whose cleat traces differ from Verlet's by a few newtons
(`docs/results/flexring_schemes.md`); the files are kept as they were, the fits of the docs were
made to them.

**Settled lead-in.** Like a rig, the files record the tyre after it has settled on the
flat road. The flexible ring starts from its frictionless, undamped steady-rolling shape
with unsheared tread blocks and the spin V / r_belt; once rolling, the dampers and the
tread friction load it with forces that start does not carry (the steady spin is also
0.2 % slower, but starting at it changes nothing at 40 km/h), so it first rings (Fx up to
390 N peak to peak at 40 km/h in the first 50 ms, Fz rising by 7-37 N) and then settles
slowly: the remaining drift falls about e-fold per 75-90 ms at 10 and 40 km/h, below 2 N
after 0.25-0.35 s and below 1 N after 0.3-0.45 s (runs with a 0.9 s lead-in). So each test is
simulated for `LEAD_IN_S` = 0.5 s more, the cleat `LEAD_IN_S` later, and only the samples
from `LEAD_IN_S` on are written, `t_s` shifted by -`LEAD_IN_S` (the files run 0 .. 0.5 s,
the cleat at 0.25 s) and `x_m` the distance the wheel centre has travelled since the first
written sample. What remains on the flat lead-in of each run is a steady ripple at the frequency of
the belt's segments passing the contact, V / (2 pi r_belt / segments) (134 Hz at 10 km/h,
537 Hz at 40 km/h): +-11..13 N in Fx at 10 km/h, below 2 N in Fx elsewhere, 2-5 N in Fz;
the phase average below cancels it in the files but for its harmonics 16, 32, ... (the
files' lead-in ripple at the segment frequency is at most 0.1 N). No filter: the samples are the
mean of the runs' point values as `jaxtyre simulate` writes them (the cleat response has no
content above 1000 Hz worth an anti-aliasing filter: at 40 km/h a run's 2000 Hz samples are
within 8 N of its 20 kHz peaks). Rolling, the fixed axle (set at the height that carries the
load in the static solve) carries 0.2-0.7 % more than the nominal load (5801 N at 10 km/h,
5815 N at 40 km/h for 5778 N, run 0).

**Segment-phase average.** A real tyre has no segments, but the 100-segment ring's cleat
response depends on where its segments (20.7 mm, 5 blocks each; the cleat 19 mm) are when
the cleat arrives. So each file is the mean, sample by sample (`Fx_N`, `Fz_N`, `Fz_road_N`),
of `N_PHASE` = 16 runs k = 0..15 that differ only in that phase: run k starts from the
steady-rolling static shape solved with the rim, and the belt on it, turned forward by
theta = k/16 of a segment angle (2 pi / 100), `static_solve(..., theta=)`, and otherwise
is run 0 (the same rig, step and road; the cleat at the same time and
place, so the written samples stay at t = 0, 0.0005, ... s with the cleat at 0.25 s), as if the
cleat came k/16 of a segment passing (2 pi r_belt / 100 / V) later. All 7 x 16 runs are one
batch (`phase_runs`): one build, the slowest test's command (10 km/h, 4000 N; its road, on the
same 1 mm grid as every command's, serves up to 40 km/h), every member at its test's speed and
load with its own start. Run 0 of a file is its `jaxtyre simulate` command's run (its own
build and road) within 1.5e-8 N at every sample (`COMPARE_RUN0=1` measures it, 2026-12-18);
a turn by a whole segment reproduces it within 2e-7 N (10 and 40 km/h,
5778 N). The phase spread (max - min over the 16 runs) is 265-814 N in the
Fx maximum, 159-522 N in the Fx minimum and 49-124 N in the Fz maximum (every file's header
lists the 16 values; measured 2026-12-18 with the seed 002 Eq. 3 tread blocks; the figures
that follow are from the set before them, stiffer blocks), not only at 40 km/h: at 40 km/h, 5778 N Fx max 1010 .. 1617 N, Fx min
-1175 .. -949 N, Fz max 7236 .. 7454 N; at 10 km/h, 5778 N 710 .. 1191, -1003 .. -800,
6892 .. 6952 N. Against run 0 alone the mean moves the peaks by up to -341 N (Fx max at
40 km/h, 5778 N: 1617 -> 1276 N), +219 N (Fx min there, -1175 -> -956 N) and +117 N (Fz max at
40 km/h, 4000 N: 5449 -> 5566 N). The phase dependence is rough, not a sinusoid: over 16 phases
its largest harmonics are the 5th (the blocks, a fifth of a segment) and the 4th, up to 250 and
180 N in Fx at a sample, so a
4-run average (k/4) leaves up to 250 N in Fx and 65 N in Fz at a sample (its Fx max at
40 km/h, 5778 N is 1138 .. 1361 N depending on which 4 phases) and an 8-run one up to 68 N and
15 N; the 16-run mean is within 17 N (Fx) and 8 N (Fz) at every sample of a 32-run mean, and
its peaks within 10 N (measured at 10 and 40 km/h, 5778 N). Each run's fixed axle is set where
its own start carries the load, so the runs' rolling loads differ by up to 13 N (the standing
ring's stiffness depends on the phase; static deflections differ by up to 0.05 mm).

Every file starts with `#` lines: the rule that forms its runs (run 0 is a `jaxtyre simulate`
command, whose samples from `LEAD_IN_S` on are taken, time shifted), the phase spread (each
run's Fx max, Fx min and Fz max) and the mean's peaks against run 0's, the lead-in's Fx and
Fz (t < 0.15 s) and their ripple, the model's discretisation, step and static facts, its
parameters. Each folder's `index.csv` lists its files with their
`--measured FILE@speed=..,load=..` options and run 0's command.

Run: .venv/bin/python data/make_flexring_reference.py   (28 s on the 2 quiet cores, 2026-12-18:
import 2.5 s, the build 7 s, 112 starts 4.5 s while the simulations compile on the other core,
the 112 runs 14 s as one vmapped batch, `flexring_batch.build_batch`, split over one XLA CPU
device per core; 169 s as 7 builds and batches, 664 s before the forces' x/z layout, 1085 s as
112 single runs; STATS_JSON=FILE also writes the measured spreads to FILE, FLEXRING_REF_OUT=DIR
writes the files into DIR/flexring and DIR/flexring_holdout instead, to compare; COMPARE_RUN0=1
then runs each file's command on its own and reports run 0's largest difference from it)
"""

from __future__ import annotations

import os

# one BLAS thread: the static solves' LU (LAPACK via OpenBLAS) takes 1 ms alone but 20-70 ms when its
# threads share 2 busy cores with XLA and other jobs; before NumPy or JAX load it
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import csv
import io
import json
import math
import sys
import time

import numpy as np

import jax

import jaxtyre.cpu  # noqa: E402

jaxtyre.cpu.configure()  # the command line's settings (jaxtyre/cpu.py), before JAX starts

import jaxtyre  # noqa: F401
from jaxtyre.fit import default_cpu_devices
from jaxtyre.models import build
from jaxtyre.models.flexring.batch import build_batch
from jaxtyre.models.flexring.static import contact_length
from jaxtyre.scenario import Scenario
from jaxtyre.trace import trace_columns, trace_features

N_CPU = default_cpu_devices()  # one XLA CPU device per core (before JAX starts): each file's batch splits over them
if N_CPU:
    jax.config.update("jax_num_cpu_devices", N_CPU)

SPEEDS_KMH = (10.0, 20.0, 40.0)
LOADS_N = (4000.0, 5778.0)
HOLDOUT = ((30.0, 4900.0),)  # (speed km/h, load N): not part of the fitted set
DURATION_S = 0.5  # s, recorded
T_OBSTACLE_S = 0.25  # s, in the recorded time
SAMPLE_RATE = 2000.0
LEAD_IN_S = 0.5  # s, simulated before the recorded window and not written (the tyre settles)
LEAD_IN_CHECK_S = 0.15  # s, the recorded flat lead-in summarised in the header
SEGMENTS, BLOCKS = 100, 5
N_PHASE = 16  # runs per file, the belt turned by k / N_PHASE of a segment (k = 0 .. N_PHASE - 1), averaged
HERE = os.path.dirname(os.path.abspath(__file__))
OUT_ROOT = os.environ.get("FLEXRING_REF_OUT") or HERE  # FLEXRING_REF_OUT=DIR writes DIR/flexring, DIR/flexring_holdout
OUT = os.path.join(OUT_ROOT, "flexring")
OUT_HOLDOUT = os.path.join(OUT_ROOT, "flexring_holdout")
COLUMNS = ("t_s", "x_m", "Fx_N", "Fz_N", "Fz_road_N")
AVERAGED = ("Fx_N", "Fz_N", "Fz_road_N")
PEAKS = (("Fx max", "Fx_max_N"), ("Fx min", "Fx_min_N"), ("Fz max", "Fz_max_N"))


def file_name(speed: float, load: float) -> str:
    return f"cleat_{speed:g}kmh_{load:g}N.csv"


def command(speed: float, load: float) -> str:
    """The `jaxtyre simulate` run whose samples from `LEAD_IN_S` on are run 0 of the file."""
    return (f"jaxtyre simulate --model flexring --tyre frey_ps2 --rig fixed-axle --road cleat "
            f"--speed {speed:g} --load {load:g} --duration {DURATION_S + LEAD_IN_S:g} "
            f"--t-obstacle {T_OBSTACLE_S + LEAD_IN_S:g} --sample-rate {SAMPLE_RATE:g} "
            f"--segments {SEGMENTS} --blocks {BLOCKS}")


def same_trace(speed: float, load: float, t_seg: float) -> str:
    return (f"the phase average: the mean of {N_PHASE} runs with the belt's segment phase shifted by "
            f"k/{N_PHASE} of a segment (k = 0..{N_PHASE - 1}), {', '.join(AVERAGED)} averaged sample by sample; "
            f"run k: the samples from {LEAD_IN_S:g} s on of `{command(speed, load)}`, "
            f"t_s shifted by -{LEAD_IN_S:g} s and x_m measured from there, its start (the steady-rolling static "
            f"shape, the axle height carrying the load) solved with the rim and belt turned forward by "
            f"theta = k/{N_PHASE} x 2 pi/{SEGMENTS} rad (run 0 is that command's run, to rounding; all runs of the "
            f"set are one batch of one build with the starts of static_solve(..., theta=), "
            f"data/make_flexring_reference.py's phase_runs), so the cleat meets the belt k/{N_PHASE} of a segment passing "
            f"(2 pi r_belt / {SEGMENTS} / V = {1e3 * t_seg:.4g} ms) later")


def ripple(t, y, f):
    """Amplitude (N) of the sinusoid at `f` (Hz) in `y`, fitted with a mean and a slope."""
    A = np.stack([np.ones_like(t), t, np.sin(2 * math.pi * f * t), np.cos(2 * math.pi * f * t)], axis=1)
    c = np.linalg.lstsq(A, y, rcond=None)[0]
    return float(math.hypot(c[2], c[3]))


def scenario(speed: float, load: float) -> Scenario:
    """The `command(speed, load)` scenario."""
    return Scenario(model="flexring", tyre="frey_ps2", rig="fixed-axle", road="cleat", speed_kmh=speed,
                    load=load, duration=DURATION_S + LEAD_IN_S, t_obstacle=T_OBSTACLE_S + LEAD_IN_S,
                    sample_rate=SAMPLE_RATE, segments=SEGMENTS, blocks=BLOCKS)


def phase_runs(tests):
    """Per test (speed km/h, load N) of `tests`: its `N_PHASE` full runs (trace columns, 0 ..
    `DURATION_S` + `LEAD_IN_S`), run 0's summary and the starts' info.

    One build (`jaxtyre.build` of the slowest test's command: its road, on the same grid as
    every command's, serves up to 4x its speed) and one batch of all the tests' runs
    (`flexring_batch.build_batch`, vmapped, the build's step; each member at its test's speed
    and load): run k of a test starts from the steady-rolling static shape solved with the rim
    at theta = k / N_PHASE of a segment angle, so the belt's segments stand k/N_PHASE of a segment
    further on at every moment, as if the cleat came that much of a segment passing later, while
    the cleat is met at the same time and place. Run 0 of a test is its command's run to rounding
    (`compare_run0`).
    """
    slow = min(tests)
    t0 = time.perf_counter()
    b = build(scenario(*slow))
    t1 = time.perf_counter()
    p = b.params
    members = [(s, l, k) for s, l in tests for k in range(N_PHASE)]
    fb = build_batch(b, speeds_kmh=[m[0] for m in members], loads=[m[1] for m in members],
                     thetas=[m[2] / N_PHASE * p.dphi for m in members])
    if fb.dt != b.dt:
        raise RuntimeError(f"the phase runs' common step {fb.dt} s is not the build's {b.dt} s")
    t2 = time.perf_counter()
    tr = jax.block_until_ready(fb())
    t3 = time.perf_counter()
    print(f"build {t1 - t0:.1f} s, {len(fb)} starts (the simulations compiling meanwhile) {t2 - t1:.1f} s, "
          f"{len(fb)} runs {t3 - t2:.1f} s on {fb.devices} device(s)", file=sys.stderr)
    out = {}
    q0 = np.asarray(fb.start.q0)
    for j, (speed, load) in enumerate(tests):
        runs, starts = [], []
        for k in range(N_PHASE):
            i = j * N_PHASE + k
            m = fb.member(tr, i)
            if not bool(m.ok):
                raise RuntimeError(f"flexring run at {speed} km/h, {load} N, phase {k}/{N_PHASE} failed")
            cols = trace_columns(m, "fixed-axle")
            for c in ("t_s", "x_m"):
                if runs and not np.array_equal(cols[c], runs[0][c]):
                    raise RuntimeError(f"phase {k}: {c} differs from run 0")
            runs.append(cols)
            info = fb.members[i]
            starts.append({"theta_rad": info["theta_rad"], "deflection_m": info["deflection_m"],
                           "z_axle_m": float(q0[i, -3])})
        # what the header needs of run 0: the discretisation and step (the batch's, every test's), its static facts
        summary = {"features": trace_features(runs[0]), "segments": p.n_seg, "blocks_per_segment": p.n_blocks,
                   "solver": {"dt_s": fb.dt}, "params": b.model.summary(b)["params"],
                   "static": {"deflection_m": starts[0]["deflection_m"],
                              "contact_length_m": contact_length(p, b.road, fb.start.q0[j * N_PHASE])}}
        out[(speed, load)] = (runs, summary, starts)
    return out


def compare_run0(speed: float, load: float, runs) -> dict:
    """Run 0 of a test against its command's own run (`jaxtyre.build(...)()`, its own build and
    road): the largest differences (N) in Fx, Fz, Fz_road."""
    cols = trace_columns(build(scenario(speed, load))(), "fixed-axle")
    return {c: float(np.max(np.abs(cols[c] - runs[0][c]))) for c in AVERAGED}


def make_one(speed: float, load: float, out_dir: str, runs, summary, starts) -> dict:
    i0 = int(round(LEAD_IN_S * SAMPLE_RATE))
    t = np.linspace(0.0, DURATION_S, int(round(DURATION_S * SAMPLE_RATE)) + 1)  # the recorded times, exact
    full = runs[0]
    if not np.allclose(full["t_s"][i0:] - LEAD_IN_S, t, rtol=0.0, atol=1e-9):
        raise RuntimeError("the run's samples are not on the recorded grid")
    cut = [{c: r[c][i0:] for c in AVERAGED} | {"t_s": t} for r in runs]
    cols = {"t_s": t, "x_m": full["x_m"][i0:] - full["x_m"][i0]}
    cols.update({c: np.mean([r[c] for r in cut], axis=0) for c in AVERAGED})
    per_run = [trace_features(r) for r in cut]
    f = trace_features(cols)
    p = summary["params"]
    V = speed / 3.6
    t_seg = (2 * math.pi * p["r_belt"] / p["n_seg"]) / V
    f_seg = 1.0 / t_seg
    lead = t < LEAD_IN_CHECK_S
    fx, fz = cols["Fx_N"][lead], cols["Fz_N"][lead]
    rip0 = {c: ripple(t[lead], cut[0][c][lead], f_seg) for c in ("Fx_N", "Fz_N")}
    mean_lead = [float(np.mean(r["Fz_N"][lead])) for r in cut]
    lead_text = (f"Fx {fx.min():.1f} .. {fx.max():.1f} N (mean {fx.mean():.1f}, +-{ripple(t[lead], fx, f_seg):.1f} N "
                 f"at {f_seg:.1f} Hz), Fz {fz.min():.1f} .. {fz.max():.1f} N (mean {fz.mean():.1f}, "
                 f"+-{ripple(t[lead], fz, f_seg):.1f} N at {f_seg:.1f} Hz)")
    stats = {}
    for name, key in PEAKS:
        v = [r[key] for r in per_run]
        stats[key] = {"runs": v, "spread": max(v) - min(v), "mean_trace": f[key], "change": f[key] - v[0]}
    spread_text = "; ".join(
        f"{name} {min(s['runs']):.1f} .. {max(s['runs']):.1f} N (spread {s['spread']:.1f} N; runs k = 0..{N_PHASE - 1}: "
        f"{', '.join(f'{x:.1f}' for x in s['runs'])})" for (name, key), s in zip(PEAKS, stats.values()))
    mean_text = ", ".join(f"{name} {s['mean_trace']:.1f} N ({s['change']:+.1f} N against run 0 alone)"
                          for (name, key), s in zip(PEAKS, stats.values()))
    defl = [s["deflection_m"] for s in starts]
    buf = io.StringIO()
    buf.write(f"# flexible ring reference cleat test, made by data/make_flexring_reference.py; "
              f"{same_trace(speed, load, t_seg)}\n")
    buf.write(f"# phase spread, the belt's discretisation artefact that the average removes but for its phase "
              f"harmonics {N_PHASE}, {2 * N_PHASE}, ... (max - min over the {N_PHASE} runs): {spread_text}; "
              f"the mean written here: {mean_text}\n")
    buf.write(f"# settled lead-in: the first {LEAD_IN_S:g} s of each run (flat road) are not written; over "
              f"t < {LEAD_IN_CHECK_S:g} s here {lead_text}; the belt's {p['n_seg']} segments passing the contact "
              f"(V / (2 pi r_belt / segments) = {f_seg:.1f} Hz) ripple each run by +-{rip0['Fx_N']:.1f} N in Fx, "
              f"+-{rip0['Fz_N']:.1f} N in Fz (run 0), which the phase shifts cancel in the mean but for the "
              f"ripple's harmonics {N_PHASE}, {2 * N_PHASE}, ...; not filtered; the runs' lead-in Fz means "
              f"{min(mean_lead):.1f} .. {max(mean_lead):.1f} N (each run's axle height carries the load at its "
              f"start phase)\n")
    buf.write(f"# segments {summary['segments']}, blocks/segment {summary['blocks_per_segment']}, "
              f"dt {summary['solver']['dt_s']:.6g} s, static deflection {defl[0]:.6g} m "
              f"(runs k = 0..{N_PHASE - 1}: {min(defl):.6g} .. {max(defl):.6g} m), "
              f"contact length {summary['static']['contact_length_m']:.6g} m (run 0)\n")
    buf.write("# parameters: " + json.dumps(p) + "\n")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for i in range(len(t)):
        w.writerow([repr(float(cols[c][i])) for c in COLUMNS])
    path = os.path.join(out_dir, file_name(speed, load))
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        fh.write(buf.getvalue())
    os.replace(tmp, path)
    print(f"{file_name(speed, load)}: mean Fz max {f['Fz_max_N']:.1f} N, Fx {f['Fx_min_N']:.1f} .. {f['Fx_max_N']:.1f} N; "
          f"phase spread {spread_text}; mean vs run 0: {mean_text}; lead-in {lead_text}", file=sys.stderr)
    return {"file": file_name(speed, load), "speed_kmh": speed, "load_N": load, "command": command(speed, load),
            "features": f, "stats": stats, "lead_fz_means": mean_lead, "deflections": defl}


def write_set(out_dir: str, tests, made) -> None:
    os.makedirs(out_dir, exist_ok=True)
    rows = [make_one(s, l, out_dir, *made[(s, l)]) for s, l in tests]
    STATS.extend(rows)
    rel = os.path.join("data", os.path.basename(out_dir))  # as stored in the repository
    with open(os.path.join(out_dir, "index.csv"), "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["file", "speed_kmh", "load_N", "measured_arg", "command"])
        for r in rows:
            w.writerow([r["file"], r["speed_kmh"], r["load_N"],
                        f"{rel}/{r['file']}@speed={r['speed_kmh']:g},load={r['load_N']:g}", r["command"]])


STATS: list = []  # what make_one measured, per file (printed; `STATS_JSON` writes it to a file)


def main() -> None:
    t0 = time.perf_counter()
    fitted = [(s, l) for l in LOADS_N for s in SPEEDS_KMH]
    made = phase_runs(fitted + list(HOLDOUT))
    write_set(OUT, fitted, made)
    write_set(OUT_HOLDOUT, HOLDOUT, made)
    print(f"wall {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    if os.environ.get("COMPARE_RUN0"):  # run 0 of each test against its command's own run
        for s, l in fitted + list(HOLDOUT):
            d = compare_run0(s, l, made[(s, l)][0])
            STATS.append({"run0_vs_command": {"speed_kmh": s, "load_N": l, **d}})
            print(f"{file_name(s, l)}: run 0 - command's run, max |diff| " + ", ".join(f"{c} {v:.3g} N" for c, v in d.items()),
                  file=sys.stderr)
    if os.environ.get("STATS_JSON"):
        with open(os.environ["STATS_JSON"], "w") as fh:
            json.dump(STATS, fh, indent=1)


if __name__ == "__main__":
    main()
