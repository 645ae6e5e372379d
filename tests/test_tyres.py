"""Tests of jaxtyre.models.rigid_ring.tyres (built-in tyres) and jaxtyre.models.rigid_ring.paramfile (TOML I/O)."""

import math
import os

import numpy as np
import pytest
import scipy.linalg

from jaxtyre.models.rigid_ring import tyres
from jaxtyre.models.rigid_ring.paramfile import apply_overrides, load_params_file, write_params_file
from jaxtyre.models.rigid_ring.params import PARAM_NAMES, QUARTER_CAR_NAMES, QuarterCarParams, TyreParams, check_value
from jaxtyre.models.rigid_ring.tyres import FREY, TNO, VAN, TYRE_NAMES, quarter_car, tyre

FREY_LOAD = 5778.0
TNO_LOAD = 4000.0
VAN_LOAD = 1145 * 9.81 / 2


def rel(x, y):
    return abs(x - y) / abs(y)


# --------------------------------------------------------------------------
# small relations against hand-computed values
# --------------------------------------------------------------------------


def test_mfswift_belt_stiffness_by_hand():
    # (2 pi 76.63 Hz)^2 x 7.698 kg; (2 pi 67.73 Hz)^2 x 0.4889 kg m^2
    assert rel(tyres.mfswift_belt_stiffness(76.63, 7.698), 1.784577e6) < 1e-6
    assert rel(tyres.mfswift_belt_stiffness(67.73, 0.4889), 8.854049e4) < 1e-6
    assert tyres.mfswift_belt_stiffness(1 / (2 * math.pi), 3.0) == pytest.approx(3.0)


def test_damper_from_ratio_by_hand():
    # 2 x 0.05 x sqrt(1e6 N/m x 4 kg) = 0.1 x 2000
    assert tyres.damper_from_ratio(0.05, 1e6, 4.0) == pytest.approx(200.0, rel=1e-15)


def test_series_relations_by_hand():
    assert tyres.series(2.0, 2.0) == pytest.approx(1.0)
    assert tyres.series(3.0, 6.0) == pytest.approx(2.0)
    assert tyres.series_residual(2.0, 3.0) == pytest.approx(6.0)
    with pytest.raises(ValueError, match="must exceed the total"):
        tyres.series_residual(2.0, 1.5)


def test_mfswift_contact_half_length_by_hand():
    # rho/R0 = 0.04: a = 0.3135 (0.7308 x 0.04 + 0.6715 x 0.2) = 0.3135 x 0.163532
    a = tyres.mfswift_contact_half_length(0.04 * 0.3135, 0.3135, 0.6715, 0.7308)
    assert a == pytest.approx(0.0512673, rel=1e-6)


def test_contact_half_length_from_pressure_and_fraction_by_hand():
    # 4000 N / (2e5 Pa x 0.2 m) = 0.1 m contact length, a = 0.05 m
    assert tyres.contact_half_length_from_pressure(4000.0, 2e5, 0.2) == pytest.approx(0.05)
    assert tyres.contact_fraction(0.05, 0.5) == pytest.approx(0.1 / math.pi)


def test_rolling_radius_radial_by_hand():
    assert tyres.rolling_radius_radial(0.3, 0.03) == pytest.approx(0.29)


# --------------------------------------------------------------------------
# frey_ps2
# --------------------------------------------------------------------------


def test_frey_r_eff_from_revs_per_mile():
    p = tyre("frey_ps2", FREY_LOAD)
    assert abs(p.r_eff - 0.3292) < 1e-4  # the stated R_eff
    assert p.r_free == pytest.approx(0.67818 / 2)


def test_frey_pressure_is_29_psi():
    assert FREY.pressure == pytest.approx(199.9e3, abs=50)  # stated to 0.1 kPa


def test_frey_contact_half_length_at_589_kg():
    p = tyre("frey_ps2", FREY_LOAD)
    assert rel(p.a_half, 0.079) < 0.02
    # a = load / (p w) / 2 scales linearly with load
    assert tyre("frey_ps2", 2 * FREY_LOAD).a_half == pytest.approx(2 * p.a_half)


