"""The rumble-strip ride study (`jaxtyre experiment rumble-strips`): geometry, the van corner's
physics against independent hand calculations (a 2-DOF eigenproblem, the series springs), the batched
simulation against single runs of the ordinary `Scenario` path, and the written predictions' physics.

Short durations keep it fast: the physics is the same, only fewer grooves are crossed.
"""

import csv
import os

import jax
import numpy as np
import pytest

import jaxtyre  # noqa: F401  (float64)
from jaxtyre import features, road
from jaxtyre.experiments import EXPERIMENTS
from jaxtyre.experiments import rumble_strips as R
from jaxtyre.models.rigid_ring.equations import RRT10
from jaxtyre.scenario import Scenario
from jaxtyre.models import build
from jaxtyre.models.rigid_ring.simulate import Solver, make_simulator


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


def test_case_speed_is_the_scenarios_and_the_batch_split_pads_and_restores():
    """A case's speed (m/s) is its build's, bit for bit (one km/h conversion, `constants.kmh_to_ms`); the
    batch split (`sharding.shard_batch`) pads to the device count by repeating the last member and
    `unshard` gives back the members unchanged."""
    from jaxtyre.constants import KMH, kmh_to_ms, kmh_to_ms_by_factor, ms_to_kmh
    from jaxtyre.sharding import pad_batch, padded_size, shard_batch, unshard

    for c in R.CASES:
        assert c.speed == Scenario(speed_kmh=c.speed_kmh).speed == c.speed_kmh / 3.6
        assert kmh_to_ms_by_factor(c.speed_kmh) == c.speed_kmh * KMH and ms_to_kmh(c.speed) == c.speed * 3.6
    assert kmh_to_ms(np.array([36.0]))[0] == 10.0
    n_dev = len(jax.devices())
    tree = {"a": np.arange(15.0).reshape(5, 3), "b": np.arange(5)}
    padded = pad_batch(tree, 8)
    assert padded["a"].shape == (8, 3) and np.array_equal(padded["a"][5:], np.repeat(tree["a"][-1:], 3, axis=0))
    placed, n = shard_batch(tree)
    assert n == 5 and np.shape(placed["a"])[0] == (padded_size(5) if n_dev > 1 else 5) and padded_size(5) % n_dev == 0
    back = unshard(placed, n)
    assert np.array_equal(back["a"], tree["a"]) and np.array_equal(back["b"], tree["b"])


