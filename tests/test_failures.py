"""Failed simulations (`jaxtyre.failure`, exit status 3 of the command line).

A simulation that runs but cannot give a usable trace (a force non-finite or beyond
`jaxtyre.trace.MAX_FORCE`, or the solver stopped) ends `jaxtyre simulate` with exit
status 3 and exactly one stderr line naming the force, its value and the time; the trace
is withheld (no trace.csv, no trace.png) and summary.json says `"ok": false` with that
line as `"failure"`. Three ways to get there: a road, a stiffness, a step. The commands
run in-process, as in `test_cli.py`.
"""

from __future__ import annotations

import json
import math

import jax
import numpy as np
import pytest

from jaxtyre.cli import EXIT_SIMULATION_FAILED
from jaxtyre.failure import SimulationFailed, check_trace, describe_failure
from jaxtyre.trace import MAX_FORCE

jax.devices()  # start the backend outside the captured streams (see test_cli.py)

SHORT = ("--duration", "0.3", "--sample-rate", "1000")  # the cleat at 0.15 s


from helpers import cli  # noqa: E402  (shared: tests/helpers.py)


def assert_failed(rc, stdout, stderr, out, words) -> str:
    """Exit 3, one stderr line with `words`, no trace, summary.json with ok false and the line."""
    assert rc == EXIT_SIMULATION_FAILED == 3, f"exit status {rc}, stderr {stderr!r}"
    assert "Traceback" not in stderr and "Traceback" not in stdout
    lines = stderr.splitlines()
    assert len(lines) == 1 and stderr.endswith("\n"), f"want one line, got {stderr!r}"
    line = lines[0]
    assert line.startswith("jaxtyre simulate: simulation failed: ")
    for w in words:
        assert w in line, f"{w!r} not in {line!r}"
    assert not (out / "trace.csv").exists() and not (out / "trace.png").exists()
    with open(out / "summary.json") as fh:
        s = json.load(fh)
    assert s["ok"] is False and s["failure"] == line
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]  # no temporary left behind
    return line


def test_road_with_a_sample_1e9_m_high(tmp_path):
    road = tmp_path / "spike.csv"
    road.write_text("x_m,z_m\n-1.0,0.0\n-0.01,0.0\n0.0,1.0e9\n0.01,0.0\n9.0,0.0\n")
    out = tmp_path / "out"
    rc, so, se = cli("simulate", "--road", road, "--duration", "0.5", "--out", out)
    line = assert_failed(rc, so, se, out, ["exceeds 1e8 N", "at t = ", "RKC2", "step 0.0001 s"])
    print(line)


def test_absurd_stiffness_through_params_gets_a_step_that_holds(tmp_path):
    """k_vr = 1e9 N/m (560 x frey_ps2's: the tread all but welded to the ring): the automatic choice
    (the cheapest RKC2 step and stages that hold the linearised spectrum twice over: 6.1e-6 s, 2
    stages) integrates the cleat to the end."""
    toml = tmp_path / "stiff.toml"
    toml.write_text("k_vr = 1.0e9\n")
    out = tmp_path / "out"
    rc, so, se = cli("simulate", "--params", toml, *SHORT, "--out", out)
    assert rc == 0 and se == "", se
    s = json.loads((out / "summary.json").read_text())
    assert s["ok"] and s["solver"]["dt_s"] < 1e-4  # a shorter step than the stock tyre's


def test_too_long_dt_for_a_stiff_tyre_is_refused_with_a_step_that_works(tmp_path):
    """k_cr = 1e9 N/m: --dt 5e-5 s is refused (exit 2, one line) with the longest step that holds
    (6.02e-6 s); that step then runs."""
    toml = tmp_path / "stiff_cr.toml"
    toml.write_text("k_cr = 1.0e9\n")
    out = tmp_path / "out"
    rc, so, se = cli("simulate", "--params", toml, *SHORT, "--dt", "5e-5", "--out", out)
    assert rc == 2 and len(se.splitlines()) == 1 and "no RKC2 stage count" in se and not out.exists(), se
    advice = se.split("--dt <=")[1].split()[0]
    rc, so, se = cli("simulate", "--params", toml, *SHORT, "--dt", advice, "--out", out)
    assert rc == 0 and se == "" and (out / "trace.csv").exists(), se


def test_long_dt_for_the_stock_tyre_takes_more_stages(tmp_path):
    """For the stock tyre any --dt up to one output interval runs: the stages grow with the step
    (1e-3 s: twice the tread's -1.59e4 1/s is -31.9 in step units, past 6 stages' real interval
    of 22.9: 7 hold it)."""
    out = tmp_path / "out"
    rc, so, se = cli("simulate", *SHORT, "--dt", "1e-3", "--out", out)
    assert rc == 0 and se == "", se
    s = json.loads((out / "summary.json").read_text())
    assert s["solver"]["dt_s"] == pytest.approx(1e-3) and s["solver"]["stages"] >= 7