def test_frey_masses_sum_to_rim_plus_tyre():
    p = tyre("frey_ps2", FREY_LOAD)
    rim_plus_tyre = 17.330 + 2.252 + 1.798 + 5.871 + 1.993  # kg, the weighed pieces
    assert p.m_rim + p.m_ring + p.m_tread == pytest.approx(rim_plus_tyre, rel=1e-12)
    f = 2 * p.a_half / (2 * math.pi * p.r_eff)
    assert p.m_tread == pytest.approx(f * 1.993)
    assert p.m_rim == pytest.approx(17.330 + 2.252 + 1.798 / 2)
    assert p.i_rim == pytest.approx(0.725 + 0.148 + 0.155 / 2)
    assert p.i_ring == pytest.approx(0.632 + 0.155 / 2 + (1 - f) * 0.222)


def test_frey_stiffness_and_time_constants_as_given():
    p = tyre("frey_ps2", FREY_LOAD)
    assert (p.k_z, p.k_x, p.k_theta, p.k_vr, p.k_cr) == (261347.0, 1354447.0, 60057.0, 1775149.0, 2692900.0)
    assert p.c_z / p.k_z == pytest.approx(0.0008)
    assert p.c_x / p.k_x == pytest.approx(0.0010)
    assert p.c_theta / p.k_theta == pytest.approx(0.0012)
    assert p.c_vr / p.k_vr == pytest.approx(0.0010)
    assert p.c_cr / p.k_cr == pytest.approx(0.0010)


def test_frey_quarter_car_lexus():
    qc = quarter_car("frey_ps2", FREY_LOAD)
    assert qc.k_susp == pytest.approx(31675.0)  # stated mean of 29.4, 28.6, 34.1, 34.6 kN/m
    assert qc.c_susp == pytest.approx(2950.0)  # stated mean of 1400 and 4500 N s/m
    assert qc.m_unsprung == 53.0
    assert qc.m_body == pytest.approx(FREY_LOAD / 9.81 - 53.0)
    assert quarter_car("tno_205_60r15", TNO_LOAD) is None
    assert quarter_car("van_225_70r15c", VAN_LOAD) is None
    with pytest.raises(ValueError, match="m_body"):
        quarter_car("frey_ps2", 100.0)  # 10 kg < 53 kg unsprung


# --------------------------------------------------------------------------
# tno_205_60r15
# --------------------------------------------------------------------------


def test_tno_series_relations_recover_file_stiffnesses():
    p = tyre("tno_205_60r15", TNO_LOAD)
    # vertical: sidewall, residual and contact penalty in series
    assert 1 / (1 / p.k_z + 1 / p.k_vr + 1 / p.k_contact) == pytest.approx(209651.5, rel=1e-12)
    # longitudinal, rim locked, on the road at FNOMIN: sidewall x, ring rotation (the arm is the
    # loaded radius r_l = r_free - (F_z + m_ring g) / k_vr, the kinematics r_eff), residual, bristle
    r_l = p.r_free - (TNO_LOAD + p.m_ring * 9.81) / p.k_vr
    compliance = 1 / p.k_x + p.r_eff * r_l / p.k_theta + 1 / p.k_cr + 3 / p.k_contact
    assert 1 / compliance == pytest.approx(381913.4, rel=1e-12)


def test_tno_geometry_and_masses():
    p = tyre("tno_205_60r15", TNO_LOAD)
    rho = 4000.0 / 209651.5
    assert p.a_half == pytest.approx(0.3135 * (0.7308 * rho / 0.3135 + 0.6715 * math.sqrt(rho / 0.3135)))
    assert p.a_half == pytest.approx(0.065876, rel=1e-5)
    assert p.r_free == 0.3135
    assert p.r_eff == pytest.approx(0.3135 - rho / 3)
    f = 2 * p.a_half / (2 * math.pi * 0.3135)
    assert p.m_tread == pytest.approx(f * 7.698)
    assert p.m_ring + p.m_tread == pytest.approx(7.698)
    assert p.m_rim + p.m_ring + p.m_tread == pytest.approx(9.3)  # whole tyre MASS
    assert p.i_ring + p.m_tread * 0.3135**2 == pytest.approx(0.4889)  # BELT_IYY kept
    assert p.i_rim == pytest.approx(0.736 - 0.4889)
    assert p.mu == 1.0422  # PDX1


