"""The `jaxtyre simulate` command line against the public contract (design.md).

Every check reads the numbers back from the files the command wrote (trace.csv,
summary.json, trace.png), not from the library's internals. The commands run
in-process (`jaxtyre.cli.main`) so that they share one JAX runtime; one test runs
the installed console script to prove the exit status reaches the shell.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from jaxtyre.models.rigid_ring.modes import ROTATION_COUNTER_PHASE, ROTATION_IN_PHASE, ROTATION_ONE_BODY
from jaxtyre.models.rigid_ring.simulate import DEFAULT_DT

# Start JAX's backend now, outside any captured stream: a backend's one-time start-up
# warning (printed on some machines) must not count as a line of a command's stderr.
jax.devices()

LOAD = 5778.0  # N, the Frey cleat test
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
BASE_COLUMNS = ["t_s", "x_m", "Fx_N", "Fz_N"]
QC_COLUMNS = ["z_axle_m", "az_axle_ms2", "z_body_m", "az_body_ms2"]


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------


from helpers import cli  # noqa: E402  (shared: tests/helpers.py)


def read_trace(folder) -> tuple[list[str], dict[str, np.ndarray]]:
    with open(os.path.join(folder, "trace.csv"), newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    data = np.array([[float(c) for c in r] for r in rows[1:]])
    return header, {name: data[:, i] for i, name in enumerate(header)}


def read_json(path) -> dict:
    with open(path) as fh:
        return json.load(fh)


def read_summary(folder) -> dict:
    with open(os.path.join(folder, "summary.json")) as fh:
        return json.load(fh)


def assert_png(path) -> None:
    raw = Path(path).read_bytes()
    assert raw[:8] == PNG_SIGNATURE, f"{path} is not a PNG"
    assert raw[12:16] == b"IHDR"
    width, height = int.from_bytes(raw[16:20], "big"), int.from_bytes(raw[20:24], "big")
    assert width >= 200 and height >= 150
    import matplotlib.image

    img = matplotlib.image.imread(path)  # decodes the whole file: truncation would fail here
    assert img.shape[:2] == (height, width)
    assert float(np.ptp(img[..., :3])) > 0  # not a blank canvas


def simulate_ok(out, *args) -> tuple[list[str], dict, dict]:
    """Run `simulate ARGS --out OUT`, check the three files; (header, columns, summary)."""
    rc, stdout, stderr = cli("simulate", *args, "--out", out)
    assert rc == 0, stderr
    assert sorted(p.name for p in Path(out).iterdir()) == ["summary.json", "trace.csv", "trace.png"]
    header, cols = read_trace(out)
    summary = read_summary(out)
    assert_png(os.path.join(out, "trace.png"))
    assert header[:4] == BASE_COLUMNS
    for name, v in cols.items():
        assert np.all(np.isfinite(v)), f"{name} has non-finite samples"
    assert summary["ok"] is True
    assert summary["features"]["all_finite"] is True
    if summary["rig"] == "fixed-axle":  # settled on the flat lead-in: the static load
        assert abs(cols["Fz_N"][0] - summary["load_N"]) <= 0.02 * summary["load_N"]
    return header, cols, summary


_ACCEPTANCE: dict[str, Path] = {}


def acceptance_run(model: str, tmp_path_factory) -> Path:
    """The issue's acceptance case for `model`, run once per session."""
    if model not in _ACCEPTANCE:
        out = tmp_path_factory.mktemp(f"accept_{model}") / "out"
        rc, stdout, stderr = cli("simulate", "--model", model, "--tyre", "frey_ps2", "--rig", "fixed-axle",
                                 "--road", "cleat", "--speed", 10, "--load", LOAD, "--duration", 0.5, "--out", out)
        assert rc == 0, stderr
        assert stderr == ""
        assert str(out) in stdout  # the one-line report names the folder
        _ACCEPTANCE[model] = out
    return _ACCEPTANCE[model]


# --------------------------------------------------------------------------
# the acceptance case
# --------------------------------------------------------------------------


