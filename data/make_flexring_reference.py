"""Make the flexible ring reference cleat test set (the virtual test rig the rigid ring models are fitted to).

Tyre frey_ps2 as a flexible ring (`--model flexring`, 100 segments x 5 blocks, the stored
calibration), fixed axle, the default 9.5 x 19 mm cleat, 0.5 s, 2000 Hz, the wheel centre
over the cleat at 0.25 s; speeds 10, 20, 40 km/h; loads 4000 and 5778 N. No noise (the
seeds compare against FTire simulations, not measurements).

Every file starts with `#` lines: the exact `jaxtyre simulate` command that gives the same
trace, the model's discretisation, step and static facts. `data/flexring/index.csv` lists
the files with their `--measured FILE@speed=..,load=..` options.

Run: .venv/bin/python data/make_flexring_reference.py   (about a minute)
"""

from __future__ import annotations

import csv
import io
import json
import os
import sys

import jaxtyre  # noqa: F401
from jaxtyre.scenario import simulate
from jaxtyre.scenario import Scenario

SPEEDS_KMH = (10.0, 20.0, 40.0)
LOADS_N = (4000.0, 5778.0)
HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "flexring")
COLUMNS = ("t_s", "x_m", "Fx_N", "Fz_N", "Fz_road_N")


def file_name(speed: float, load: float) -> str:
    return f"cleat_{speed:g}kmh_{load:g}N.csv"


def command(speed: float, load: float) -> str:
    return (f"jaxtyre simulate --model flexring --tyre frey_ps2 --rig fixed-axle --road cleat "
            f"--speed {speed:g} --load {load:g} --duration 0.5 --sample-rate 2000 --segments 100 --blocks 5")


def make_one(speed: float, load: float) -> dict:
    scn = Scenario(model="flexring", tyre="frey_ps2", rig="fixed-axle", road="cleat", speed_kmh=speed,
                   load=load, duration=0.5, segments=100, blocks=5)
    cols, summary, _ = simulate(scn)  # the same path as `jaxtyre simulate`
    if not summary["ok"]:
        raise RuntimeError(f"flexring run at {speed} km/h, {load} N failed")
    buf = io.StringIO()
    buf.write(f"# flexible ring reference cleat test, made by data/make_flexring_reference.py; the same trace: {command(speed, load)}\n")
    buf.write(f"# segments {summary['segments']}, blocks/segment {summary['blocks_per_segment']}, "
              f"dt {summary['solver']['dt_s']:.6g} s, static deflection {summary['static']['deflection_m']:.6g} m, "
              f"contact length {summary['static']['contact_length_m']:.6g} m\n")
    buf.write("# parameters: " + json.dumps(summary["params"]) + "\n")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for i in range(len(cols["t_s"])):
        w.writerow([repr(float(cols[c][i])) for c in COLUMNS])
    path = os.path.join(OUT, file_name(speed, load))
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        fh.write(buf.getvalue())
    os.replace(tmp, path)
    f = summary["features"]
    print(f"{file_name(speed, load)}: Fz max {f['Fz_max_N']:.1f} N, Fx {f['Fx_min_N']:.1f} .. {f['Fx_max_N']:.1f} N, "
          f"run {summary['run_s']:.2f} s", file=sys.stderr)
    return {"file": file_name(speed, load), "speed_kmh": speed, "load_N": load, "command": command(speed, load),
            "features": f}


def main() -> None:
    os.makedirs(OUT, exist_ok=True)
    rows = [make_one(s, l) for l in LOADS_N for s in SPEEDS_KMH]
    with open(os.path.join(OUT, "index.csv"), "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["file", "speed_kmh", "load_N", "measured_arg", "command"])
        for r in rows:
            w.writerow([r["file"], r["speed_kmh"], r["load_N"],
                        f"data/flexring/{r['file']}@speed={r['speed_kmh']:g},load={r['load_N']:g}", r["command"]])


if __name__ == "__main__":
    main()