def test_tno_damping():
    p = tyre("tno_205_60r15", TNO_LOAD)
    assert p.c_z == pytest.approx(2 * 0.04881 * math.sqrt(p.k_z * 7.698))
    assert p.c_x == pytest.approx(2 * 0.04881 * math.sqrt(p.k_x * 7.698))
    assert p.c_theta == pytest.approx(2 * 0.05157 * math.sqrt(p.k_theta * 0.4889))
    assert p.c_vr == pytest.approx(0.002 * p.k_vr)
    assert p.c_cr == pytest.approx(0.002 * p.k_cr)


def _vertical_frequencies(p):
    m = np.diag([p.m_ring, p.m_tread])
    k = np.array([[p.k_z + p.k_vr, -p.k_vr], [-p.k_vr, p.k_vr]])
    return np.sqrt(scipy.linalg.eigh(k, m, eigvals_only=True)) / (2 * math.pi)


def _inplane_labelled(p):
    """Independent build: q = (x_ring, theta_ring, x_tread); k_cr stretches by
    x_tread - (x_ring - r theta_ring) with r = r_eff and turns the ring with the arm of the
    loaded radius off the road, r_l = r_free - (1 N + m_ring g) / k_vr (the modes' reference
    state), so K is not symmetric. Returns (f_x-dominated, f_theta-dominated)."""
    r, kc = p.r_eff, p.k_cr
    r_l = p.r_free - (1.0 + p.m_ring * 9.81) / p.k_vr
    k = np.array([
        [p.k_x + kc, -kc * r, -kc],
        [-kc * r_l, p.k_theta + kc * r * r_l, kc * r_l],
        [-kc, kc * r, kc],
    ])
    mdiag = np.array([p.m_ring, p.i_ring, p.m_tread])
    lam, v = scipy.linalg.eig(k, np.diag(mdiag))
    order = np.argsort(lam.real)
    lam, v = lam.real[order], np.real(v[:, order])
    energy = mdiag[:, None] * v**2
    energy /= energy.sum(axis=0)
    jx, jt = np.argmax(energy[0]), np.argmax(energy[1])
    assert jx != jt
    assert energy[0, jx] > 0.5 and energy[1, jt] > 0.5  # clearly dominated
    f = np.sqrt(lam) / (2 * math.pi)
    return f[jx], f[jt]


def test_tno_eigen_solve_reproduces_belt_frequencies():
    p = tyre("tno_205_60r15", TNO_LOAD)
    assert rel(_vertical_frequencies(p)[0], 76.63) < 1e-3
    fx, ft = _inplane_labelled(p)
    assert rel(fx, 76.63) < 1e-3
    assert rel(ft, 67.73) < 1e-3


def test_tno_plain_mfswift_stiffness_would_miss_the_frequency():
    # Why the eigen-solve is needed: c_b = (2 pi FREQ_LONG)^2 BELT_MASS as k_z
    # (residual from the series) gives about 74.5 Hz in this ring + tread model.
    p = tyre("tno_205_60r15", TNO_LOAD)
    c_b = tyres.mfswift_belt_stiffness(76.63, 7.698)
    plain = p.replace(k_z=c_b, k_vr=tyres.radial_residual(209651.5, c_b, p.k_contact))
    assert 1 / (1 / plain.k_z + 1 / plain.k_vr + 1 / plain.k_contact) == pytest.approx(209651.5, rel=1e-12)
    assert _vertical_frequencies(plain)[0] == pytest.approx(74.55, abs=0.05)


def test_tno_stiffness_does_not_depend_on_load():
    a, b = tyre("tno_205_60r15", TNO_LOAD), tyre("tno_205_60r15", 7000.0)
    for n in ("k_x", "k_z", "k_theta", "k_vr", "k_cr"):
        assert getattr(a, n) == getattr(b, n)
    assert b.m_tread > a.m_tread


# --------------------------------------------------------------------------
# van_225_70r15c
# --------------------------------------------------------------------------


def test_van_series_vertical_stiffness_and_damping():
    p = tyre("van_225_70r15c", VAN_LOAD)
    assert 1 / (1 / p.k_z + 1 / p.k_vr + 1 / p.k_contact) == pytest.approx(190e3, rel=1e-12)
    # total vertical damping 0.05 N s/mm: the low-frequency limit of the two
    # Kelvin-Voigt elements in series
    w = 1e-3
    z = 1 / (1 / (p.k_z + 1j * w * p.c_z) + 1 / (p.k_vr + 1j * w * p.c_vr))
    assert z.imag / w == pytest.approx(50.0, rel=1e-6)


