"""The rumble-strip ride study (`jaxtyre experiment rumble-strips`): geometry, the van corner's
physics against independent hand calculations (a 2-DOF eigenproblem, the series springs), the batched
simulation against single runs of the ordinary `Scenario` path, and the written predictions' physics.

Short durations keep it fast: the physics is the same, only fewer grooves are crossed.
"""

import csv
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
    dx = 0.5e-3
    for d_mm in R.DEPTHS_MM:
        d = d_mm * 1e-3
        radius = (w**2 / 4 + d**2) / (2 * d)
        assert road.groove_radius(d, w) == pytest.approx(radius, rel=1e-12)
        prof = R.strip_profile(d, 3, p, dx)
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
        assert prof.x0 == pytest.approx(-R.X_LEAD, abs=1e-12)  # flat lead-in, first edge at x = 0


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
    """The batch's road of N grooves (the longest strip's table, cut after groove N) is the library's
    effective road (`road.envelope` of `road.rumble`) of N grooves, for the nominal and the extreme cams."""
    p, _ = R.van_tyre()
    xs = np.linspace(-0.5, 1.6, 4201) + 1.3e-4  # between grid points too, and beyond both ends
    for a in (R.NOMINAL, R.Assumptions(ellips_order=1.8), R.Assumptions(ellips_length=1.6, ellips_shift=0.92)):
        cam = a.cams(p)
        long = R.strip_road(0.015, 4, R.DEFAULT_PERIOD, cam)
        short = R.strip_road(0.015, 2, R.DEFAULT_PERIOD, cam)
        w, tb, dw = R.shorter_strip(long, 2, R.DEFAULT_PERIOD)
        cut = road.EffectiveRoad(x0=long.x0, dx=long.dx, w=w, tan_beta=tb, dwdx=dw)
        for u, v in zip(cut(xs), short(xs)):
            assert np.max(np.abs(np.asarray(u) - np.asarray(v))) < 1e-12
        assert float(np.min(short.w)) < -0.003  # not trivially flat (nominal cams: a 7.6 mm dip of 15 mm)


# --------------------------------------------------------------------------
# the van's front corner: dynamics against independent hand calculations
# --------------------------------------------------------------------------

G = 9.81
K_TYRE, C_TYRE = 190e3, 50.0  # N/m, N s/m: seed 002 Table 1 (190 N/mm, 0.05 N s/mm)


