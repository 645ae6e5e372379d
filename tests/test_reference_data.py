"""The flexible ring reference cleat files (`data/flexring/`, `data/flexring_holdout/`) as written.

The files were written with velocity Verlet at 5e-5 s (before 2026-12-24); "run 0 is that command's
run, to rounding" held for the code that wrote them, and today's default imex scheme gives traces a few
newtons from it (`docs/results/flexring_schemes.md`; `data/make_flexring_reference.py`, "Integrator").

Read from the CSVs only (no simulation): every file's flat lead-in is settled, its header
says truthfully which `jaxtyre simulate` run its run 0 is cut from, that it is the mean of
`N_PHASE` runs with the belt's segment phase shifted and their spread, and its index row matches it.

Bounds (N), from measuring the set's runs with 0.9 s lead-ins (`data/make_flexring_reference.py`'s
docstring): after the script's 0.5 s settling lead-in the start transient is below 1 N, and on
these files the least-squares drift over 0.05 .. 0.15 s is <= 0.2 N in Fx and <= 0.3 N in Fz,
the first 30 ms' mean is within 0.5 N (Fx) and 0.1 N (Fz) of the later lead-in's, and its peak
deviation within 0.3 N of the later one (the belt's segment-passing ripple, up to +-12.5 N in Fx
at 10 km/h, is the same throughout). The bounds leave a margin of 2-5x over that; every file
of the set's earlier version (its unsettled start) failed them: Fx drifts of 1.1 .. 34 N,
first-30-ms means off by up to 33 N (Fx) and 10 N (Fz), first peaks 7 .. 130 N (Fx) and
8 .. 31 N (Fz) above the later ones.
"""

from __future__ import annotations

import argparse
import csv
import os
import re
import shlex

import numpy as np
import pytest

from jaxtyre.cli import COMMANDS, _scenario
from jaxtyre.measurement import parse_measured_arg, read_measured

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SETS = {"data/flexring": 6, "data/flexring_holdout": 1}  # folder -> number of files
DURATION_S, T_OBSTACLE_S, RATE = 0.5, 0.25, 2000.0
DRIFT_MAX = {"Fx_N": 1.0, "Fz_N": 1.0}  # N, linear drift over LATE
FIRST_MEAN_MAX = {"Fx_N": 1.5, "Fz_N": 1.0}  # N, |mean over FIRST - mean over LATE|
FIRST_PEAK_MARGIN = {"Fx_N": 2.0, "Fz_N": 1.0}  # N, peak deviation over FIRST beyond LATE's
FIRST = (0.0, 0.03)  # s
LATE = (0.05, 0.15)  # s
N_PHASE = 16  # runs averaged per file, the belt's segment phase shifted by k/16 of a segment
SAME_TRACE = re.compile(r"run k: the samples from (?P<s>[0-9.]+) s on of `(?P<cmd>jaxtyre simulate [^`]+)`, "
                        r"t_s shifted by -(?P<s2>[0-9.]+) s and x_m measured from there")
PHASE_AVERAGE = re.compile(r"the phase average: the mean of (?P<n>[0-9]+) runs with the belt's segment phase shifted "
                           r"by k/(?P<d>[0-9]+) of a segment \(k = 0\.\.(?P<kmax>[0-9]+)\), "
                           r"Fx_N, Fz_N, Fz_road_N averaged sample by sample")
PHASE_SPREAD = re.compile(r"^# phase spread[^:]*: Fx max [-0-9.]+ \.\. [-0-9.]+ N \(spread (?P<fx_max>[0-9.]+) N; "
                          r"runs k = 0\.\.(?P<kmax>[0-9]+): (?P<runs>[-0-9., ]+)\)")


def _rows():
    out = []
    for folder, n in SETS.items():
        with open(os.path.join(ROOT, folder, "index.csv"), newline="") as fh:
            rows = list(csv.DictReader(fh))
        assert len(rows) == n, folder
        out += [(folder, r) for r in rows]
    return out


ROWS = _rows()
IDS = [r["file"] for _, r in ROWS]