def test_van_radii_masses_contact():
    p = tyre("van_225_70r15c", VAN_LOAD)
    assert p.r_free == pytest.approx(0.348)
    assert p.r_eff == pytest.approx(2.185 / (2 * math.pi))
    rim = 17.330 * (15 / 18) ** 2  # Frey's rim scaled by the seat radius squared
    assert p.m_rim + p.m_ring + p.m_tread == pytest.approx(rim + 9.37, rel=1e-12)
    width = 0.225 * 0.183 / 0.245
    assert p.a_half == pytest.approx(VAN_LOAD / (2.5e5 * width) / 2)
    assert p.k_theta / p.k_x == pytest.approx(60057.0 / 1354447.0 * (0.348 / 0.33909) ** 2)


# --------------------------------------------------------------------------
# tread: seed 002 Eq. 3
# --------------------------------------------------------------------------


def _gent_modulus(shore_a):
    """Gent (1958), Trans. Inst. Rubber Ind. 34, 46-57: E (Pa) from the Shore A hardness."""
    return 0.0981 * (56 + 7.62336 * shore_a) / (0.137505 * (254 - 2.54 * shore_a)) * 1e6


def test_shore_modulus_by_hand_and_against_gent():
    # seed 002: E = 10^(5.33905 + 0.020477 S) N/m^2; S = 65: 10^6.670055
    assert tyres.shore_a_modulus(65.0) == pytest.approx(4.67794e6, rel=1e-5)
    assert tyres.shore_a_modulus(0.0) == pytest.approx(10**5.33905)
    # an independent relation (indentation theory), 4.43 MPa at 65: within 8 % over 55..70 (measured -1.5 .. +7.3 %)
    for s in (55.0, 60.0, 65.0, 70.0):
        assert abs(tyres.shore_a_modulus(s) / _gent_modulus(s) - 1) < 0.08, s


def test_eq3_by_hand():
    # P = 70 %, 1 cm^2 of belt, h = 8 + 2 mm, Shore 65: 0.7 x 1e-4 m^2 / 0.01 m x 4.678 MPa
    t = tyres.TreadFacts(70.0, 65.0, 0.008, 0.002, 0.2)
    assert t.height == pytest.approx(0.010)
    assert tyres.tread_block_stiffness(t, 1e-4) == pytest.approx(0.7 * 1e-4 / 0.010 * 4.67794e6, rel=1e-5)
    assert tyres.TREADS["van_225_70r15c"].depth == 0.008  # seed 002 Table 1


@pytest.mark.parametrize("name, pressure", [("frey_ps2", 29 * 6894.757), ("van_225_70r15c", 2.5e5)])
@pytest.mark.parametrize("scale", [0.8, 1.2])
def test_contact_stiffness_is_the_tread_compressed_by_the_inflation_pressure(name, pressure, scale):
    """Where the patch follows load = pressure x area, the blocks in parallel carry the mean contact
    pressure = the inflation pressure p, so the tread compresses by its strain p / (P E) over its
    height h at any load: load / k_contact = p h / (0.7 E(65)), 0.61 mm (frey), 0.76 mm (van)."""
    load = scale * tyres.REFERENCE_LOADS[name]
    p = tyre(name, load)
    e65 = 10 ** (5.33905 + 0.020477 * 65)
    assert load / p.k_contact == pytest.approx(pressure * 0.010 / (0.70 * e65), rel=1e-4)


def test_tno_contact_stiffness_over_its_patch():
    # tno: the Q_RA patch 2a (131.8 mm at 4000 N) x the tread width 0.205 x 0.183 / 0.245
    p = tyre("tno_205_60r15", TNO_LOAD)
    area = 2 * 0.065876 * 0.205 * 0.183 / 0.245
    assert p.k_contact == pytest.approx(0.7 * area / 0.010 * 10 ** (5.33905 + 0.020477 * 65), rel=1e-4)
    assert p.c_contact == pytest.approx(2 * 0.5 * math.sqrt(p.k_contact * p.m_tread))