@pytest.mark.parametrize("model", ["rrt10", "rrt8", "rrt7"])
def test_acceptance_cleat(model, tmp_path_factory):
    out = acceptance_run(model, tmp_path_factory)
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "trace.csv", "trace.png"]

    text = (out / "trace.csv").read_text()
    assert text.startswith("t_s,x_m,Fx_N,Fz_N")
    header, cols = read_trace(out)
    assert len(set(header)) == len(header)
    t, x, fx, fz = (cols[c] for c in BASE_COLUMNS)
    for name, v in cols.items():
        assert np.all(np.isfinite(v)), name
    # sampled like a measurement: uniform time from 0 to the duration, 2000 Hz by default
    assert t[0] == 0.0 and t[-1] == pytest.approx(0.5)
    assert np.allclose(np.diff(t), 1 / 2000.0)
    # x_m: distance travelled by the wheel centre at 10 km/h
    assert x[0] == 0.0 and np.allclose(x, 10 / 3.6 * t, atol=1e-9)

    static = fz[0]
    assert abs(static - LOAD) <= 0.02 * LOAD
    assert fz.max() >= 1.05 * static  # the cleat raises the wheel load
    i_min, i_max = int(np.argmin(fx)), int(np.argmax(fx))
    assert fx[i_min] < 0 < fx[i_max]
    assert t[i_min] < t[i_max]  # pushed back first, then forward
    # the impact comes near the time the wheel centre passes the cleat (t_obstacle = duration / 2)
    assert 0.15 < t[int(np.argmax(fz))] < 0.35

    s = read_summary(out)
    for key in ("wall_s", "compile_s", "run_s"):
        assert isinstance(s[key], float) and s[key] >= 0.0, key
    assert s["wall_s"] >= s["compile_s"] + s["run_s"]
    assert s["ok"] is True
    f = s["features"]
    assert f["Fz_max_N"] == pytest.approx(fz.max(), rel=1e-12)
    assert f["Fx_min_N"] == pytest.approx(fx.min(), rel=1e-12)
    assert f["t_Fx_min_s"] < f["t_Fx_max_s"]
    assert s["model"] == model and s["load_N"] == LOAD

    assert_png(out / "trace.png")
    assert not list(out.glob("*.tmp")) and not list(out.glob(".*.tmp"))


def free_decay_poles(y, dt, rel_tol=1e-6):
    """Matrix pencil (Hua & Sarkar 1990): the damped poles in a free decay.

    Returns [(damped frequency Hz, decay rate 1/s, amplitude)], one per conjugate pair,
    ascending in frequency. The rank is cut where the Hankel matrix's singular values fall
    below `rel_tol` of the largest (the traces are round-trip exact floats, so noise-free).
    """
    n = len(y)
    L = n // 3
    Y = np.array([y[i:i + L + 1] for i in range(n - L)])
    _, s, vh = np.linalg.svd(Y, full_matrices=False)
    V = vh[: int(np.sum(s > rel_tol * s[0]))].T
    z = np.linalg.eigvals(np.linalg.pinv(V[:-1]) @ V[1:]).astype(complex)
    amp = np.linalg.lstsq(np.vander(z, n, increasing=True).T, y.astype(complex), rcond=None)[0]
    poles = np.log(z) / dt
    return sorted((abs(q.imag) / (2 * np.pi), -q.real, abs(a)) for q, a in zip(poles, amp) if q.imag > 0)


def test_models_differ_where_they_should(tmp_path_factory):
    """What each deletion removes shows in the free vibration after the cleat, against the
    modes of the linearised model (`jaxtyre modes`, an eigenanalysis independent of the
    time integration).

    After the rear cam leaves the cleat (the impact window ends at 0.308 s) the tyre rings
    freely on the flat road; the matrix pencil over 0.31 .. 0.45 s gives its poles.
    - Fz rings in the loaded belt-vertical mode. RRT7 has no c_z: it decays slower
      (measured 75.6 vs 88.0 1/s at 71.2 Hz, 0.859 of it).
    - Fx of RRT10 carries the belt wind-up mode (modes: damped 57.91 Hz, 77.7 1/s; measured
      57.93 Hz, 77.9 1/s, 7.8 N); RRT8 and RRT7 (rotation rigid) have no pole of a real share
      between 45 and 75 Hz (theirs: rim and ring rotation as one body 29.9 Hz, 57 N; fore-aft 97.5 Hz).
    Tolerances: the pencil on noise-free traces matches the eigenvalues to < 1 % (measured);
    asserted at 3 % on frequency and 5 % on decay rate.
    """
    cols = {m: read_trace(acceptance_run(m, tmp_path_factory))[1] for m in ("rrt10", "rrt8", "rrt7")}
    predicted = {}
    for m in cols:
        out = tmp_path_factory.mktemp(f"modes_{m}")
        rc, _, err = cli("modes", "--model", m, "--tyre", "frey_ps2", "--load", LOAD, "--out", out)
        assert rc == 0, err
        loaded = read_json(out / "modes.json")["loaded"]
        predicted[m] = {d["name"]: d for d in loaded}

    def damped(d):  # (damped frequency Hz, decay rate 1/s) of a mode from `jaxtyre modes`
        wn = 2 * np.pi * d["frequency_hz"]
        z = d["damping_ratio"]
        return wn * np.sqrt(1 - z * z) / (2 * np.pi), z * wn

    poles = {}
    for m, c in cols.items():
        t = c["t_s"]
        w = (t >= 0.31) & (t <= 0.45)
        dt = float(t[1] - t[0])
        poles[m] = {"Fz": free_decay_poles(c["Fz_N"][w] - c["Fz_N"][-1], dt),
                    "Fx": free_decay_poles(c["Fx_N"][w], dt)}

    # vertical damping: the Fz ring-down's decay rate, and RRT7's lack of c_z
    sigma = {}
    for m in cols:
        f_p, s_p = damped(predicted[m]["belt vertical (ring z)"])
        f, s, _ = max(poles[m]["Fz"], key=lambda p: p[2])  # the dominant pole
        assert f == pytest.approx(f_p, rel=0.03) and s == pytest.approx(s_p, rel=0.05), (m, f, s, f_p, s_p)
        sigma[m] = s
    assert sigma["rrt7"] < 0.95 * sigma["rrt10"], sigma  # c_z absent: slower decay (measured 0.885)
    assert sigma["rrt7"] < 0.95 * sigma["rrt8"], sigma

    # the wind-up mode (rim and ring counter-phase): in RRT10's Fx, absent from the rigid-rotation models
    f_w, s_w = damped(predicted["rrt10"][ROTATION_COUNTER_PHASE])
    near = [p for p in poles["rrt10"]["Fx"] if abs(p[0] / f_w - 1) < 0.03]
    assert len(near) == 1 and near[0][1] == pytest.approx(s_w, rel=0.05), (poles["rrt10"]["Fx"], f_w, s_w)
    assert near[0][2] > 1.0  # N: a real share of the ringing (measured 8 N beside 71 N of rim rotation)
    for m in ("rrt8", "rrt7"):
        assert ROTATION_COUNTER_PHASE not in predicted[m] and ROTATION_ONE_BODY in predicted[m]
        # no pole of a real share there: the pencil also returns sub-newton components (0.01-0.02 N,
        # decay 41 1/s, at 52 Hz in RRT10 and 60 Hz in RRT8 and RRT7 alike: not the wind-up)
        assert not [p for p in poles[m]["Fx"] if 45.0 < p[0] < 75.0 and p[2] > 1.0], (m, poles[m]["Fx"])
    removed = {m: read_summary(acceptance_run(m, tmp_path_factory))["removed_parameters"] for m in cols}
    assert removed["rrt10"] == []
    assert set(removed["rrt8"]) == {"k_theta", "c_theta"}
    assert set(removed["rrt7"]) == {"k_theta", "c_theta", "c_z"}