@pytest.mark.parametrize("folder,row", ROWS, ids=IDS)
def test_lead_in_is_settled(folder, row):
    cols = read_measured(os.path.join(ROOT, folder, row["file"]))
    t = cols["t_s"]
    np.testing.assert_allclose(t, np.arange(t.size) / RATE, rtol=0, atol=1e-12)
    assert t[-1] == pytest.approx(DURATION_S)
    first = (t >= FIRST[0]) & (t < FIRST[1])
    late = (t >= LATE[0] - 1e-9) & (t <= LATE[1] + 1e-9)
    for c in ("Fx_N", "Fz_N"):
        y = cols[c]
        drift = np.polyfit(t[late], y[late], 1)[0] * (LATE[1] - LATE[0])
        assert abs(drift) < DRIFT_MAX[c], (c, drift)
        m = y[late].mean()
        assert abs(y[first].mean() - m) < FIRST_MEAN_MAX[c], (c, y[first].mean(), m)
        peak_first, peak_late = np.abs(y[first] - m).max(), np.abs(y[late] - m).max()
        assert peak_first < peak_late + FIRST_PEAK_MARGIN[c], (c, peak_first, peak_late)
    # the lead-in carries about the nominal load (the rolling fixed axle: up to 1 % more)
    load = float(row["load_N"])
    assert 0.0 < cols["Fz_N"][late].mean() / load - 1.0 < 0.01


@pytest.mark.parametrize("folder,row", ROWS, ids=IDS)
def test_header_command_parses(folder, row):
    path = os.path.join(ROOT, folder, row["file"])
    with open(path) as fh:
        first_line = fh.readline()
    m = SAME_TRACE.search(first_line)
    assert m, first_line
    lead = float(m["s"])
    assert float(m["s2"]) == lead and lead > 0
    argv = shlex.split(m["cmd"])
    assert argv[:2] == ["jaxtyre", "simulate"]
    parser = argparse.ArgumentParser(prog="jaxtyre simulate", exit_on_error=False)
    COMMANDS["simulate"][1](parser)  # the simulate command's own options
    scn = _scenario(parser.parse_args(argv[2:]))
    assert (scn.model, scn.tyre, scn.rig, scn.road) == ("flexring", "frey_ps2", "fixed-axle", "cleat")
    assert (scn.segments, scn.blocks, scn.sample_rate) == (100, 5, RATE)
    assert scn.duration == pytest.approx(DURATION_S + lead)
    assert scn.t_obstacle == pytest.approx(T_OBSTACLE_S + lead)
    speed, load = float(row["speed_kmh"]), float(row["load_N"])
    assert (scn.speed_kmh, scn.load) == (speed, load)
    assert row["file"] == f"cleat_{speed:g}kmh_{load:g}N.csv"
    assert row["command"] == m["cmd"]
    # the phase average: N_PHASE runs, the belt turned by k/N_PHASE of a segment, and their spread
    a = PHASE_AVERAGE.search(first_line)
    assert a, first_line
    assert (int(a["n"]), int(a["d"]), int(a["kmax"])) == (N_PHASE, N_PHASE, N_PHASE - 1)
    with open(path) as fh:
        spread_line = [fh.readline() for _ in range(2)][1]
    sp = PHASE_SPREAD.search(spread_line)
    assert sp, spread_line
    runs = [float(v) for v in sp["runs"].split(",")]
    assert int(sp["kmax"]) == N_PHASE - 1 and len(runs) == N_PHASE
    assert float(sp["fx_max"]) == pytest.approx(max(runs) - min(runs), abs=0.11)
    file_arg, opts = parse_measured_arg(row["measured_arg"])
    assert file_arg == f"{folder}/{row['file']}" and opts == {"speed": speed, "load": load}
    # x_m: the distance the wheel centre has travelled since the first sample
    with open(path, newline="") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].startswith("#")]
    head = rows[0]
    x = np.array([float(r[head.index("x_m")]) for r in rows[1:]])
    t = np.array([float(r[head.index("t_s")]) for r in rows[1:]])
    assert x[0] == 0.0
    np.testing.assert_allclose(x, speed / 3.6 * t, rtol=0, atol=1e-9)