def test_van_belt_vertical_mode_is_its_belt_translation_mode():
    """The van's split: its unloaded belt vertical mode (rim clamped, off the road; an independent
    scipy eigh here) is the belt's translation mode sqrt(k_x / m_b), k_x = Frey's k_x x s with s the
    van's structure over Frey's: s = series_residual(190 N/mm, tread) / series(Frey k_z, k_vr), all by
    hand. Measured 65.3 Hz: inside the 60-100 Hz of car tyres' rigid ring belt modes (TNO 68-77 Hz)."""
    p = tyre("van_225_70r15c", VAN_LOAD)
    k_c = 0.7 * (VAN_LOAD / 2.5e5) / 0.010 * 10 ** (5.33905 + 0.020477 * 65)  # Eq. 3 over load / p
    assert p.k_contact == pytest.approx(k_c, rel=1e-4)
    k_struct = 1 / (1 / 190e3 - 1 / k_c)
    s = k_struct / (1 / (1 / 261347.0 + 1 / 1775149.0))
    assert p.k_x == pytest.approx(s * 1354447.0, rel=1e-9)
    f_belt = math.sqrt(s * 1354447.0 / (p.m_ring + p.m_tread)) / (2 * math.pi)
    assert _vertical_frequencies(p)[0] == pytest.approx(f_belt, rel=1e-6)
    assert 60.0 < f_belt < 100.0
    # the residual (belt flattening) carries most of the 29.6 mm, as TNO's measured split does
    shares = [190e3 / k for k in (p.k_z, p.k_vr, p.k_contact)]
    tno = tyre("tno_205_60r15", TNO_LOAD)
    tno_shares = [209651.5 / k for k in (tno.k_z, tno.k_vr, tno.k_contact)]
    assert 0.7 < shares[1] < 0.9 and 0.7 < tno_shares[1] < 0.9  # measured 0.81, 0.86


def test_van_stiffness_is_a_tyre_property():
    """k_z, k_vr are solved at the reference load and kept; away from it only the tread's share
    follows the patch, so the series total stays within 1 % of 190 N/mm from 0.8 to 1.2 x the load."""
    a = tyre("van_225_70r15c", VAN_LOAD)
    for scale in (0.8, 1.2):
        b = tyre("van_225_70r15c", scale * VAN_LOAD)
        for n in ("k_x", "k_z", "k_theta", "k_vr", "k_cr"):
            assert getattr(a, n) == getattr(b, n)
        assert abs(1 / (1 / b.k_z + 1 / b.k_vr + 1 / b.k_contact) / 190e3 - 1) < 0.01


# --------------------------------------------------------------------------
# all tyres
# --------------------------------------------------------------------------


@pytest.mark.parametrize("name", TYRE_NAMES)
@pytest.mark.parametrize("load", [500.0, 3000.0, 6000.0, 9000.0])
def test_every_value_passes_check_value(name, load):
    p = tyre(name, load)
    assert isinstance(p, TyreParams)
    for n in PARAM_NAMES:
        assert check_value(n, getattr(p, n)) == getattr(p, n)