def _two_dof_body_mode(q):
    """The body mode (damped frequency Hz, decay rate 1/s, undamped Hz) of the textbook 2-DOF quarter car:
    body m_s on k_s, c_s above the unsprung m_u on the tyre k_t, c_t (state-space eigenvalues)."""
    ms, mu, ks, cs = q.m_body, q.m_unsprung, q.k_susp, q.c_susp
    M = np.diag([ms, mu])
    K = np.array([[ks, -ks], [-ks, ks + K_TYRE]])
    C = np.array([[cs, -cs], [-cs, cs + C_TYRE]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam = np.linalg.eigvals(A)
    lam = sorted(lam[lam.imag > 0], key=abs)
    return lam[0].imag / (2 * np.pi), -lam[0].real, abs(lam[0]) / (2 * np.pi), abs(lam[1]) / (2 * np.pi)


@pytest.fixture(scope="module")
def drop():
    """The corner dropped onto a flat road from the undeflected tyre (tread touching, every spring relaxed,
    the suspension preloaded by the body's weight), rolling at 1 m/s for 4 s: nominal tyre and the split
    variant in one vmapped call of the ordinary quarter car."""
    import jax
    import jax.numpy as jnp
    from jaxtyre.models.rigid_ring import TyreState
    from jaxtyre.rigs import QuarterCar, RigState, Setup, State
    from jaxtyre.simulate import Solver, make_simulator

    V = 1.0
    p, _ = R.van_tyre()
    variants = (p, R.retune_vertical_split(p, 76.63))

    def undeflected(pp, qc):
        z = jnp.zeros(())
        w = V / pp.r_eff
        y = TyreState(dx=z, vdx=z, z_b=pp.r_free + z, vz_b=z, w_r=w + z, w_b=w + z, phi=z, u=z, v_t=z,
                      z_t=z, vz_t=z, s=z)
        zr = pp.r_free + z
        return State(y, RigState(zr, z, zr, z)), Setup(zr, zr)

    flat = road.EffectiveRoad(x0=-1.0, dx=0.01, w=jnp.zeros(8), tan_beta=jnp.zeros(8), dwdx=jnp.zeros(8))
    sim = make_simulator(QuarterCar(V, 0.0, 0.0), RRT10, 4.0, 500.0, Solver(dt=1e-4), initial=undeflected)
    pb = jax.tree_util.tree_map(lambda *xs: jnp.asarray(np.asarray(xs, dtype=float)), *variants)
    tr = jax.jit(jax.vmap(lambda pp: sim(pp, R.NOMINAL_CORNER, flat)))(pb)
    assert np.all(np.asarray(tr.ok))
    return variants, tr


def _fit_decay(t, z):
    """`z(t) = c + A exp(-sigma t) cos(omega t + phi)`: (c, sigma, f = omega / 2 pi, rms residual)."""
    from scipy.optimize import curve_fit

    f = lambda t, c, A, s, w, ph: c + A * np.exp(-s * t) * np.cos(w * t + ph)  # noqa: E731
    popt, _ = curve_fit(f, t, z, p0=[z[-1], z[0] - z[-1], 2.0, 2 * np.pi * 1.3, 0.0])
    return popt[0], popt[2], popt[3] / (2 * np.pi), float(np.std(z - f(t, *popt)))


def test_body_bounce_matches_the_two_dof_eigenproblem(drop):
    """The simulated body's free decay (after the wheel-hop transient) has the frequency and decay rate of
    the hand-built 2-DOF eigenproblem, and its undamped frequency is the stated van range 1.2-1.5 Hz."""
    _, tr = drop
    f_d, sigma, f_n, f_hop = _two_dof_body_mode(R.NOMINAL_CORNER)
    assert 1.2 <= f_n <= 1.5 and 9.0 < f_hop < 13.0
    t = np.asarray(tr.t[0])
    sel = t > 0.3  # wheel hop (~11 Hz, zeta ~0.4) has died out
    z = np.asarray(tr.z_body[0])[sel]
    _, s_sim, f_sim, resid = _fit_decay(t[sel], z)
    assert resid < 1e-6 * np.ptp(z) + 1e-9  # a clean damped sine: one linear mode
    assert f_sim == pytest.approx(f_d, rel=2e-3)  # measured 8e-5
    assert s_sim == pytest.approx(sigma, rel=1e-2)  # measured 1e-3
    # zero crossings of the body about its rest position give the same period
    zc = z - _fit_decay(t[sel], z)[0]
    crossings = t[sel][1:][np.diff(np.sign(zc)) != 0]
    assert len(crossings) >= 6
    assert 1.0 / (2 * np.mean(np.diff(crossings[:6]))) == pytest.approx(f_d, rel=1e-2)


def test_split_variant_settles_at_the_series_spring_deflection(drop):
    """Both tyre splits carry the corner at the series-spring static deflection, computed by hand from
    their springs (rim-ring k_z carries body and rim, ring-tread k_vr the ring too, the contact everything),
    and so within 1.5 % of the seed's single 190 N/mm spring (measured 1.0 and 0.1 %): the split keeps the vertical stiffness."""
    variants, tr = drop
    q = R.NOMINAL_CORNER
    t = np.asarray(tr.t[0])
    sel = t > 0.3
    settled = []
    for k, pp in enumerate(variants):
        m_ring, m_tread = float(pp.m_ring), float(pp.m_tread)
        f_rim = (q.m_body + q.m_unsprung - m_ring - m_tread) * G
        delta = (f_rim / float(pp.k_z) + (f_rim + m_ring * G) / float(pp.k_vr)
                 + (f_rim + (m_ring + m_tread) * G) / float(pp.k_contact))
        c, *_ = _fit_decay(t[sel], np.asarray(tr.z_axle[k])[sel])  # the rest height the decay tends to
        assert -c == pytest.approx(delta, rel=1e-5)
        assert -c == pytest.approx((q.m_body + q.m_unsprung) * G / K_TYRE, rel=1.5e-2)  # ring, tread: 9.4 kg below
        settled.append(-c)
    assert settled[1] != pytest.approx(settled[0], rel=1e-3)  # the two splits are different tyres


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


def test_experiment_predicts_more_for_deeper_grooves(tmp_path):
    """The experiment's written predictions at one speed: the peak and rms axle acceleration grow with
    the depth while the cams still reach deeper (6 -> 8 -> 10 -> 13 mm), and the deep grooves, whose bottom the
    cams bridge (the effective dip of 13 and 15 mm is the same 7.6 mm), give nearly the same response."""
    assert EXPERIMENTS["rumble-strips"] is R.run
    cases = [R.Case(d * 1e-3, SPEED, DURATION) for d in R.DEPTHS_MM]
    out = str(tmp_path)
    R.run(out, cases=cases, uncertainty=False)
    with open(os.path.join(out, "predictions.csv")) as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["depth_mm"]) for r in rows] == list(R.DEPTHS_MM)
    peak = np.array([float(r["accel_peak_ms2"]) for r in rows])
    rms = np.array([float(r["accel_rms_ms2"]) for r in rows])
    assert np.all(np.diff(peak[:4]) > 0) and np.all(np.diff(rms[:4]) > 0)  # measured +31, +19, +9 %
    assert peak[4] == pytest.approx(peak[3], rel=0.1) and rms[4] == pytest.approx(rms[3], rel=0.1)
    assert peak[3] > peak[0] and rms[3] > rms[0]
