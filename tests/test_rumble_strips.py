"""The rumble-strip ride study (`jaxtyre experiment rumble-strips`): geometry, the van corner's
physics, the batched simulation against single runs of the ordinary path, and the written files.

Short durations keep it fast: the physics is the same, only fewer grooves are crossed.
"""

import csv
import json
import math
import os

import numpy as np
import pytest

import jaxtyre  # noqa: F401  (float64)
from jaxtyre import road
from jaxtyre.experiments import EXPERIMENTS
from jaxtyre.experiments import rumble_strips as R
from jaxtyre.models.rigid_ring import RRT10
from jaxtyre.scenario import Scenario, build


# --------------------------------------------------------------------------
# groove geometry, cases, crossing windows
# --------------------------------------------------------------------------


def test_the_35_cases_and_their_durations():
    assert len(R.CASES) == 35
    assert sorted({round(c.depth * 1e3, 9) for c in R.CASES}) == [6.0, 8.0, 10.0, 13.0, 15.0]
    assert [c.speed_kmh for c in R.CASES[:7]] == [21.41, 33.63, 47.15, 51.74, 62.15, 74.48, 80.4]
    assert [c.speed_kmh for c in R.CASES[-7:]] == [19.93, 35.18, 45.05, 58.62, 68.23, 74.43, 89.16]
    for c in R.CASES:
        v = c.speed_kmh
        expect = 3.0 if v <= 30 else 2.0 if v <= 50 else 1.5 if v <= 70 else 1.2
        assert c.duration == expect
    assert {c.duration for c in R.CASES} == {3.0, 2.0, 1.5, 1.2}


def test_groove_geometry_is_the_milling_drum_arc():
    w, p = R.GROOVE_WIDTH, R.DEFAULT_PERIOD
    assert w == 0.160 and p == 0.305
    n, dx = 4000, 0.5e-3
    for d_mm in R.DEPTHS_MM:
        d = d_mm * 1e-3
        radius = (w**2 / 4 + d**2) / (2 * d)
        assert road.groove_radius(d, w) == pytest.approx(radius, rel=1e-12)
        prof = R.strip_profile(d, 3, p, n, dx)
        x, z = np.asarray(prof.x), np.asarray(prof.z)
        centres = R.groove_centres(3, p)
        assert centres[0] - w / 2 == pytest.approx(0.0, abs=1e-15)  # first leading edge at x = 0
        assert np.diff(centres) == pytest.approx([p, p], rel=1e-12)
        for c in centres:
            i = int(round((c - prof.x0) / dx))
            assert z[i] == pytest.approx(-d, abs=1e-12)  # bottom
            u = x - c
            inside = np.abs(u) <= w / 2
            circle = (radius - d) - np.sqrt(radius**2 - u[inside] ** 2)  # the drum's arc
            assert z[inside] == pytest.approx(circle, abs=1e-12)
        lands = np.all(np.abs(x[:, None] - centres[None, :]) > w / 2 + 1e-9, axis=1)
        assert np.all(z[lands] == 0.0) and z.min() == pytest.approx(-d, abs=1e-12)


def test_groove_count_fills_the_duration_and_the_window_fits():
    p, _ = R.van_tyre()
    l_s = R.NOMINAL.cams(p)["l_s"]
    for c in R.CASES:
        cr = R.crossing(c, R.NOMINAL, l_s, l_s)
        n = cr.n_grooves
        crossing = lambda k: ((k - 1) * R.DEFAULT_PERIOD + R.GROOVE_WIDTH + l_s) / c.speed  # noqa: E731
        assert R.T_CONTACT + crossing(n) + R.T_SETTLE <= c.duration + 1e-12  # fits
        assert R.T_CONTACT + crossing(n + 1) + R.T_SETTLE > c.duration  # one more would not
        assert cr.t_window == pytest.approx((R.T_CONTACT, R.T_CONTACT + crossing(n) + R.T_SETTLE))
        assert crossing(n) > 0.85 * c.duration  # the crossing is most of the simulated time
        assert n >= 50
        # the rim starts so that the front cam (l_s/2 ahead) meets the first edge at T_CONTACT
        assert cr.x_start + c.speed * R.T_CONTACT + l_s / 2 == pytest.approx(0.0, abs=1e-12)