def test_groove_count_fills_the_duration_and_the_window_fits():
    p, _ = R.van_tyre()
    a = float(p.a_half)
    for c in R.CASES:
        cr = R.crossing(c, R.DEFAULT_PERIOD, a)
        n = cr.n_grooves
        crossing = lambda k: ((k - 1) * R.DEFAULT_PERIOD + R.GROOVE_WIDTH + 2 * a) / c.speed  # noqa: E731
        assert R.T_CONTACT + crossing(n) + R.T_SETTLE <= c.duration + 1e-12  # fits
        assert R.T_CONTACT + crossing(n + 1) + R.T_SETTLE > c.duration  # one more would not
        assert cr.t_window == pytest.approx((R.T_CONTACT, R.T_CONTACT + crossing(n) + R.T_SETTLE))
        # the steady window: the entry transient and the exit left out
        assert cr.t_steady == pytest.approx((R.T_CONTACT + R.T_ENTRY, R.T_CONTACT + crossing(n)))
        assert crossing(n) > 0.85 * c.duration  # the crossing is most of the simulated time
        assert n >= 50
        # the rim starts so that the patch's front edge (a ahead) meets the first edge at T_CONTACT
        assert cr.x_start + c.speed * R.T_CONTACT + a == pytest.approx(0.0, abs=1e-12)
        # the last groove ends before the cut, the next one would start after it
        last = R.groove_centres(n, R.DEFAULT_PERIOD)[-1]
        assert last + R.GROOVE_WIDTH / 2 < cr.x_cut < last + R.DEFAULT_PERIOD - R.GROOVE_WIDTH / 2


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
    from jaxtyre.models.rigid_ring.equations import TyreState
    from jaxtyre.models.rigid_ring.rigs import QuarterCar, RigState, Setup, State
    from jaxtyre.models.rigid_ring.simulate import Solver, make_simulator

    V = 1.0
    p, _ = R.van_tyre()
    variants = (p, R.retune_vertical_split(p, R.frey_split_frequency(p)))  # the own split and Frey's ratio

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
    and so within 1.5 % of the seed's single 190 N/mm spring (the ring and tread hang below the rim: their weight
    loads only part of the chain): the split keeps the vertical stiffness."""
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
# the band-limited metric against scipy.signal, and the windows' metrics by hand
# --------------------------------------------------------------------------

FS = 2000.0


def test_band_pass_sections_are_scipys_butterworth():
    from scipy import signal

    sos = R.band_sections(FS)
    ref = np.vstack([signal.butter(2, R.BAND_HZ[0], "highpass", fs=FS, output="sos"),
                     signal.butter(2, R.BAND_HZ[1], "lowpass", fs=FS, output="sos")])
    assert np.max(np.abs(sos - ref)) < 1e-14
    for kind, f_c in (("highpass", 3.0), ("lowpass", 700.0)):  # features.butter2 is scipy's second-order butter
        ref_1 = signal.butter(2, f_c, kind, fs=FS, output="sos")[0]
        assert np.max(np.abs(features.butter2(kind, f_c, FS) - ref_1)) < 1e-14
    # the 0.5 Hz section's poles sit 1e-3 from z = 1: its steady state is ill-conditioned (1 + a1 ~ 1e-3)
    assert np.max(np.abs(features.sosfilt_zi(sos) - signal.sosfilt_zi(ref))) < 1e-9
    # the prewarped bilinear Butterworth pair, closed form: |H|^2 = 1 / (1 + (T_lo/T)^4) / (1 + (T/T_hi)^4),
    # T = tan(pi f / fs); forward and backward it is |H|^2 (zero phase), 1/2 at both corners
    f = np.array([R.BAND_HZ[0], 2.0, 60.0, R.BAND_HZ[1], 500.0])
    T, T_lo, T_hi = (np.tan(np.pi * np.asarray(v) / FS) for v in (f, *R.BAND_HZ))
    g = 1.0 / (1.0 + (T_lo / T) ** 4) / (1.0 + (T / T_hi) ** 4)
    _, h = signal.sosfreqz(sos, worN=f, fs=FS)
    assert np.abs(h) ** 2 == pytest.approx(g, rel=1e-9)
    assert g[0] == pytest.approx(0.5, rel=1e-3) and g[3] == pytest.approx(0.5, rel=1e-3)


def test_zero_phase_filter_equals_scipy_sosfiltfilt():
    """`features.sosfiltfilt` (the one zero-phase filter; scipy is not a run-time dependency) against scipy's,
    with scipy's default padding, another pad length and none, and the study's metric filter."""
    from scipy import signal

    rng = np.random.default_rng(7)
    t = np.arange(3001) / FS
    x = rng.standard_normal((3, t.size)) + 2.0 + 5.0 * np.sin(2 * np.pi * 0.2 * t)  # offset, drift, noise
    sos = R.band_sections(FS)
    ref = signal.sosfiltfilt(sos, x)  # scipy's default: odd extension, each pass from its first sample's steady state
    assert np.max(np.abs(features.sosfiltfilt(sos, x) - ref)) < 1e-9 * np.max(np.abs(ref))
    assert np.max(np.abs(features.sosfiltfilt(sos, x[1]) - ref[1])) < 1e-9 * np.max(np.abs(ref))
    for padlen in (0, 40):
        ref_p = signal.sosfiltfilt(sos, x, padlen=padlen)
        assert np.max(np.abs(features.sosfiltfilt(sos, x, padlen=padlen) - ref_p)) < 1e-9 * np.max(np.abs(ref_p))
    y, zf = features.sosfilt(sos, x, features.sosfilt_zi(sos)[:, None, :] * x[:, :1])  # one pass, its final state
    y_ref, zf_ref = signal.sosfilt(sos, x, zi=signal.sosfilt_zi(sos)[:, None, :] * x[:, :1])
    assert np.max(np.abs(y - y_ref)) < 1e-9 * np.max(np.abs(y_ref)) and np.max(np.abs(zf - zf_ref)) < 1e-6
    # the metric's filter: the record between rests (zeros), filtered without further padding
    n = R.band_pad(FS)
    assert n == int(np.ceil(3 * np.sqrt(2) * FS / (2 * np.pi * R.BAND_HZ[0])))
    ref = signal.sosfiltfilt(sos, np.pad(x, [(0, 0), (n, n)]), padtype=None)[:, n:-n]
    assert np.max(np.abs(R.band_limited(x, FS) - ref)) < 1e-9 * np.max(np.abs(ref))


def test_window_metrics_of_a_sine_burst():
    """A steady 60 Hz sine after a decaying 400 Hz 'entry transient': peak and rms by hand; the filter takes
    out the 400 Hz part (|H|^2 = 1/(1 + (tan(pi f/fs) / tan(pi 200/fs))^4) of the Butterworth pair) and leaves
    the 60 Hz amplitude; the steady window leaves out the transient."""
    t = np.arange(int(1.2 * FS) + 1) / FS
    cr = R.Crossing(40, 0.0, 0.0, (0.05, 1.15), (0.25, 1.05))
    on = (t >= 0.05)
    az = on * (3.0 * np.sin(2 * np.pi * 60.0 * t) + 40.0 * np.exp(-(t - 0.05) / 0.02) * np.sin(2 * np.pi * 400.0 * t))
    m = R.window_metrics(az[None], t, [cr], FS)
    win = (t >= 0.05) & (t <= 1.15)
    assert m["peak"][0] == pytest.approx(np.max(np.abs(az[win])))
    assert m["rms"][0] == pytest.approx(np.sqrt(np.mean(az[win] ** 2)))
    assert m["peak"][0] > 20.0  # the transient rules the unfiltered peak
    g60 = 1.0 / (1.0 + (np.tan(np.pi * 60 / FS) / np.tan(np.pi * 200 / FS)) ** 4)
    assert m["peak_steady"][0] == pytest.approx(3.0 * g60, rel=1e-2)  # 0.7 %: the bursts' slow content, high-passed
    assert m["rms_steady"][0] == pytest.approx(3.0 * g60 / np.sqrt(2.0), rel=2e-3)


# --------------------------------------------------------------------------
# the study's batches (both models, five depths at one speed), the flexible ring's road and quarter car
# --------------------------------------------------------------------------

SPEED = 50.0  # km/h
DURATION = 0.25  # s: 4 grooves at 50 km/h
FLEX_SEG = 50  # the coarsest ring the model takes: the checks here do not depend on the discretisation


@pytest.fixture(scope="module")
def study():
    """The five depths at 50 km/h, 0.25 s, nominal assumptions, both models (the ring at 50 segments)."""
    cases = [R.Case(d * 1e-3, SPEED, DURATION) for d in R.DEPTHS_MM]
    return cases, R.compute(cases, uncertainty=False, n_seg=FLEX_SEG)


def test_flexring_block_road_cut_equals_the_shorter_strip():
    """The flexible ring's road of N grooves (the longest strip's block road, cut after groove N) is
    `flexring_scenario.contact_road` of the N-groove strip (the milled profile averaged over a block)."""
    from jaxtyre.models.flexring.scenario import contact_road

    pitch = 4.2e-3
    longest = contact_road(R.strip_profile(0.015, 4, R.DEFAULT_PERIOD), pitch)
    cut = R.cut_block_roads(longest, [2, 4], R.DEFAULT_PERIOD)
    for n, r in zip((2, 4), cut):
        ref = contact_road(R.strip_profile(0.015, n, R.DEFAULT_PERIOD), pitch)
        assert float(ref.x0) == pytest.approx(r.x0, abs=1e-12) and r.dx == ref.dx
        z = np.zeros(r.z.size)
        z[: ref.z.size] = np.asarray(ref.z)
        assert np.max(np.abs(np.asarray(r.z) - z)) < 1e-15
    assert cut[0].z.min() < -0.010  # a block (4.2 mm) reaches most of the way down a 15 mm groove


def test_flexring_body_bounce_matches_the_two_dof_closed_form(study):
    """The flexible ring's quarter car (the batched simulator) rolling at 36 km/h on a flat road, the body
    kicked upwards at 0.2 m/s: its free decay has the frequency and decay rate of the textbook 2-DOF quarter
    car built by hand from the corner's masses, spring, damper and the ring's own tangent vertical stiffness
    (two static solves at the load +-2 %). (At walking speed the blocks' stick in the patch makes the ring's
    vertical spring hysteretic: the decay is then no longer one linear mode.)"""
    import dataclasses

    import jax.numpy as jnp
    from jaxtyre.models.flexring.equations import BODY_Z, ContactRoad
    from jaxtyre.models.flexring.model import FlexStart
    from jaxtyre.models.flexring.static import static_solve
    from jaxtyre.models.flexring.tyres import flat_road

    pf = R.flex_van(FLEX_SEG)
    q = R.NOMINAL_CORNER
    V = 10.0
    rig = R.flex_rig(pf, q, V, 0.0)  # the rim carries the unsprung mass less the belt
    load = float(rig.load)
    assert float(rig.m_rim) == pytest.approx(q.m_unsprung - float(pf.belt_mass), rel=1e-15)
    assert load == pytest.approx((q.m_unsprung - float(pf.belt_mass) + q.m_body) * G, rel=1e-15)
    dF = 0.02 * load
    d = [static_solve(pf, flat_road(), load + s * dF)[1]["deflection_m"] for s in (-1, 1)]
    k_t = 2 * dF / (d[1] - d[0])
    assert 0.8 * K_TYRE < k_t < 1.3 * K_TYRE  # the ring carries the van near the seed's 190 N/mm
    dt = study[1]["flexring"]["dt"]  # the library's stable step for this ring (`static_and_step`)
    duration = 1.6
    shape = static_solve(pf, flat_road(), load, spin=V / float(pf.r_belt))[0]
    flat = ContactRoad(-1.0, 0.01, jnp.zeros(400))
    fb = R.flex_batch(R.flex_build(duration, FS, FLEX_SEG), [pf], [rig], [flat], [shape], dt)
    fb = dataclasses.replace(fb, start=FlexStart(fb.start.q0, fb.start.qd0.at[:, BODY_Z].set(0.2)))  # kicked up
    tr = fb()
    assert len(fb) == 1 and bool(tr.ok[0])
    az_body = np.asarray(tr.az_body)
    t = np.linspace(0.0, duration, az_body.shape[1])
    sel = t > 0.3  # the wheel hop (~11 Hz, zeta ~0.45) has died out
    # 2-DOF: body m_s on k_s, c_s over m_u (rim + belt) on the tyre k_t (its damping hardly touches the body mode)
    M = np.diag([q.m_body, q.m_unsprung])
    K = np.array([[q.k_susp, -q.k_susp], [-q.k_susp, q.k_susp + k_t]])
    C = np.array([[q.c_susp, -q.c_susp], [-q.c_susp, q.c_susp]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam = np.linalg.eigvals(A)
    body = sorted(lam[lam.imag > 0], key=abs)[0]
    _, s_sim, f_sim, resid = _fit_decay(t[sel], np.asarray(az_body[0])[sel])
    a = np.asarray(az_body[0])[sel]
    assert resid < 0.02 * np.ptp(a)  # one damped mode (measured 0.4 %: the belt's polygon adds a ripple)
    assert f_sim == pytest.approx(body.imag / (2 * np.pi), rel=5e-3)  # measured 7e-4
    assert s_sim == pytest.approx(-body.real, rel=3e-2)  # measured 8e-3


def _single_build(case, tmp_path):
    """The same case through the ordinary path: Scenario -> rigs.QuarterCar, road.rumble, EffectiveRoad."""
    p, load = R.van_tyre()
    q = R.NOMINAL_CORNER
    a = float(p.a_half)
    cr = R.crossing(case, R.DEFAULT_PERIOD, a)
    n = cr.n_grooves
    x_centre = R.groove_centres(n, R.DEFAULT_PERIOD).mean()  # strip centre in the batch's x
    t_obstacle = R.T_CONTACT + (x_centre + a) / case.speed  # wheel centre passes it then
    toml = tmp_path / f"corner_{case.depth:g}.toml"
    toml.write_text("".join(f"{k} = {v!r}\n" for k, v in q.to_dict().items()))
    scn = Scenario(model="rrt10", tyre=R.TYRE, rig="quarter-car", road="rumble", speed_kmh=case.speed_kmh,
                   load=load, duration=case.duration, params_file=str(toml), t_obstacle=t_obstacle,
                   road_options=(("depth", case.depth), ("width", R.GROOVE_WIDTH), ("period", R.DEFAULT_PERIOD),
                                 ("count", n)))
    b = build(scn)
    assert b.model.couplings is RRT10 and b.dt <= 1e-4
    return b, cr


def test_batched_simulation_equals_single_runs(study, tmp_path):
    cases, res = study
    rr = res["rrt10"]
    assert rr["ok"].all() and rr["members"] == 5
    ks = (0, 4)
    built = [_single_build(cases[k], tmp_path) for k in ks]
    # same speed and strip length: the rigs are equal, so one compiled single-run simulator serves both;
    # with the study's step and stages (the most any of its assumption sets needs)
    assert built[0][0].rig == built[1][0].rig
    b0 = built[0][0]
    run = jax.jit(make_simulator(b0.rig, b0.model.couplings, b0.scenario.duration, b0.scenario.sample_rate,
                                 Solver(dt=rr["dt"], stages=rr["stages"]), t_start=b0.t_start))
    for k, (b, cr) in zip(ks, built):
        az_single = np.asarray(run(b.params, b.extra, b.road).az_axle)
        az_batch = rr["az"][0, k]
        scale = np.max(np.abs(az_single))
        assert scale > 5.0
        assert np.max(np.abs(az_batch - az_single)) < 1e-8 * scale
        win = (rr["t"] >= cr.t_window[0]) & (rr["t"] <= cr.t_window[1])
        assert rr["peak"][0, k] == pytest.approx(np.max(np.abs(az_single[win])), rel=1e-8)


def test_flexring_batch_equals_a_single_run(study):
    """The batched flexible ring (start solved at x = 0 and moved, the longest strip's road cut, vmapped and
    padded) equals one plain `flexring_sim.make_flex_simulator` run on its own strip's block road, started by
    a static solve at its own start position."""
    import jax
    from jaxtyre.models.flexring.scenario import contact_road
    from jaxtyre.models.flexring.integrator import RigSpec, make_flex_simulator, rolling_start
    from jaxtyre.models.flexring.params import block_pitch
    from jaxtyre.models.flexring.static import static_solve
    from jaxtyre.models.flexring.tyres import flat_road

    cases, res = study
    fx = res["flexring"]
    assert fx["ok"].all() and fx["n_seg"] == FLEX_SEG
    k = 4
    c, cr = cases[k], fx["crossings"][0][k]
    pf = R.flex_van(FLEX_SEG)
    q = R.NOMINAL_CORNER
    m_rim = q.m_unsprung - float(pf.belt_mass)
    road = contact_road(R.strip_profile(c.depth, cr.n_grooves, R.DEFAULT_PERIOD), block_pitch(pf))
    spin = c.speed / float(pf.r_belt)
    q0, _ = static_solve(pf, flat_road(), (m_rim + q.m_body) * G, x_r=cr.x_start, spin=spin)  # at its own start
    rig = RigSpec(True, c.speed, m_rim, q.m_body, q.k_susp, q.c_susp)
    sim = make_flex_simulator(pf, rig, c.duration, FS, fx["dt"])
    outs, _ = jax.jit(sim)(pf, road, q0, rolling_start(pf, q0, c.speed, spin))
    az = np.asarray(outs.az_rim)
    scale = np.max(np.abs(az))
    assert scale > 5.0
    assert np.max(np.abs(fx["az"][0, k] - az)) < 1e-6 * scale


def test_experiment_predicts_more_for_deeper_grooves(study, tmp_path):
    """The experiment's written predictions at one speed, for both models: the peak and rms axle acceleration
    grow with the depth from 6 to 10 mm; the RRT10 cams bridge the deep grooves (the effective dip of 13 and
    15 mm is the same 7.6 mm), so its 13 and 15 mm responses are nearly the same."""
    assert EXPERIMENTS["rumble-strips"] is R.run
    cases, res = study
    out = str(tmp_path)
    summary = R.write_results(out, res, uncertainty=False)
    assert summary["models"] == ["rrt10", "flexring"]
    with open(os.path.join(out, "predictions.csv")) as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["depth_mm"]) for r in rows] == list(R.DEPTHS_MM)
    for suffix in ("", "_flexring"):
        for kind in ("", "_filtered", "_steady"):
            peak = np.array([float(r[f"accel_peak{kind}{suffix}_ms2"]) for r in rows])
            rms = np.array([float(r[f"accel_rms{kind}{suffix}_ms2"]) for r in rows])
            assert np.all(np.diff(peak[:3]) > 0) and np.all(np.diff(rms[:3]) > 0), (suffix, kind)
            assert np.all(rms < peak)
    peak = np.array([float(r["accel_peak_ms2"]) for r in rows])
    assert peak[4] == pytest.approx(peak[3], rel=0.1)