# --------------------------------------------------------------------------
# quarter car, road variants, parameter files
# --------------------------------------------------------------------------


def test_quarter_car_bump(tmp_path):
    out = tmp_path / "qc"
    header, cols, s = simulate_ok(out, "--rig", "quarter-car", "--road", "bump", "--speed", 20,
                                  "--duration", 0.3, "--sample-rate", 1000)
    assert header[:4] == BASE_COLUMNS
    for c in QC_COLUMNS:
        assert c in header, c
    z_axle, z_body = cols["z_axle_m"], cols["z_body_m"]
    assert abs(z_axle[0]) < 1e-9 and abs(z_body[0]) < 1e-9  # displacements from static
    assert np.ptp(z_axle) > 0.01  # a 10 cm bump lifts the axle by centimetres
    assert np.max(np.abs(cols["az_axle_ms2"])) > 1.0
    assert np.ptp(z_body) > 0.0
    assert s["quarter_car"] is not None and s["quarter_car"]["m_unsprung"] > 0
    # the wheel load at rest is what the quarter car's weight puts on the wheel (within 2 %)
    assert abs(cols["Fz_N"][0] - LOAD) <= 0.02 * LOAD


def test_quarter_car_from_params_file(tmp_path):
    """A tyre without quarter-car data gets one from --params when the file gives all four values.

    (Checked on the built scenario, without a solve: test_quarter_car_bump runs the rig.)
    """
    from jaxtyre.scenario import Scenario
    from jaxtyre.models import build

    qc = tmp_path / "qc.toml"
    qc.write_text("m_body = 400.0\nk_susp = 30000.0\nc_susp = 2000.0\nm_unsprung = 45.0\n")
    b = build(Scenario(rig="quarter-car", tyre="tno_205_60r15", params_file=str(qc), road="bump",
                       speed_kmh=20.0, duration=0.3, sample_rate=1000.0))
    assert b.extra.to_dict() == {"m_body": 400.0, "k_susp": 30000.0, "c_susp": 2000.0, "m_unsprung": 45.0}
    # three of the four are not enough: the error names what is missing
    qc.write_text("m_body = 400.0\nk_susp = 30000.0\nc_susp = 2000.0\n")
    rc, stdout, stderr = cli("simulate", "--rig", "quarter-car", "--tyre", "tno_205_60r15", "--params", qc,
                             "--out", tmp_path / "out")
    assert_one_error_line(rc, stdout, stderr, ["m_body"])
    assert not (tmp_path / "out").exists()


def test_default_step_adapts_to_a_stiff_tyre(tmp_path):
    """Without --dt, a tyre whose fastest mode no RKC2 stage count holds at the default step gets a shorter step."""
    params = tmp_path / "stiff.toml"
    params.write_text("k_contact = 1.0e9\n")
    _, cols, s = simulate_ok(tmp_path / "out", "--params", str(params), "--duration", 0.3, "--sample-rate", 1000)
    assert s["solver"]["dt_s"] < DEFAULT_DT
    assert cols["Fz_N"].max() > 1.05 * cols["Fz_N"][0]


def test_light_load_is_no_quarter_car_error_on_the_fixed_axle():
    """frey_ps2's quarter car cannot carry 300 N (body mass < 0); the fixed axle does not need it."""
    from jaxtyre.scenario import Scenario
    from jaxtyre.models import build

    b = build(Scenario(load=300.0, dt=5e-6, duration=0.3, sample_rate=1000.0))
    assert b.extra is None and b.scenario.load == 300.0


