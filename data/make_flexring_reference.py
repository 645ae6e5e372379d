"""Make the flexible ring reference cleat test set (the virtual test rig the rigid ring models are fitted to).

Tyre frey_ps2 as a flexible ring (`--model flexring`, 100 segments x 5 blocks, the stored
calibration), fixed axle, the default 9.5 x 19 mm cleat, 0.5 s recorded at 2000 Hz, the
wheel centre over the cleat at 0.25 s; speeds 10, 20, 40 km/h; loads 4000 and 5778 N
(`data/flexring/`), and one held-out test that is not fitted, 30 km/h at 4900 N
(`data/flexring_holdout/`, to compare a fitted rigid ring with the flexible ring at a speed
and load it has not seen). No noise (the seeds compare against FTire simulations, not
measurements).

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
written sample. What remains on the flat lead-in is a steady ripple at the frequency of the
belt's segments passing the contact, V / (2 pi r_belt / segments) (134 Hz at 10 km/h,
537 Hz at 40 km/h): +-11..13 N in Fx at 10 km/h, below 2 N in Fx elsewhere, 2-5 N in Fz;
its harmonics above 1000 Hz show aliased (<= 1.2 N), block passing (its 5th harmonic)
<= 0.3 N. It is a property of the 100-segment ring and is left in (no filter: the samples
are the model's point values, as `jaxtyre simulate` writes them; the cleat response has no
content above 1000 Hz worth an anti-aliasing filter: at 40 km/h its 2000 Hz samples are
within 8 N of its 20 kHz peaks). Rolling, the fixed axle (set at the height that carries
the load in the static solve) carries 0.2-0.7 % more than the nominal load (5801 N at
10 km/h, 5815 N at 40 km/h for 5778 N).

The cleat response of the 100-segment ring depends on where its segments are when the
cleat arrives (20.7 mm segments, a 19 mm cleat): at 40 km/h and 5778 N the Fx maximum is
1617, 1407 and 1253 N and the Fz maximum 7259, 7428 and 7420 N for the cleat reached
0, 1/4 and 1/2 of a segment passing later. The lead-in length sets that phase too, so the
40 km/h peaks differ from the set's previous version (unsettled, 0.25 s lead-in) by more
than its lead-in did.

Every file starts with `#` lines: how the same trace is made with `jaxtyre simulate` (the
samples from `LEAD_IN_S` on of that command's run, time shifted), the lead-in's Fx and Fz
(t < 0.15 s) and their ripple, the model's discretisation, step and static facts, its
parameters. Each folder's `index.csv` lists its files with their
`--measured FILE@speed=..,load=..` options.

Run: .venv/bin/python data/make_flexring_reference.py   (about 3 minutes on 2 cores)
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import sys
import time

import numpy as np

import jaxtyre  # noqa: F401
from jaxtyre.scenario import Scenario, simulate, trace_features

SPEEDS_KMH = (10.0, 20.0, 40.0)
LOADS_N = (4000.0, 5778.0)
HOLDOUT = ((30.0, 4900.0),)  # (speed km/h, load N): not part of the fitted set
DURATION_S = 0.5  # s, recorded
T_OBSTACLE_S = 0.25  # s, in the recorded time
SAMPLE_RATE = 2000.0
LEAD_IN_S = 0.5  # s, simulated before the recorded window and not written (the tyre settles)
LEAD_IN_CHECK_S = 0.15  # s, the recorded flat lead-in summarised in the header
SEGMENTS, BLOCKS = 100, 5
HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "flexring")
OUT_HOLDOUT = os.path.join(HERE, "flexring_holdout")
COLUMNS = ("t_s", "x_m", "Fx_N", "Fz_N", "Fz_road_N")


def file_name(speed: float, load: float) -> str:
    return f"cleat_{speed:g}kmh_{load:g}N.csv"


def command(speed: float, load: float) -> str:
    """The `jaxtyre simulate` run whose samples from `LEAD_IN_S` on are the file."""
    return (f"jaxtyre simulate --model flexring --tyre frey_ps2 --rig fixed-axle --road cleat "
            f"--speed {speed:g} --load {load:g} --duration {DURATION_S + LEAD_IN_S:g} "
            f"--t-obstacle {T_OBSTACLE_S + LEAD_IN_S:g} --sample-rate {SAMPLE_RATE:g} "
            f"--segments {SEGMENTS} --blocks {BLOCKS}")


def same_trace(speed: float, load: float) -> str:
    return (f"the samples from {LEAD_IN_S:g} s on of `{command(speed, load)}`, "
            f"t_s shifted by -{LEAD_IN_S:g} s and x_m measured from there")


def ripple(t, y, f):
    """Amplitude (N) of the sinusoid at `f` (Hz) in `y`, fitted with a mean and a slope."""
    A = np.stack([np.ones_like(t), t, np.sin(2 * math.pi * f * t), np.cos(2 * math.pi * f * t)], axis=1)
    c = np.linalg.lstsq(A, y, rcond=None)[0]
    return float(math.hypot(c[2], c[3]))


def make_one(speed: float, load: float, out_dir: str) -> dict:
    scn = Scenario(model="flexring", tyre="frey_ps2", rig="fixed-axle", road="cleat", speed_kmh=speed,
                   load=load, duration=DURATION_S + LEAD_IN_S, t_obstacle=T_OBSTACLE_S + LEAD_IN_S,
                   sample_rate=SAMPLE_RATE, segments=SEGMENTS, blocks=BLOCKS)
    full, summary, _ = simulate(scn)  # the same path as `jaxtyre simulate`
    if not summary["ok"]:
        raise RuntimeError(f"flexring run at {speed} km/h, {load} N failed")
    i0 = int(round(LEAD_IN_S * SAMPLE_RATE))
    t = np.linspace(0.0, DURATION_S, int(round(DURATION_S * SAMPLE_RATE)) + 1)  # the recorded times, exact
    if not np.allclose(full["t_s"][i0:] - LEAD_IN_S, t, rtol=0.0, atol=1e-9):
        raise RuntimeError("the run's samples are not on the recorded grid")
    cols = {"t_s": t, "x_m": full["x_m"][i0:] - full["x_m"][i0]}
    cols.update({c: full[c][i0:] for c in ("Fx_N", "Fz_N", "Fz_road_N")})
    p = summary["params"]
    V = speed / 3.6
    f_seg = V / (2 * math.pi * p["r_belt"] / p["n_seg"])
    lead = t < LEAD_IN_CHECK_S
    fx, fz = cols["Fx_N"][lead], cols["Fz_N"][lead]
    lead_text = (f"Fx {fx.min():.1f} .. {fx.max():.1f} N (mean {fx.mean():.1f}, +-{ripple(t[lead], fx, f_seg):.1f} N "
                 f"at {f_seg:.1f} Hz), Fz {fz.min():.1f} .. {fz.max():.1f} N (mean {fz.mean():.1f}, "
                 f"+-{ripple(t[lead], fz, f_seg):.1f} N at {f_seg:.1f} Hz)")
    buf = io.StringIO()
    buf.write(f"# flexible ring reference cleat test, made by data/make_flexring_reference.py; "
              f"the same trace: {same_trace(speed, load)}\n")
    buf.write(f"# settled lead-in: the first {LEAD_IN_S:g} s of the run (flat road) are not written; over "
              f"t < {LEAD_IN_CHECK_S:g} s here {lead_text}; the ripple is the belt's {p['n_seg']} segments passing "
              f"the contact, V / (2 pi r_belt / segments) = {f_seg:.1f} Hz (harmonics above "
              f"{SAMPLE_RATE / 2:g} Hz aliased), not filtered\n")
    buf.write(f"# segments {summary['segments']}, blocks/segment {summary['blocks_per_segment']}, "
              f"dt {summary['solver']['dt_s']:.6g} s, static deflection {summary['static']['deflection_m']:.6g} m, "
              f"contact length {summary['static']['contact_length_m']:.6g} m\n")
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
    f = trace_features(cols)
    print(f"{file_name(speed, load)}: Fz max {f['Fz_max_N']:.1f} N, Fx {f['Fx_min_N']:.1f} .. {f['Fx_max_N']:.1f} N; "
          f"lead-in {lead_text}; run {summary['run_s']:.2f} s", file=sys.stderr)
    return {"file": file_name(speed, load), "speed_kmh": speed, "load_N": load, "command": command(speed, load),
            "features": f}


def write_set(out_dir: str, tests) -> None:
    os.makedirs(out_dir, exist_ok=True)
    rows = [make_one(s, l, out_dir) for s, l in tests]
    rel = os.path.relpath(out_dir, os.path.dirname(HERE))
    with open(os.path.join(out_dir, "index.csv"), "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["file", "speed_kmh", "load_N", "measured_arg", "command"])
        for r in rows:
            w.writerow([r["file"], r["speed_kmh"], r["load_N"],
                        f"{rel}/{r['file']}@speed={r['speed_kmh']:g},load={r['load_N']:g}", r["command"]])


def main() -> None:
    t0 = time.perf_counter()
    write_set(OUT, [(s, l) for l in LOADS_N for s in SPEEDS_KMH])
    write_set(OUT_HOLDOUT, HOLDOUT)
    print(f"wall {time.perf_counter() - t0:.0f} s", file=sys.stderr)


if __name__ == "__main__":
    main()