def test_cut_strip_table_equals_the_envelope_of_the_shorter_strip():
    """The batch's road (the longest strip's table, cut after groove N) is the effective road of N grooves."""
    p, _ = R.van_tyre()
    cam = R.NOMINAL.cams(p)
    dx, n = 0.5e-3, 3000
    args = (cam["a_e"], cam["b_e"], cam["c_e"], cam["l_s"])
    long = road.envelope(R.strip_profile(0.015, 4, R.DEFAULT_PERIOD, n, dx), *args)
    short = road.envelope(R.strip_profile(0.015, 2, R.DEFAULT_PERIOD, n, dx), *args)
    x_cut = R.groove_centres(2, R.DEFAULT_PERIOD)[-1] + R.DEFAULT_PERIOD / 2
    sr = R.StripRoad(long.w[None], long.tan_beta[None], long.dwdx[None], np.int32(0), x_cut, long.x0, dx)
    xs = np.linspace(-0.5, 1.6, 4201) + 1.3e-4  # between grid points too, and beyond both ends
    for a, b in zip(sr(xs), short(xs)):
        assert np.max(np.abs(np.asarray(a) - np.asarray(b))) < 1e-12
    assert float(np.min(short.w)) < -0.007  # and the road is not trivially flat (the cams bridge 7.6 of 15 mm)


# --------------------------------------------------------------------------
# the van's front corner
# --------------------------------------------------------------------------


def test_van_front_corner_physics_matches_the_stated_reasoning():
    q = R.NOMINAL_CORNER
    p, load = R.van_tyre()
    assert q.m_body + q.m_unsprung == pytest.approx(1145.0 / 2)  # front axle load over two wheels
    assert load == pytest.approx(1145.0 / 2 * 9.81)
    assert 45.0 <= q.m_unsprung <= 60.0  # McPherson corner of a 1.9-3.3 t van
    assert q.m_unsprung > float(p.m_ring + p.m_tread)
    # ride frequency: sprung mass on the ride rate (suspension in series with the 190 N/mm tyre)
    k_t = 190e3
    k_ride = 1.0 / (1.0 / q.k_susp + 1.0 / k_t)
    f_ride = math.sqrt(k_ride / q.m_body) / (2 * math.pi)
    assert f_ride == pytest.approx(1.35, rel=1e-12) and 1.2 <= f_ride <= 1.5
    assert R.ride_frequency(q) == pytest.approx(f_ride, rel=1e-12)
    zeta = q.c_susp / (2 * math.sqrt(q.k_susp * q.m_body))
    assert zeta == pytest.approx(0.30, rel=1e-12) and 0.25 <= zeta <= 0.35
    assert R.damping_ratio(q) == pytest.approx(zeta, rel=1e-12)
    # wheel hop of a van front corner: ~10-12 Hz
    assert 9.0 < R.wheel_hop_frequency(q) < 13.0
    # the ranges of the variations are those of the reasoning
    lo, hi = R.VARIATIONS["k_susp"][:2]
    assert R.ride_frequency(q.replace(k_susp=lo)) == pytest.approx(1.2, rel=1e-12)
    assert R.ride_frequency(q.replace(k_susp=hi)) == pytest.approx(1.5, rel=1e-12)
    lo, hi = R.VARIATIONS["c_susp"][:2]
    assert R.damping_ratio(q.replace(c_susp=lo)) == pytest.approx(0.25, rel=1e-12)
    assert R.damping_ratio(q.replace(c_susp=hi)) == pytest.approx(0.35, rel=1e-12)
    assert R.VARIATIONS["m_unsprung"][:2] == (45.0, 60.0)
    # a variant keeps the wheel load; the nominal cams are the tyre's own
    v = R.Assumptions(m_unsprung=60.0).corner()
    assert v.m_body + v.m_unsprung == pytest.approx(572.5) and v.k_susp == q.k_susp
    cam = R.NOMINAL.cams(p)
    for k in ("a_e", "b_e", "c_e", "l_s"):
        assert cam[k] == pytest.approx(float(getattr(p, k)), rel=1e-12)


def test_tyre_split_variant_keeps_the_total_vertical_stiffness():
    p, _ = R.van_tyre()
    assert R.belt_vertical_frequency(p) == pytest.approx(28.39, abs=0.01)
    q = R.retune_vertical_split(p, 76.63)
    assert R.belt_vertical_frequency(q) == pytest.approx(76.63, rel=1e-9)
    series = lambda t: 1.0 / (1.0 / t.k_z + 1.0 / t.k_vr + 1.0 / t.k_contact)  # noqa: E731
    assert series(q) == pytest.approx(190e3, rel=1e-9) and series(p) == pytest.approx(190e3, rel=1e-9)
    # the damping rule reproduces the nominal tyre's own damping when given its own split
    same = R.retune_vertical_split(p, R.belt_vertical_frequency(p))
    assert float(same.c_z) == pytest.approx(float(p.c_z), rel=1e-6)
    assert float(same.c_vr) == pytest.approx(float(p.c_vr), rel=1e-6)


# --------------------------------------------------------------------------
# the batched simulation
# --------------------------------------------------------------------------