def test_a_failed_run_replaces_an_earlier_trace(tmp_path):
    """An earlier trace.csv in --out is removed: it would pass for the failed run's own."""
    road = tmp_path / "spike.csv"
    road.write_text("x_m,z_m\n-1.0,0.0\n-0.01,0.0\n0.0,1.0e9\n0.01,0.0\n9.0,0.0\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / "trace.csv").write_text("t_s,x_m,Fx_N,Fz_N\n0,0,0,1\n")
    rc, so, se = cli("simulate", "--road", road, "--duration", "0.5", "--out", out)
    assert_failed(rc, so, se, out, ["exceeds 1e8 N"])


# --------------------------------------------------------------------------
# describe_failure on hand-made traces
# --------------------------------------------------------------------------

T = np.linspace(0.0, 0.4, 5)


def test_describe_names_the_first_bad_sample():
    fx = np.array([0.0, 1.0, -2e9, np.nan, 0.0])
    fz = np.array([5e3, 5e3, 5e3, 1.2e16, 5e3])
    assert describe_failure(T, fx, fz, False) == "Fx = -2e9 N exceeds 1e8 N in magnitude at t = 0.2 s"
    fz[1] = 1.25e16
    assert describe_failure(T, fx, fz, False, "Tsit5") == "Fz = 1.25e16 N exceeds 1e8 N at t = 0.1 s (solver: Tsit5)"
    fx[0] = math.inf
    assert describe_failure(T, fx, fz, False).startswith("non-finite Fx at t = 0 s")


def test_describe_nan_and_limit_and_solver_stop():
    z = np.zeros(5)
    fz = np.full(5, 5e3)
    fz[4] = np.nan
    assert describe_failure(T, z, fz, True) == "non-finite Fz at t = 0.4 s"
    fz[4] = MAX_FORCE  # the limit itself is beyond
    assert "exceeds 1e8 N" in describe_failure(T, z, fz, True)
    fz[4] = 0.99 * MAX_FORCE
    assert describe_failure(T, z, fz, True) is None
    assert "solver stopped" in describe_failure(T, z, fz, False)


def test_check_trace_raises_one_line():
    with pytest.raises(SimulationFailed, match=r"^--measured a.csv: non-finite Fz at t = 0 s$"):
        check_trace(T, np.zeros(5), np.full(5, np.nan), True, what="--measured a.csv")
    check_trace(T, np.zeros(5), np.ones(5), True)  # a good trace passes


# --------------------------------------------------------------------------
# sensitivity and fit: a failed nominal / initial simulation is exit 3 before any work
# --------------------------------------------------------------------------

def _spike(tmp_path):
    road = tmp_path / "spike.csv"
    road.write_text("x_m,z_m\n-1.0,0.0\n-0.01,0.0\n0.0,1.0e9\n0.01,0.0\n9.0,0.0\n")
    return road


def assert_exit_3_one_line(rc, stdout, stderr, command, words):
    assert rc == 3, f"exit status {rc}, stderr {stderr!r}"
    assert "Traceback" not in stderr and "Traceback" not in stdout
    lines = stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"jaxtyre {command}: simulation failed: "), stderr
    for w in words:
        assert w in lines[0], f"{w!r} not in {lines[0]!r}"


def test_sensitivity_of_a_failed_nominal_trace(tmp_path):
    out = tmp_path / "out"
    rc, so, se = cli("sensitivity", "--road", _spike(tmp_path), "--duration", "0.5", "--out", out)
    assert_exit_3_one_line(rc, so, se, "sensitivity", ["the nominal trace", "exceeds 1e8 N", "at t = "])
    assert not out.exists()


def test_fit_whose_initial_simulation_fails_names_the_test_file(tmp_path):
    t = np.linspace(0.0, 0.5, 501)
    meas = tmp_path / "meas.csv"
    meas.write_text("t_s,Fx_N,Fz_N\n" + "".join(f"{float(x)!r},0.0,5778.0\n" for x in t))
    out = tmp_path / "out"
    rc, so, se = cli("fit", "--measured", meas, "--road", _spike(tmp_path), "--population", "4",
                     "--generations", "1", "--refine-steps", "0", "--no-progress",
                     "--out", out)
    assert_exit_3_one_line(rc, so, se, "fit", [f"--measured {meas} at the initial parameters", "exceeds 1e8 N"])
    assert not out.exists()