@pytest.mark.parametrize("name", TYRE_NAMES)
def test_cams_give_the_seed_basic_curve_over_a_step(name):
    """Each built-in tyre's tandem cams over a 15 mm step, through `road.envelope`, against
    the seed's closed form (Eqs. 5-7) evaluated here in NumPy for the tyre's a_e, b_e, c_e,
    l_s: per cam Z(X) = max(0, h - b_e + b_e (1 - (d/a_e)^c_e)^(1/c_e)) for 0 <= d = X_step - X
    < a_e, h past the step, 0 before; front and rear cam l_s / 2 ahead of and behind the
    contact point; w = (Z_f + Z_r) / 2, tan(beta) = (Z_f - Z_r) / l_s.

    The grid spacing divides l_s / 2 and the step's corner is a sample, so the filter is
    exact there (measured 6e-17 m, 1.4e-15 in tan beta); asserted 1e-10 m and 1e-8.
    The geometry that follows: w starts rising l_b + l_s / 2 ahead of the step, l_b where the
    cam contour b_e (1 - sigma(l_b)) = h, and is h once the rear cam is past it, l_s / 2 after.
    And the tandem stays inside the contact patch (l_s / 2 < a, the module's stated choice).
    """
    from jaxtyre import road

    p = tyre(name, tyres.REFERENCE_LOADS[name])
    a_e, b_e, c_e, l_s = (float(getattr(p, n)) for n in ("a_e", "b_e", "c_e", "l_s"))
    assert l_s / 2 < float(p.a_half)
    h = 0.015
    dx = (l_s / 2) / math.ceil((l_s / 2) / 1e-3)  # about 1 mm; l_s / 2 an exact number of samples
    prof = road.step(h, x_ref=0.0, dx=dx, margin=0.7)
    eff = road.envelope(prof, a_e, b_e, c_e, l_s)
    x = np.asarray(prof.x)

    def cam(X):  # the seed's basic curve of one cam, step at 0
        d = -X
        near = (d >= 0) & (d < a_e)
        sig = np.where(near, (1 - np.clip(d / a_e, 0, 1) ** c_e) ** (1 / c_e), 0.0)
        return np.where(X > 0, h, np.where(near, np.maximum(0.0, h - b_e + b_e * sig), 0.0))

    inner = np.abs(x) < 0.6  # away from the profile's ends
    z_f, z_r = cam(x + l_s / 2), cam(x - l_s / 2)
    w, tan_b = np.asarray(eff.w), np.asarray(eff.tan_beta)
    assert np.max(np.abs(w - 0.5 * (z_f + z_r))[inner]) < 1e-10
    assert np.max(np.abs(tan_b - (z_f - z_r) / l_s)[inner]) < 1e-8
    l_b = a_e * (1 - (1 - h / b_e) ** c_e) ** (1 / c_e)
    rising = x[inner & (w > 1e-12)]
    assert -(l_b + l_s / 2) < rising.min() < -(l_b + l_s / 2) + 1.01 * dx  # the first sample past it
    assert l_s / 2 - 1.01 * dx < x[inner & (w < h - 1e-12)].max() < l_s / 2  # the last one short of it
    assert np.max(tan_b) > 0 and np.min(tan_b[inner]) >= 0  # a step up only ever tilts it up


def test_reference_loads():
    assert tyres.REFERENCE_LOADS["frey_ps2"] == pytest.approx(FREY_LOAD, abs=0.1)
    assert tyres.REFERENCE_LOADS["tno_205_60r15"] == TNO_LOAD
    assert tyres.REFERENCE_LOADS["van_225_70r15c"] == pytest.approx(VAN_LOAD)


def test_unknown_tyre_name():
    with pytest.raises(ValueError) as e:
        tyre("michelin", 4000.0)
    assert str(e.value) == "unknown tyre 'michelin': choose one of frey_ps2, tno_205_60r15, van_225_70r15c"
    with pytest.raises(ValueError, match="unknown tyre"):
        quarter_car("michelin", 4000.0)


@pytest.mark.parametrize("load", [0.0, -1.0, float("nan"), float("inf"), "heavy", None])
def test_bad_load(load):
    with pytest.raises(ValueError, match="load = .*(> 0|not a number)"):
        tyre("frey_ps2", load)


def test_load_too_large_names_the_load():
    with pytest.raises(ValueError, match=r"tyre 'frey_ps2' at load = 1e\+06 N: parameter m_ring"):
        tyre("frey_ps2", 1e6)


# --------------------------------------------------------------------------
# paramfile
# --------------------------------------------------------------------------


@pytest.mark.parametrize("name", TYRE_NAMES)
def test_toml_round_trip_exact(tmp_path, name):
    load = tyres.REFERENCE_LOADS[name]
    p, qc = tyre(name, load), quarter_car(name, load)
    path = tmp_path / "p.toml"
    write_params_file(path, p, qc, header_comment=f"{name}\nat {load} N")
    d = load_params_file(path)
    assert d == {**p.to_dict(), **(qc.to_dict() if qc else {})}
    assert TyreParams.from_dict(d).to_dict() == p.to_dict()
    text = path.read_text()
    assert text.startswith(f"# {name}\n# at {load} N\n")
    assert os.listdir(tmp_path) == ["p.toml"]  # no temporary file left


def test_toml_round_trip_awkward_floats(tmp_path):
    p = tyre("frey_ps2", FREY_LOAD).replace(
        k_x=1 / 3, c_x=0.0, k_z=1e-300, k_theta=1.0e16 + 2.0, mu=0.1 + 0.2, c_z=5e-324
    )
    path = tmp_path / "p.toml"
    path.write_text("old content\n")
    write_params_file(path, p)  # replaces an existing file
    assert load_params_file(path) == p.to_dict()