SPEED = 50.0  # km/h
DURATION = 0.25  # s: 4 grooves at 50 km/h


@pytest.fixture(scope="module")
def pair():
    cases = [R.Case(0.006, SPEED, DURATION), R.Case(0.015, SPEED, DURATION)]
    return cases, R.simulate_sets([R.NOMINAL], cases)


def _single_build(case, tmp_path):
    """The same case through the ordinary path: Scenario -> rigs.QuarterCar, road.rumble, EffectiveRoad."""
    p, load = R.van_tyre()
    q = R.NOMINAL_CORNER
    l_s = float(p.l_s)
    cr = R.crossing(case, R.NOMINAL, l_s, l_s)
    n = cr.n_grooves
    x_centre = R.groove_centres(n, R.DEFAULT_PERIOD).mean()  # strip centre in the batch's x
    t_obstacle = R.T_CONTACT + (x_centre + l_s / 2) / case.speed  # wheel centre passes it then
    toml = tmp_path / f"corner_{case.depth:g}.toml"
    toml.write_text("".join(f"{k} = {v!r}\n" for k, v in q.to_dict().items()))
    scn = Scenario(model="rrt10", tyre=R.TYRE, rig="quarter-car", road="rumble", speed_kmh=case.speed_kmh,
                   load=load, duration=case.duration, params_file=str(toml), t_obstacle=t_obstacle,
                   road_options=(("depth", case.depth), ("width", R.GROOVE_WIDTH), ("period", R.DEFAULT_PERIOD),
                                 ("count", n)))
    b = build(scn)
    assert b.cfg is RRT10 and b.dt == 1e-4
    return b, cr


def test_batched_simulation_equals_single_runs(pair, tmp_path):
    cases, res = pair
    assert res["ok"].all() and res["members"] == 2
    built = [_single_build(c, tmp_path) for c in cases]
    # same speed and strip length: the rigs are equal, so one compiled single-run simulator serves both
    assert built[0][0].rig == built[1][0].rig and built[0][0].t_start == built[1][0].t_start
    run = built[0][0].run
    for k, (c, (b, cr)) in enumerate(zip(cases, built)):
        az_single = np.asarray(run(b.params, b.qc, b.road).az_axle)
        az_batch = res["az"][0, k]
        scale = np.max(np.abs(az_single))
        assert scale > 5.0
        assert np.max(np.abs(az_batch - az_single)) < 1e-8 * scale
        win = (res["t"] >= cr.t_window[0]) & (res["t"] <= cr.t_window[1])
        assert res["peak"][0, k] == pytest.approx(np.max(np.abs(az_single[win])), rel=1e-8)


def test_deeper_groove_gives_a_larger_response(pair):
    cases, res = pair
    assert cases[1].depth > cases[0].depth
    assert res["peak"][0, 1] > 1.2 * res["peak"][0, 0]
    assert res["rms"][0, 1] > 1.2 * res["rms"][0, 0]


# --------------------------------------------------------------------------
# the experiment's files
# --------------------------------------------------------------------------


def test_experiment_writes_35_predictions(tmp_path):
    assert EXPERIMENTS["rumble-strips"] is R.run
    out = str(tmp_path)
    s = R.run(out, uncertainty=False, time_scale=0.1)
    with open(os.path.join(out, "predictions.csv")) as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    assert header[:4] == ["depth_mm", "speed_kmh", "accel_peak_ms2", "accel_rms_ms2"]
    assert "accel_peak_flexring_ms2" not in header  # no flexible ring model yet
    assert len(body) == 35
    vals = np.array([[float(v) for v in r[:4]] for r in body])
    assert vals[:, 0] == pytest.approx([c.depth * 1e3 for c in R.CASES], abs=1e-9)
    assert vals[:, 1].tolist() == [c.speed_kmh for c in R.CASES]
    assert np.all(np.isfinite(vals)) and np.all(vals[:, 2] > vals[:, 3]) and np.all(vals[:, 3] > 0)
    with open(os.path.join(out, "summary.json")) as fh:
        summ = json.load(fh)
    assert "blind" in summ and "flexring" in summ
    for k in ("m_unsprung", "ride_frequency_hz", "damping_ratio", "k_susp_N_per_m", "c_susp_Ns_per_m",
              "period_m", "cam_a_e", "cam_b_e", "cam_c_e", "cam_l_s", "corner_mass_kg"):
        assert "value" in summ["assumptions"][k]
    assert summ["batching"]["members"] == 35 and summ["batching"]["all_ok"]
    for f in ("rumble_strips.png", "rumble_traces.png"):
        with open(os.path.join(out, f), "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    assert s["wall_s"] > 0