def test_road_step(tmp_path):
    header, cols, s = simulate_ok(tmp_path / "out", "--road", "step", "--height", 0.01, "--speed", 30,
                                  "--duration", 0.4, "--sample-rate", 1000)
    fz = cols["Fz_N"]
    # up a 1 cm step on a fixed axle the tyre is compressed 1 cm more: a lasting rise in load
    tail = fz[int(0.9 * len(fz)):]
    assert tail.mean() > 1.2 * fz[0]
    assert s["road_options"] == {"height": 0.01}


def test_road_rumble(tmp_path):
    header, cols, s = simulate_ok(tmp_path / "out", "--road", "rumble", "--depth", 0.01, "--count", 5,
                                  "--speed", 30, "--duration", 0.4, "--sample-rate", 1000)
    fz = cols["Fz_N"]
    assert fz.min() < 0.98 * fz[0]  # the grooves unload the wheel
    assert s["road_options"] == {"depth": 0.01, "count": 5}


def test_road_csv_file(tmp_path):
    """A sampled road (x_m, z_m) with a 1 cm bump; also runs a non-default, stable --dt."""
    x = np.linspace(-1.0, 6.0, 1401)
    z = np.where(np.abs(x - 1.0) < 0.1, 0.005 * (1 + np.cos(np.pi * (x - 1.0) / 0.1)), 0.0)
    path = tmp_path / "road.csv"
    path.write_text("x_m,z_m\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(x, z)))
    header, cols, s = simulate_ok(tmp_path / "out", "--road", path, "--speed", 30, "--duration", 0.4,
                                  "--sample-rate", 1000, "--dt", DEFAULT_DT / 2)
    fz = cols["Fz_N"]
    assert fz.max() > 1.05 * fz[0]
    assert s["solver"]["dt_s"] == DEFAULT_DT / 2
    # x_m is the distance travelled, from 0, whatever the file's first x
    assert cols["x_m"][0] == 0.0 and cols["x_m"][-1] == pytest.approx(30 / 3.6 * 0.4)


def test_cleat_bevel(tmp_path_factory, tmp_path):
    header, cols, s = simulate_ok(tmp_path / "out", "--road", "cleat", "--bevel", 0.003, "--speed", 10,
                                  "--load", LOAD, "--duration", 0.5)
    sharp = read_trace(acceptance_run("rrt10", tmp_path_factory))[1]
    assert s["road_options"] == {"bevel": 0.003}
    fz, fx = cols["Fz_N"], cols["Fx_N"]
    assert fz.max() >= 1.05 * fz[0]
    assert fx.min() < 0 < fx.max()
    # a chamfered cleat is a different road: the trace differs from the sharp one
    assert np.max(np.abs(fz - sharp["Fz_N"])) > 1.0


def test_params_override_changes_result_and_is_echoed(tmp_path_factory, tmp_path):
    base_dir = acceptance_run("rrt10", tmp_path_factory)
    base = read_summary(base_dir)
    k_z = 2.0 * base["params"]["k_z"]
    toml = tmp_path / "stiff.toml"
    toml.write_text(f"# doubled sidewall vertical stiffness\nk_z = {k_z!r}\n")
    out = tmp_path / "out"
    header, cols, s = simulate_ok(out, "--model", "rrt10", "--tyre", "frey_ps2", "--rig", "fixed-axle",
                                  "--road", "cleat", "--speed", 10, "--load", LOAD, "--duration", 0.5,
                                  "--params", toml)
    assert s["params"]["k_z"] == k_z
    others = {n: v for n, v in s["params"].items() if n != "k_z"}
    assert others == {n: v for n, v in base["params"].items() if n != "k_z"}
    fz_max_base = read_trace(base_dir)[1]["Fz_N"].max()
    fz_max = cols["Fz_N"].max()
    assert abs(cols["Fz_N"][0] - LOAD) <= 0.02 * LOAD  # still the static load
    assert abs(fz_max - fz_max_base) > 0.005 * fz_max_base  # a stiffer sidewall changes the peak


# --------------------------------------------------------------------------
# bad input: exit 2, one line naming the value, no traceback, nothing in --out
# --------------------------------------------------------------------------

# name -> (file name -> contents) written into the test's folder before the run
FILES = {
    "unknown.toml": "k_x = 1.0e6\nfoo = 3.0\n",
    "negative.toml": "k_z = -5.0\n",
    "nan.toml": "k_x = nan\n",
    "syntax.toml": "k_x = = 3\n",
    "stiff_contact.toml": "k_contact = 1.0e16\n",
    "stiff_twist.toml": "k_theta = 6.0e7\n",  # 1000 x frey_ps2's: a 2.5 kHz wind-up mode, lightly damped
    "unsorted.csv": "x_m,z_m\n0.0,0.0\n2.0,0.0\n1.0,0.0\n9.0,0.0\n",
    "nan.csv": "x_m,z_m\n-1.0,0.0\n0.0,nan\n9.0,0.0\n",
    "nocolumn.csv": "x_m,height_m\n-1.0,0.0\n9.0,0.0\n",
    "good.csv": "x_m,z_m\n-1.0,0.0\n9.0,0.0\n",
}

S = ("simulate", "--duration", 0.3, "--sample-rate", 1000)

# (id, arguments with {d} for the folder of the files, what the error line must name)
BAD = [
    ("unknown-model", S + ("--model", "rrt99"), ["rrt99", "--model"]),
    ("unknown-tyre", S + ("--tyre", "michelin_x"), ["michelin_x", "--tyre"]),
    ("unknown-rig", S + ("--rig", "drum"), ["drum", "--rig"]),
    ("unknown-road", S + ("--road", "moon"), ["moon", "--road"]),
    ("negative-speed", S + ("--speed", -5), ["--speed", "-5"]),
    ("infinite-speed", S + ("--speed", "inf"), ["--speed", "inf"]),
    ("zero-load", S + ("--load", 0), ["--load", "0"]),
    ("negative-load", S + ("--load", -100), ["--load", "-100"]),
    ("nan-load", S + ("--load", "nan"), ["--load", "nan"]),
    ("zero-duration", ("simulate", "--duration", 0), ["--duration", "0"]),
    ("negative-duration", ("simulate", "--duration", -1), ["--duration", "-1"]),
    ("nan-duration", ("simulate", "--duration", "nan"), ["--duration", "nan"]),
    ("params-unknown-name", S + ("--params", "{d}/unknown.toml"), ["unknown.toml", "foo"]),
    ("params-negative", S + ("--params", "{d}/negative.toml"), ["negative.toml", "k_z", "-5"]),
    ("params-nan", S + ("--params", "{d}/nan.toml"), ["nan.toml", "k_x", "nan"]),
    ("params-syntax", S + ("--params", "{d}/syntax.toml"), ["syntax.toml", "TOML"]),
    ("params-missing", S + ("--params", "{d}/absent.toml"), ["absent.toml"]),
    ("road-unsorted", S + ("--road", "{d}/unsorted.csv"), ["unsorted.csv", "increasing"]),
    ("road-nan", S + ("--road", "{d}/nan.csv"), ["nan.csv", "z_m", "nan"]),
    ("road-missing-column", S + ("--road", "{d}/nocolumn.csv"), ["nocolumn.csv", "z_m"]),
    ("road-too-short", S + ("--road", "{d}/good.csv", "--speed", 200), ["good.csv", "--duration"]),
    ("option-not-for-road", S + ("--road", "cleat", "--depth", 0.01), ["--depth", "cleat"]),
    ("option-not-for-file-road", S + ("--road", "{d}/good.csv", "--height", 0.01), ["height", "good.csv"]),
    ("t-obstacle-with-file-road", S + ("--road", "{d}/good.csv", "--t-obstacle", 0.1), ["--t-obstacle", "0.1"]),
    ("negative-cleat-height", S + ("--road", "cleat", "--height", -0.01), ["height", "-0.01"]),
    ("rumble-count-zero", S + ("--road", "rumble", "--count", 0), ["count", "0"]),
    ("rumble-count-not-int", S + ("--road", "rumble", "--count", "x"), ["--count", "'x'"]),
    ("step-without-height", S + ("--road", "step"), ["--height", "step"]),
    ("t-obstacle-late", S + ("--t-obstacle", 5), ["--t-obstacle", "5"]),
    ("t-obstacle-negative", S + ("--t-obstacle", -0.1), ["--t-obstacle", "-0.1"]),
    ("quarter-car-without-data", S + ("--rig", "quarter-car", "--tyre", "tno_205_60r15"),
     ["quarter-car", "tno_205_60r15"]),
    ("dt-coarser-than-samples", ("simulate", "--duration", 0.3, "--dt", 0.01), ["--dt", "0.01", "--sample-rate"]),
    ("dt-unstable", S + ("--params", "{d}/stiff_twist.toml", "--dt", 1e-4),
     ["dt = 0.0001", "no RKC2 stage count", "--dt <="]),
    ("dt-automatic-too-many-steps", S + ("--params", "{d}/stiff_contact.toml"),
     ["fastest mode", "steps", "--duration"]),
    ("dt-nan", S + ("--dt", "nan"), ["--dt", "nan"]),
    ("dt-negative", S + ("--dt", "-0.00001"), ["--dt", "-1e-05"]),
    ("too-many-samples", ("simulate", "--duration", 0.3, "--sample-rate", 1e9), ["--sample-rate", "1e+09"]),
    ("too-few-samples", ("simulate", "--duration", 0.3, "--sample-rate", 1), ["--sample-rate", "1 Hz"]),
    ("nan-sample-rate", ("simulate", "--sample-rate", "nan"), ["--sample-rate", "nan"]),
    ("unknown-option", S + ("--bogus", 1), ["--bogus"]),
    ("tyre-light-for-quarter-car", S + ("--rig", "quarter-car", "--load", 100), ["100", "m_body"]),
    # a value that looks like a file (an extension, a path separator) and is not there: "no such file"
    ("road-file-missing", S + ("--road", "nofile.csv"), ["--road 'nofile.csv': no such file"]),
    ("road-crg-missing", S + ("--road", "nofile.crg"), ["--road 'nofile.crg': no such file"]),
    ("road-path-missing", S + ("--road", "{d}/roads/profile"), ["--road '", "roads/profile': no such file"]),
    ("tyre-tir-missing", S + ("--tyre", "nofile.tir"), ["--tyre 'nofile.tir': no such file"]),
    ("tyre-toml-missing", S + ("--tyre", "{d}/nofile.toml"), ["--tyre '", "nofile.toml': no such file"]),
    ("params-file-missing", S + ("--params", "nofile.toml"), ["--params 'nofile.toml': no such file"]),
    ("modes-tyre-missing", ("modes", "--tyre", "nofile.tir"), ["jaxtyre modes", "--tyre 'nofile.tir': no such file"]),
    ("sensitivity-road-missing", ("sensitivity", "--road", "nofile.rdf"),
     ["jaxtyre sensitivity", "--road 'nofile.rdf': no such file"]),
    ("fit-measured-missing", ("fit", "--measured", "nofile.csv@speed=20"),
     ["jaxtyre fit", "--measured 'nofile.csv': no such file"]),
    ("fit-bounds-missing", ("fit", "--measured", "{d}/good.csv", "--bounds", "nofile.toml"),
     ["jaxtyre fit", "--bounds 'nofile.toml': no such file"]),
]


def _write_files(folder: Path) -> None:
    for name, text in FILES.items():
        (folder / name).write_text(text)


def _expand(args, folder) -> list[str]:
    return [str(a).replace("{d}", str(folder)) for a in args]


def assert_one_error_line(rc, stdout, stderr, names) -> None:
    assert rc == 2, f"exit status {rc}, stderr {stderr!r}"
    assert "Traceback" not in stderr and "Traceback" not in stdout
    lines = stderr.splitlines()
    assert len(lines) == 1 and stderr.endswith("\n"), f"want one line, got {stderr!r}"
    assert lines[0].startswith("jaxtyre")
    assert "error" in lines[0]
    for n in names:
        assert n in lines[0], f"{n!r} not named in {lines[0]!r}"


@pytest.mark.parametrize("args, names", [pytest.param(a, n, id=i) for i, a, n in BAD])
def test_bad_input(args, names, tmp_path):
    _write_files(tmp_path)
    out = tmp_path / "out"
    rc, stdout, stderr = cli(*_expand(args, tmp_path), "--out", out)
    assert_one_error_line(rc, stdout, stderr, names)
    assert not out.exists(), "--out was created for a command that failed on its input"


@pytest.mark.parametrize("case", ["unknown-model", "params-negative", "road-unsorted", "dt-unstable",
                                  "quarter-car-without-data"])
def test_bad_input_leaves_existing_out_alone(case, tmp_path):
    """An --out folder that exists keeps exactly what it had (no new files, no *.tmp)."""
    args, names = next((a, n) for i, a, n in BAD if i == case)
    _write_files(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / "trace.csv").write_text("t_s,x_m,Fx_N,Fz_N\n0,0,0,1\n")  # an earlier result
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    rc, stdout, stderr = cli(*_expand(args, tmp_path), "--out", out)
    assert_one_error_line(rc, stdout, stderr, names)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_step_limit_is_the_linearised_tyres_fastest_mode():
    """The step rule: RKC2 takes the fewest stages whose polynomial holds twice every eigenvalue of
    the loaded linearisation (as jaxtyre.modes has it) and the sliding rate 1/tau_s, the stiff ones
    damped; an explicit --dt no stage count can hold is refused with one that can."""
    from jaxtyre.models.rigid_ring import rkc
    from jaxtyre.models.rigid_ring.equations import MODELS, TAU_SLIDE
    from jaxtyre.models.rigid_ring.modes import linearise
    from jaxtyre.models.rigid_ring.step import STABILITY_MARGIN, fastest_rate, step_stages
    from jaxtyre.scenario import Scenario
    from jaxtyre.models.rigid_ring.tyres import tyre

    p, cfg = tyre("frey_ps2", LOAD), MODELS["rrt10"]
    a, _ = linearise(p, cfg, "loaded", LOAD)
    ev = np.concatenate([np.linalg.eigvals(a), [-1 / TAU_SLIDE]])
    assert fastest_rate(p, cfg, LOAD) == pytest.approx(float(np.max(np.abs(ev))), rel=1e-9)
    dt, s = step_stages(Scenario(), p, cfg)
    assert dt == pytest.approx(DEFAULT_DT)
    z = STABILITY_MARGIN * dt * ev
    r = np.abs(rkc.stability(s, z))
    assert np.all(r <= 1) and np.all(r[np.abs(z) >= 1] <= 1 - rkc.DAMPING / 4)
    r = np.abs(rkc.stability(s - 1, z))
    assert np.any(r > 1) or np.any(r[np.abs(z) >= 1] > 1 - rkc.DAMPING / 4)  # one stage fewer does not
    twist = p.replace(k_theta=1e3 * float(p.k_theta))
    with pytest.raises(ValueError, match="no RKC2 stage count") as e:
        step_stages(Scenario(dt=1e-4), twist, cfg)
    advice = float(str(e.value).split("--dt <=")[1].split()[0].rstrip("s"))
    assert step_stages(Scenario(dt=advice), twist, cfg)[0] <= advice


def test_out_is_a_file(tmp_path):
    target = tmp_path / "taken"
    target.write_text("not a folder\n")
    rc, stdout, stderr = cli(*S, "--out", target)
    assert_one_error_line(rc, stdout, stderr, ["--out", "taken"])
    assert target.read_text() == "not a folder\n"


def test_no_command():
    rc, stdout, stderr = cli()
    assert rc == 2 and len(stderr.splitlines()) == 1 and "simulate" in stderr


def test_console_script_exit_status(tmp_path):
    """The installed `jaxtyre` script: exit status 2 and one stderr line reach the shell."""
    script = Path(sys.executable).with_name("jaxtyre")
    if not script.exists():
        pytest.skip(f"console script not installed next to {sys.executable}")
    out = tmp_path / "X"
    r = subprocess.run([str(script), "simulate", "--speed", "-1", "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.splitlines()) == 1, r.stderr
    assert "--speed" in r.stderr and "-1" in r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists()


# --------------------------------------------------------------------------
# a newcomer's first ten minutes: help texts, defaults, labels, messages
# --------------------------------------------------------------------------


def _help(*command) -> str:
    """`jaxtyre [COMMAND] --help`'s text, its whitespace folded (argparse wraps to the terminal)."""
    rc, stdout, stderr = cli(*command, "--help")
    assert rc == 0, stderr
    return " ".join(stdout.split())


@pytest.mark.parametrize("command", [(), ("simulate",), ("modes",), ("fit",), ("sensitivity",), ("experiment",)],
                         ids=["jaxtyre", "simulate", "modes", "fit", "sensitivity", "experiment"])
def test_help_prints_its_text_not_a_format(command):
    """argparse %-formats help strings: a bare % once printed argparse's own dict into the top-level help."""
    text = _help(*command)
    assert "option_strings" not in text and "%(" not in text
    if not command:
        assert "+50 % study" in text


def test_each_command_offers_only_its_options():
    """--validate and --measured are fit's; --segments, --blocks the flexring's (sensitivity is the rigid ring's)."""
    sens, fit, sim, modes = _help("sensitivity"), _help("fit"), _help("simulate"), _help("modes")
    for flag in ("--validate", "--measured", "--segments", "--blocks", "--tydex", "--population"):
        assert flag not in sens, flag
    for flag in ("--validate", "--measured", "--bounds", "--population", "--segments"):
        assert flag in fit, flag
    assert "--validate" not in sim and "--segments" in sim and "--tydex" in sim
    assert "--road" not in modes and "--load" in modes
    # the default step, said once: help and README agree
    assert "at most 1e-4 s and at most one output interval" in sim
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    assert "at most 1e-4 s and at most one output interval" in " ".join(readme.split())
    rc, _, stderr = cli("sensitivity", "--validate", "x.csv")
    assert rc == 2 and "--validate" in stderr


def test_nominal_load_of_each_tyre(tmp_path):
    from jaxtyre.models.rigid_ring.tyres import TNO_TIR, nominal_load, nominal_load_source

    assert nominal_load_source("tno_205_60r15") == nominal_load_source(TNO_TIR) == "FNOMIN"
    assert nominal_load_source("tyre.toml") is None
    assert nominal_load("frey_ps2") == 5778.0  # the default it always was (REFERENCE_LOADS has 5778.09)
    assert nominal_load("tno_205_60r15") == 4000.0  # FNOMIN
    assert nominal_load("van_225_70r15c") == pytest.approx(5616.225)
    assert nominal_load(TNO_TIR) == 4000.0  # a .tir: its [VERTICAL] FNOMIN
    text = Path(TNO_TIR).read_text().replace("FNOMIN                   = 4000", "FNOMIN = 3500")
    assert "FNOMIN = 3500" in text
    (tmp_path / "light.tir").write_text(text)
    assert nominal_load(str(tmp_path / "light.tir")) == 3500.0
    (tmp_path / "tyre.toml").write_text("k_x = 1.0\n")
    assert nominal_load(str(tmp_path / "tyre.toml")) == 5778.0  # a parameter file states no load


@pytest.fixture(scope="module")
def tno_modes_default(tmp_path_factory):
    out = tmp_path_factory.mktemp("tno_modes") / "out"
    rc, stdout, stderr = cli("modes", "--tyre", "tno_205_60r15", "--out", out)
    assert rc == 0, stderr
    return read_json(out / "modes.json"), stdout


def test_modes_default_load_is_the_tyres_nominal(tno_modes_default, tmp_path):
    result, stdout = tno_modes_default
    assert result["load_N"] == 4000.0 and result["load_source"] == "default: tyre nominal"
    assert "load: 4000 N (the tyre's nominal load, FNOMIN)" in stdout.splitlines()
    assert "fixed axle at 4000 N" in stdout and "5778" not in stdout
    rc, stdout, stderr = cli("modes", "--tyre", "tno_205_60r15", "--load", 5000, "--out", tmp_path / "out")
    assert rc == 0, stderr
    result = read_json(tmp_path / "out" / "modes.json")
    assert result["load_N"] == 5000.0 and result["load_source"] == "--load"
    assert "load: 5000 N (--load)" in stdout.splitlines() and "fixed axle at 5000 N" in stdout


@pytest.mark.parametrize("model", ["rrt10", "rrt8", "rrt7"])
@pytest.mark.parametrize("name", ["frey_ps2", "tno_205_60r15", "van_225_70r15c"])
def test_mode_labels_are_unique(name, model):
    from jaxtyre.models.rigid_ring.equations import MODELS
    from jaxtyre.models.rigid_ring.modes import modes
    from jaxtyre.models.rigid_ring.tyres import nominal_load, tyre

    load = nominal_load(name)
    for cond in ("unloaded", "loaded"):
        names = [m["name"] for m in modes(tyre(name, load), MODELS[model], cond, load)]
        assert len(set(names)) == len(names), (cond, names)
        assert not any("#" in n for n in names), names  # unique by what moves, not by a counter
    loaded = [m["name"] for m in modes(tyre(name, load), MODELS[model], "loaded", load)]
    if model == "rrt10":  # rim and ring free to turn against each other: the pair, in phase below
        assert loaded.index(ROTATION_IN_PHASE) < loaded.index(ROTATION_COUNTER_PHASE)
    else:  # rotation rigid: one rotation mode
        assert ROTATION_ONE_BODY in loaded and ROTATION_IN_PHASE not in loaded


def test_tno_loaded_rotation_pair_in_phase_below_counter_phase(tno_modes_default):
    """The tno tyre's two loaded rotation modes (once both "belt windup (ring rotation)") are named
    by how the rim and the ring turn. Checked from the eigenvectors of the undamped linearisation:
    the lower (41.04 Hz) has the rim's and the ring's angular velocities in the same sense, the
    upper (132.99 Hz) in opposite senses, as for two inertias on springs."""
    from jaxtyre.models.rigid_ring.equations import MODELS
    from jaxtyre.models.rigid_ring.modes import DAMPERS, linearise
    from jaxtyre.models.rigid_ring.tyres import tyre

    result, stdout = tno_modes_default
    by = {m["name"]: m for m in result["loaded"]}
    lower, upper = by[ROTATION_IN_PHASE], by[ROTATION_COUNTER_PHASE]
    assert lower["frequency_hz"] == pytest.approx(41.04, abs=0.01)
    assert upper["frequency_hz"] == pytest.approx(132.99, abs=0.01)
    for m in (lower, upper):  # both rotations carry a real share: either name alone would mislead
        assert m["energy_share"]["rim rotation"] > 0.3 and m["energy_share"]["belt windup (ring rotation)"] > 0.3
    assert [line.split()[-2] for line in stdout.splitlines() if line.strip().startswith("rim and ring")] \
        == ["41.04", "132.99"]

    p = tyre("tno_205_60r15", 4000.0)
    a0, names = linearise(p.replace(**{n: 0.0 for n in DAMPERS}), MODELS["rrt10"], "loaded", 4000.0)
    lam, vec = np.linalg.eig(a0)
    for m, sense in ((lower, 1.0), (upper, -1.0)):
        k = int(np.argmin(np.abs(lam - 2j * np.pi * m["frequency_hz"])))
        v = vec[:, k]
        ratio = v[names.index("w_r")] / v[names.index("w_b")]  # rim / ring angular velocity
        assert abs(ratio.imag) < 1e-6 * abs(ratio)  # undamped: a real ratio
        assert np.sign(ratio.real) == sense, (m, ratio)


def test_sample_rate_above_the_default_step(tmp_path):
    """At 20 kHz the output interval (5e-5 s) is shorter than the accuracy bound (1e-4 s): the default
    step is at most one interval (a default is never an error); an explicit --dt keeps its check."""
    out = tmp_path / "out"
    header, cols, s = simulate_ok(out, "--sample-rate", 20000, "--duration", 0.05, "--road", "flat")
    t = cols["t_s"]
    assert len(t) == 1001 and t[-1] == pytest.approx(0.05)
    assert np.allclose(np.diff(t), 1 / 20000.0)
    assert s["sample_rate_hz"] == 20000.0
    assert s["solver"]["dt_s"] <= 1 / 20000.0 * (1 + 1e-12)
    assert s["load_N"] == 5778.0 and s["load_source"] == "default: tyre nominal"
    rc, stdout, stderr = cli("simulate", "--sample-rate", 20000, "--duration", 0.05, "--dt", 1e-4,
                             "--out", tmp_path / "explicit")
    assert_one_error_line(rc, stdout, stderr, ["--dt = 0.0001 s", "1 / --sample-rate"])
    assert "(the default)" not in stderr