def test_write_refuses_bad_value(tmp_path):
    p = tyre("frey_ps2", FREY_LOAD).replace(k_x=float("nan"))
    with pytest.raises(ValueError, match="p.toml: not written: k_x = nan must be finite"):
        write_params_file(tmp_path / "p.toml", p)
    assert os.listdir(tmp_path) == []


def test_tables_merge(tmp_path):
    (tmp_path / "p.toml").write_text("k_x = 5\n[tyre]\nmu = 0.8\n[quarter_car]\nk_susp = 30000.0\n")
    assert load_params_file(tmp_path / "p.toml") == {"k_x": 5.0, "mu": 0.8, "k_susp": 30000.0}


@pytest.mark.parametrize(
    "text, message",
    [
        ("k_x = -5\n", "params.toml: k_x = -5 must be > 0"),
        ("k_x = 0\n", "params.toml: k_x = 0 must be > 0"),
        ("c_x = -1.5\n", "params.toml: c_x = -1.5 must be >= 0"),
        ("k_x = nan\n", "params.toml: k_x = nan must be finite"),
        ("k_x = inf\n", "params.toml: k_x = inf must be finite"),
        ("mu = 6\n", "params.toml: mu = 6 must be <= 5 (friction coefficient)"),
        ("k_x = '1e5'\n", "params.toml: k_x = '1e5' is not a number"),
        ("k_x = true\n", "params.toml: k_x = True is not a number"),
        ("k_x = [1, 2]\n", "params.toml: k_x = [1, 2] is not a number"),
        ("kx = 5\n", "params.toml: unknown parameter 'kx' (known: " + ", ".join(PARAM_NAMES + QUARTER_CAR_NAMES) + ")"),
        ("[tyre]\nk_susp = 5\n", "params.toml: unknown parameter 'k_susp' (known: " + ", ".join(PARAM_NAMES) + ")"),
        ("[road]\nh = 1\n", "params.toml: unknown table [road] (allowed: [tyre], [quarter_car], [geometry])"),
        ("k_x = 5\n[tyre]\nk_x = 6\n", "params.toml: k_x is given twice (flat and in a table)"),
    ],
)
def test_bad_values_rejected(tmp_path, monkeypatch, text, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "params.toml").write_text(text)
    with pytest.raises(ValueError) as e:
        load_params_file("params.toml")
    assert str(e.value) == message


@pytest.mark.parametrize("text", ["k_x = \n", "k_x 5\n", "[tyre\nk_x = 5\n", "k_x = 1\nk_x = 2\n"])
def test_toml_syntax_error_one_line(tmp_path, monkeypatch, text):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "params.toml").write_text(text)
    with pytest.raises(ValueError) as e:
        load_params_file("params.toml")
    msg = str(e.value)
    assert msg.startswith("params.toml: TOML syntax error: ")
    assert "\n" not in msg


def test_missing_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match=r"^nope.toml: cannot read \(No such file or directory\)$"):
        load_params_file("nope.toml")


def test_apply_overrides():
    p, qc = tyre("frey_ps2", FREY_LOAD), quarter_car("frey_ps2", FREY_LOAD)
    p2, qc2 = apply_overrides(p, qc, {"k_x": 1e6, "m_body": 400, "c_x": 0})
    assert (p2.k_x, p2.c_x, qc2.m_body) == (1e6, 0.0, 400.0)
    assert p2.k_z == p.k_z and qc2.k_susp == qc.k_susp
    assert p.k_x == 1354447.0  # originals untouched
    assert apply_overrides(p, None, {}) == (p, None)
    with pytest.raises(ValueError, match="^k_x = -1 must be > 0$"):
        apply_overrides(p, qc, {"k_x": -1})
    with pytest.raises(ValueError, match="unknown parameter 'kx'"):
        apply_overrides(p, qc, {"kx": 1.0})
    with pytest.raises(ValueError, match="no quarter car"):
        apply_overrides(p, None, {"k_susp": 3e4})
    assert isinstance(qc2, QuarterCarParams)


def test_file_then_overrides(tmp_path):
    (tmp_path / "p.toml").write_text("# a fitted set\nk_vr = 2e6\n[quarter_car]\nc_susp = 3000\n")
    p, qc = apply_overrides(
        tyre("frey_ps2", FREY_LOAD), quarter_car("frey_ps2", FREY_LOAD), load_params_file(tmp_path / "p.toml")
    )
    assert p.k_vr == 2e6 and qc.c_susp == 3000.0
