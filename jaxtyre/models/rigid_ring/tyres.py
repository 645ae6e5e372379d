"""Built-in tyres: published facts -> `TyreParams` (and `QuarterCarParams`).

The only source of tyre data is `shared/reference/tyres.md`; each raw fact below
is typed once, in a small frozen dataclass per tyre, with its source. Every
derived quantity is computed from those facts by the small functions that
follow (no hand-typed derived number).

```python
from jaxtyre.models.rigid_ring.tyres import tyre, quarter_car, TYRE_NAMES
p = tyre("frey_ps2", 5778.0)          # TyreParams at a 5778 N static wheel load
qc = quarter_car("frey_ps2", 5778.0)  # QuarterCarParams (None where not published)
```

The load (N, static vertical wheel load) is an argument because the contact
half length `a_half`, hence the tread mass fraction `f = 2a / (2 pi R)`, and
(for the TNO tyre) the deflection-dependent rolling radius follow from it.

Model conventions used by the derivations (ISO 8855: x forward, z up, rotation
`theta` about +y): with the rim fixed, the ring's bottom material point moves
forward by `x_ring - r_eff * theta_ring`; the circumferential residual spring
`k_cr` joins it to the tread mass.

Choices that are ours (no source gives them) are marked **choice** in the
comments and repeated in the functions' docstrings.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from dataclasses import dataclass

import numpy as np

# --------------------------------------------------------------------------
# Units and constants
# --------------------------------------------------------------------------
#: m/s^2; the project's stated value for m_body = load / g (tyres brief); see `jaxtyre.constants`.
from ...constants import G  # noqa: E402
from ...io.tir import is_tir, read_tir, rigid_ring_facts
from .modes import UNLOADED_REFERENCE_LOAD
from .params import QuarterCarParams, TyreParams, check_value

#: Pa per psi: 1 lbf / in^2 = 0.45359237 kg * 9.80665 m/s^2 / (0.0254 m)^2 (exact definitions).
PSI = 0.45359237 * 9.80665 / 0.0254**2
#: Pa per bar.
BAR = 1.0e5
#: m per inch (exact).
INCH = 0.0254
#: m per statute mile (exact).
MILE = 1609.344
#: m per mm.
MM = 1.0e-3

# --------------------------------------------------------------------------
# Raw facts (tyres.md), one frozen record per tyre
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class FreyFacts:
    """Michelin Pilot Sport 2 245/45 R18, rigid ring model inputs (Frey, February 2009).

    Source: tyres.md section 1. Masses from cutting a tyre apart and weighing the
    pieces; stiffnesses from Michelin rigidity tests; damping as C = tau * K.
    """

    section_width: float = 0.245  # m
    rim_seat_diameter: float = 18 * INCH  # m (size designation R18)
    rolling_tread_width: float = 0.183  # m, contact patch width
    revs_per_mile: float = 778.0  # rev/mile -> R_eff
    overall_diameter: float = 0.67818  # m
    pressure: float = 29 * PSI  # Pa (29 psi = 199.9 kPa)
    spindle_mass_max: float = 589.0  # kg, load at maximum solicitation
    spindle_mass_min: float = 362.0  # kg, minimum
    bead_mass: float = 2.252  # kg
    bead_inertia: float = 0.148  # kg m^2
    sidewall_mass: float = 1.798  # kg
    sidewall_inertia: float = 0.155  # kg m^2
    summit_mass: float = 5.871  # kg (belt)
    summit_inertia: float = 0.632  # kg m^2
    tread_mass: float = 1.993  # kg
    tread_inertia: float = 0.222  # kg m^2
    rim_mass: float = 17.330  # kg
    rim_inertia: float = 0.725  # kg m^2
    k_z: float = 261347.0  # N/m, K_tyre_z
    tau_z: float = 0.0008  # s, C_tyre_z = tau_z K_tyre_z
    k_x: float = 1354447.0  # N/m, K_tyre_x
    tau_x: float = 0.0010  # s
    k_theta: float = 60057.0  # N m/rad, K_tyre_theta
    tau_theta: float = 0.0012  # s
    k_vr: float = 1775149.0  # N/m, K_vr
    tau_vr: float = 0.0010  # s
    k_cr: float = 2692900.0  # N/m, K_cr
    tau_cr: float = 0.0010  # s

    @property
    def tyre_mass(self) -> float:
        """kg, the four weighed tyre pieces together."""
        return self.bead_mass + self.sidewall_mass + self.summit_mass + self.tread_mass


@dataclass(frozen=True)
class LexusQuarterCarFacts:
    """2007 Lexus IS350 front corner (tyres.md section 1, quarter car row)."""

    springs: tuple = (29.4e3, 28.6e3, 34.1e3, 34.6e3)  # N/m, four measured axle springs
    dampers: tuple = (1400.0, 4500.0)  # N s/m, compression and rebound
    m_unsprung: float = 53.0  # kg per wheel position: axle + rim + tyre


@dataclass(frozen=True)
class TnoFacts:
    """The facts of an MF-Swift property file the rigid ring derivation takes (`_tno`), SI units.

    The field names are the .tir keys (their sections: `io.tir.FACT_SECTIONS`). The built-in
    `tno_205_60r15` (Delft-Tyre 205/60 R15, MF-Tyre/MF-Swift 6.2, TNO 2013; tyres.md section 2)
    is the file `jaxtyre/data/tyres/tno_205_60r15.tir` (`TNO`); `--tyre FILE.tir` another.
    """

    UNLOADED_RADIUS: float  # m
    WIDTH: float  # m, section width (DIMENSION)
    RIM_RADIUS: float  # m
    FNOMIN: float  # N
    MASS: float  # kg, whole tyre
    IYY: float  # kg m^2
    BELT_MASS: float  # kg
    BELT_IYY: float  # kg m^2
    VERTICAL_STIFFNESS: float  # N/m
    VERTICAL_DAMPING: float  # N s/m (not used: see `_tno`)
    LONGITUDINAL_STIFFNESS: float  # N/m
    FREQ_LONG: float  # Hz, fore/aft and vertical belt mode
    FREQ_WINDUP: float  # Hz
    DAMP_LONG: float  # -, damping ratio
    DAMP_WINDUP: float  # -, damping ratio
    DAMP_RESIDUAL: float  # s, "residual damping (proportional to stiffness)"
    Q_RA1: float
    Q_RA2: float
    ELLIPS_SHIFT: float
    ELLIPS_LENGTH: float
    ELLIPS_HEIGHT: float
    ELLIPS_ORDER: float
    PDX1: float  # peak longitudinal friction at FNOMIN
    PKX1: float  # longitudinal slip stiffness K_xk / F_z at FNOMIN
    PKX2: float  # its variation with load
    PKX3: float  # exponential variation with load


@dataclass(frozen=True)
class VanFacts:
    """JMC Ford Transit minibus tyre 225/70 R15C (seed 002, Tables 1 and 2)."""

    radius: float = 348 * MM  # m ("Radius /mm 348")
    section_width: float = 225 * MM  # m
    rim_seat_diameter: float = 15 * INCH  # m (tyre specification 225/70R15C)
    k_total: float = 190.0 / MM  # N/m (190 N/mm, total vertical stiffness)
    c_total: float = 0.05 / MM  # N s/m (0.05 N s/mm, total vertical damping)
    pressure: float = 2.5 * BAR  # Pa
    tread_depth: float = 8 * MM  # m ("Tread depth /mm 8")
    tyre_mass: float = 9.37  # kg
    rolling_circumference: float = 2185 * MM  # m
    front_axle_load: float = 1145.0  # kg (Table 2), so 1145 g / 2 per front wheel


FREY = FreyFacts()
LEXUS_IS350_FRONT = LexusQuarterCarFacts()
#: The shipped property file of the built-in tno_205_60r15 (package data: the one copy of its facts).
TNO_TIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "data", "tyres", "tno_205_60r15.tir")
TNO_TIR = os.path.normpath(TNO_TIR)
VAN = VanFacts()


@functools.cache
def _lazy(name: str):
    """`TNO` (the shipped file's facts), `TREADS` and `REFERENCE_LOADS`, made on first use: importing
    the module reads no file."""
    if name == "TNO":
        return TnoFacts(**rigid_ring_facts(read_tir(TNO_TIR)))
    if name == "TREADS":
        return _treads()
    if name == "REFERENCE_LOADS":
        return _reference_loads()
    raise AttributeError(name)


def __getattr__(name: str):
    if name in ("TNO", "TREADS", "REFERENCE_LOADS"):
        return _lazy(name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

@dataclass(frozen=True)
class TreadFacts:
    """The tread of a tyre, for seed 002 Eq. 3 (FTire's tread block stiffness).

    `positive_pct` P: the share of the tread surface that is rubber, not groove (%);
    `shore_a`: the tread rubber's hardness (Shore A); `depth` d_tread and `base` d_tread,0
    (rubber over the belt at zero tread depth), so the block height h = depth + base (m);
    `width` w: the rolling tread width (m). Shared by the rigid ring's contact stiffness
    (`contact_penalty`) and the flexible ring's blocks (`flexring_params.from_tyre`).
    """

    positive_pct: float
    shore_a: float
    depth: float
    base: float
    width: float

    @property
    def height(self) -> float:
        """Block height h = d_tread + d_tread,0 (m)."""
        return self.depth + self.base


#: Rolling tread width over section width, Frey's 0.183 / 0.245: the only tyre that gives both,
#: used for the tyres that give only a section width (tno, van). **Choice.**
TREAD_OVER_SECTION_WIDTH = FREY.rolling_tread_width / FREY.section_width

#: Tread facts per tyre. None of the sources gives P or the hardness; seed 002 Table 1 gives the
#: van's tread depth (8 mm) and no other tread depth is published for these tyres.
#: **Choices** (typical new passenger-car and van tyres, see docs/tyres.md): P = 70 % (summer and
#: van tyres 65-75 %: the grooves take a quarter to a third of the tread surface); tread rubber
#: Shore A 65 (tread compounds 60-70); 8 mm tread depth for the car tyres too (new car tyres
#: 7-9 mm); 2 mm undertread (d_tread,0: the rubber left over the belt when the grooves are worn
#: through, 1.5-3 mm).
#: (`TREADS`, made on first use.)
def _treads() -> dict:
    return {
        "frey_ps2": TreadFacts(70.0, 65.0, 8.0 * MM, 2.0 * MM, FREY.rolling_tread_width),
        "tno_205_60r15": TreadFacts(70.0, 65.0, 8.0 * MM, 2.0 * MM, _lazy("TNO").WIDTH * TREAD_OVER_SECTION_WIDTH),
        "van_225_70r15c": TreadFacts(70.0, 65.0, VAN.tread_depth, 2.0 * MM, VAN.section_width * TREAD_OVER_SECTION_WIDTH),
    }

#: Project choices (no source gives them), named so they are typed once.
ZETA_CONTACT = 0.5  # damping ratio of the tread mass on the contact stiffness
MU_DRY = 1.0  # dry drum / asphalt friction for the tyres without a friction fact

# --------------------------------------------------------------------------
# Small derivations (each one relation; tested one by one)
# --------------------------------------------------------------------------


def radius_from_revs_per_mile(revs_per_mile: float) -> float:
    """Dynamic rolling radius (m) from a revolutions-per-mile figure: 1 mile / revs / (2 pi)."""
    return MILE / revs_per_mile / (2.0 * math.pi)


def radius_from_circumference(circumference: float) -> float:
    """Rolling radius (m) from a rolling circumference (m)."""
    return circumference / (2.0 * math.pi)


def contact_half_length_from_pressure(load: float, pressure: float, width: float) -> float:
    """Half contact length a (m) from load = pressure x area (Frey 2009 / seed rule).

    Contact area = load / pressure, contact length = area / width, a = length / 2.
    """
    return load / (pressure * width) / 2.0


def contact_fraction(a: float, radius: float) -> float:
    """Fraction f of the circumference inside the contact patch: 2a / (2 pi R)."""
    return 2.0 * a / (2.0 * math.pi * radius)


def mfswift_belt_stiffness(freq_hz: float, mass: float) -> float:
    """MF-Swift belt stiffness (2 pi f)^2 m: N/m from a mass, N m/rad from an inertia."""
    return (2.0 * math.pi * freq_hz) ** 2 * mass


def damper_from_ratio(zeta: float, k: float, m: float) -> float:
    """Damper of damping ratio zeta on spring k and mass m: 2 zeta sqrt(k m)."""
    return 2.0 * zeta * math.sqrt(k * m)


def series(*ks: float) -> float:
    """Springs in series: 1 / sum(1/k)."""
    return 1.0 / sum(1.0 / k for k in ks)


def series_residual(k_total: float, k_part: float) -> float:
    """The spring that, in series with `k_part`, gives `k_total`: 1/k = 1/k_total - 1/k_part."""
    if not k_part > k_total:
        raise ValueError(
            f"series residual: part stiffness {k_part:g} must exceed the total {k_total:g}"
        )
    return 1.0 / (1.0 / k_total - 1.0 / k_part)


def mfswift_contact_half_length(rho: float, r0: float, q_ra1: float, q_ra2: float) -> float:
    """MF-Swift contact half length a = R0 (Q_RA2 rho/R0 + Q_RA1 sqrt(rho/R0)) (m), rho the deflection."""
    return r0 * (q_ra2 * rho / r0 + q_ra1 * math.sqrt(rho / r0))


def rolling_radius_radial(r0: float, rho: float) -> float:
    """Effective rolling radius of a radial tyre, r_e ~ R0 - rho/3 (m).

    The common textbook approximation for radial tyres (see Pacejka, *Tire and
    Vehicle Dynamics*, on the effective rolling radius): the belt is nearly
    inextensible, so the rolling radius sits about a third of the deflection
    below the free radius, between it and the loaded radius R0 - rho. (The
    .tir's own BREFF/DREFF/FREFF rule needs parameters tyres.md does not give.)
    """
    return r0 - rho / 3.0


def ellipse_cams(r0: float, a: float, T: TnoFacts | None = None) -> dict[str, float]:
    """Tandem elliptical cams from the TNO .tir's dimensionless ELLIPS ratios.

    a_e = ELLIPS_LENGTH R0, b_e = ELLIPS_HEIGHT R0, c_e = ELLIPS_ORDER and
    l_s = ELLIPS_SHIFT a with a the HALF contact length. The .tir calls
    ELLIPS_SHIFT only "scaling of distance between front and rear ellipsoid".
    **Choice**: Schmeitz' tandem base is a fraction of the contact patch, and
    the cams must stay inside it. With l_s = 0.83 a the two cams (centred about
    the contact centre) sit at +-0.42 a; with 2a they would be at +-0.83 a,
    near the patch edges, and if the rear cam trails the front one by l_s
    (front cam at the contact centre) it would fall outside the patch (1.67 a
    behind). The TNO ratios are the only published set, so frey and van use
    them too, with their own R0 and a. `T`: the facts of another property file.
    """
    T = _lazy("TNO") if T is None else T
    return {
        "a_e": T.ELLIPS_LENGTH * r0,
        "b_e": T.ELLIPS_HEIGHT * r0,
        "c_e": T.ELLIPS_ORDER,
        "l_s": T.ELLIPS_SHIFT * a,
    }


def shore_a_modulus(shore_a: float) -> float:
    r"""Young's modulus of a rubber (Pa) from its Shore A hardness $S$: FTire's relation as seed 002
    gives it beside Eq. 3,

    $$E(S) = 10^{a}\ \mathrm{N/m^2},\qquad a = 5.33905 + 0.020477\,S .$$

    Shore 60 -> 3.70 MPa, 65 -> 4.68 MPa, 70 -> 5.92 MPa. Within 8 % of Gent's indentation relation
    (A. N. Gent, "On the relation between indentation hardness and Young's modulus", Trans. Inst.
    Rubber Ind. 34 (1958) 46-57; $E = 0.0981\,(56 + 7.62336\,S) / (0.137505\,(254 - 2.54\,S))$ MPa)
    over Shore 55-70 (the tests compare the two).
    """
    return 10.0 ** (5.33905 + 0.020477 * shore_a)


def tread_block_stiffness(tread: TreadFacts, area: float) -> float:
    r"""Radial stiffness (N/m) of the tread rubber under the belt area `area` (m^2): seed 002 Eq. 3,

    $$c = \frac{P}{100}\,\frac{\Delta A}{h}\,E(S),\qquad h = d_\mathrm{tread} + d_\mathrm{tread,0},$$

    the rubber columns (the positive share $P$ % of $\Delta A$) of height $h$ (m) in compression,
    $E$ from the hardness (`shore_a_modulus`). For one FTire block $\Delta A = 2\pi r_\mathrm{belt}
    w / (n_\mathrm{seg} n_\mathrm{blocks})$; for a whole contact patch $\Delta A = 2a\,w$ (the
    blocks in parallel). The tangential block stiffness is a third of it (seed 002 Eq. 4).
    """
    return tread.positive_pct / 100.0 * area / tread.height * shore_a_modulus(tread.shore_a)


def contact_penalty(tread: TreadFacts, a_half: float, m_tread: float) -> dict[str, float]:
    r"""Unilateral tread-road contact of the rigid ring: the tread blocks of its contact patch in parallel.

    $k_\mathrm{contact}$ = `tread_block_stiffness(tread, 2 a w)`, i.e. seed 002 Eq. 3 over the patch
    $2a \times w$ ($a$ the contact half length at this load, $w$ the rolling tread width), the same
    tread fact the flexible ring's blocks take (so the two models share it);
    $c_\mathrm{contact} = 2\zeta\sqrt{k_\mathrm{contact}\,m_\mathrm{tread}}$ with $\zeta$ = 0.5 (a choice).
    The tangential bristle is $k_\mathrm{contact}/3$ (seed 002 Eq. 4; `models.rigid_ring`).
    """
    k = tread_block_stiffness(tread, 2.0 * a_half * tread.width)
    return {"k_contact": k, "c_contact": damper_from_ratio(ZETA_CONTACT, k, m_tread)}


def rigid_ring_masses(
    *, rim_m, rim_i, bead_m, bead_i, side_m, side_i, summit_m, summit_i, tread_m, tread_i, f
) -> dict[str, float]:
    """Rigid ring mass apportioning (Frey 2009; the seed paper's rule).

    rim side = rim + bead + half sidewall; ring = summit + half sidewall +
    (1 - f) tread; tread element = f tread (a point mass: no inertia of its own).
    Inertias alike.
    """
    return {
        "m_rim": rim_m + bead_m + 0.5 * side_m,
        "i_rim": rim_i + bead_i + 0.5 * side_i,
        "m_ring": summit_m + 0.5 * side_m + (1.0 - f) * tread_m,
        "i_ring": summit_i + 0.5 * side_i + (1.0 - f) * tread_i,
        "m_tread": f * tread_m,
    }


# --------------------------------------------------------------------------
# Eigenproblems of THIS model (rim fixed, no road contact), numpy only
# --------------------------------------------------------------------------


def _modes(m_diag: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undamped modes of M q'' + K q = 0, M diagonal.

    Returns (frequencies in Hz, ascending; energy[i, j] = share of mode j's
    modal kinetic energy in coordinate i, columns summing to 1).
    """
    s = 1.0 / np.sqrt(m_diag)
    lam, v = np.linalg.eigh(s[:, None] * k * s[None, :])
    return np.sqrt(lam) / (2.0 * math.pi), v**2


def vertical_modes(k_z, k_vr, m_ring, m_tread):
    """Vertical 2-DOF (ring z, tread z): k_z ring to the fixed rim, k_vr ring to tread."""
    k = np.array([[k_z + k_vr, -k_vr], [-k_vr, k_vr]], dtype=float)
    return _modes(np.array([m_ring, m_tread], dtype=float), k)


def inplane_modes(k_x, k_theta, k_cr, m_ring, i_ring, m_tread, r, r_arm=None):
    """Longitudinal + rotational 3-DOF (ring x, ring theta, tread x).

    k_x and k_theta tie the ring to the fixed rim; k_cr stretches by
    x_tread - (x_ring - r theta_ring) (bottom point of a ring turned by theta
    about +y, x forward, z up; r = r_eff, the kinematics) and turns the ring with the
    arm `r_arm` (the loaded radius, `models.rigid_ring`; default r). With r_arm != r the
    stiffness matrix is not symmetric: the modes are those of M^-1 K (real for these
    near-symmetric matrices), energy shares from its eigenvectors.
    """
    r_arm = r if r_arm is None else r_arm
    g = np.array([-1.0, r, 1.0])
    h = np.array([-1.0, r_arm, 1.0])
    k = np.diag([k_x, k_theta, 0.0]) + k_cr * np.outer(h, g)
    m = np.array([m_ring, i_ring, m_tread], dtype=float)
    if r_arm == r:
        return _modes(m, k)
    lam, v = np.linalg.eig(k / m[:, None])
    order = np.argsort(lam.real)
    lam, v = lam.real[order], np.real(v[:, order])
    energy = m[:, None] * v**2
    return np.sqrt(lam) / (2.0 * math.pi), energy / energy.sum(axis=0)


def radial_residual(k_total: float, k_z: float, k_contact: float) -> float:
    """k_vr such that k_z, k_vr and the contact stiffness `k_contact` in series give the
    tyre's total static vertical stiffness `k_total`."""
    return series_residual(series_residual(k_total, k_contact), k_z)


def circumferential_residual(k_total_long: float, k_x: float, k_theta: float, r: float, k_contact: float,
                             r_arm: float | None = None) -> float:
    """k_cr from the locked-rim longitudinal stiffness (MF-Swift's LONGITUDINAL_STIFFNESS).

    A force F at the contact, rim locked: the ring moves F/k_x, turns by r_arm F/k_theta
    (the loaded radius is the arm; default r) moving its bottom point r r_arm F/k_theta
    (r = r_eff, the kinematics), the residual spring stretches F/k_cr and the contact
    bristle (k_contact / 3) F/k_t. So
    1/K_L = 1/k_x + r r_arm/k_theta + 1/k_cr + 3/k_contact.
    """
    k_t = k_contact / 3.0
    r_arm = r if r_arm is None else r_arm
    rest = 1.0 / k_total_long - 1.0 / k_x - r * r_arm / k_theta - 1.0 / k_t
    if not rest > 0:
        raise ValueError(
            f"circumferential residual: k_x = {k_x:g}, k_theta = {k_theta:g} already give a "
            f"longitudinal stiffness below {k_total_long:g} N/m"
        )
    return 1.0 / rest


def solve_vertical_split(k_total, freq_hz, m_ring, m_tread, k_contact) -> tuple[float, float]:
    """(k_z, k_vr) with 1/k_total = 1/k_z + 1/k_vr + 1/k_contact and lowest vertical
    mode (rim fixed, no road) at `freq_hz`.

    Bisection on log k_z over (k_s, 1e6 k_s), k_s = series_residual(k_total, k_contact)
    the structure's share: the lowest frequency rises monotonically from
    sqrt(k_s/(m_ring+m_tread)) (k_vr rigid) to sqrt(k_s/m_tread) (k_z rigid).
    """
    k_s = series_residual(k_total, k_contact)

    def lowest(log_kz):
        kz = math.exp(log_kz)
        return vertical_modes(kz, radial_residual(k_total, kz, k_contact), m_ring, m_tread)[0][0]

    lo, hi = math.log(k_s) + 1e-9, math.log(k_s) + math.log(1e6)
    if not lowest(lo) < freq_hz < lowest(hi):
        raise ValueError(
            f"no sidewall/residual split gives a {freq_hz:g} Hz vertical mode "
            f"(reachable {lowest(lo):.4g} .. {lowest(hi):.4g} Hz)"
        )
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if lowest(mid) < freq_hz:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-15:
            break
    k_z = math.exp(0.5 * (lo + hi))
    return k_z, radial_residual(k_total, k_z, k_contact)


def _labelled_inplane(k_x, k_theta, k_cr, m_ring, i_ring, m_tread, r, r_arm=None):
    """(f of the ring-x-dominated mode, f of the ring-theta-dominated mode) in Hz."""
    f, e = inplane_modes(k_x, k_theta, k_cr, m_ring, i_ring, m_tread, r, r_arm)
    jx, jt = int(np.argmax(e[0])), int(np.argmax(e[1]))
    if jx == jt:
        raise ValueError("in-plane modes: no distinct ring-x and ring-theta modes")
    return f[jx], f[jt]


def solve_inplane_split(
    k_total_long, freq_long, freq_windup, m_ring, i_ring, m_tread, r, k_contact,
    arm_unloaded=None, arm_loaded=None,
) -> tuple[float, float, float]:
    """(k_x, k_theta, k_cr) so THIS model's belt modes match MF-Swift's.

    Conditions: the mode dominated by ring x (largest share of its kinetic
    energy) has `freq_long`, the one dominated by ring theta `freq_windup` (the free tyre:
    moment arm `arm_unloaded`, the loaded radius off the road), and the locked-rim series
    relation of `circumferential_residual` (the tyre on the road at its nominal load: arm
    `arm_loaded`); both default to r. Newton in (log k_x, log k_theta) with a
    central-difference Jacobian, started at the plain MF-Swift stiffnesses.
    """
    def residual(u):
        k_x, k_theta = math.exp(u[0]), math.exp(u[1])
        fx, ft = _labelled_inplane(
            k_x, k_theta, circumferential_residual(k_total_long, k_x, k_theta, r, k_contact, arm_loaded),
            m_ring, i_ring, m_tread, r, arm_unloaded,
        )
        return np.array([math.log(fx / freq_long), math.log(ft / freq_windup)])

    m_belt = m_ring + m_tread
    i_belt = i_ring + m_tread * r**2
    u = np.log([mfswift_belt_stiffness(freq_long, m_belt), mfswift_belt_stiffness(freq_windup, i_belt)])
    h = 1e-6
    for _ in range(50):
        res = residual(u)
        if np.max(np.abs(res)) < 1e-13:
            break
        jac = np.column_stack(
            [(residual(u + h * e) - residual(u - h * e)) / (2 * h) for e in np.eye(2)]
        )
        step = np.linalg.solve(jac, res)
        # Keep steps modest (a factor e at most) so the mode labels stay put.
        u = u - step / max(1.0, float(np.max(np.abs(step))))
    else:
        raise ValueError("in-plane split: Newton did not converge")
    k_x, k_theta = float(math.exp(u[0])), float(math.exp(u[1]))
    return k_x, k_theta, circumferential_residual(k_total_long, k_x, k_theta, r, k_contact, arm_loaded)


# --------------------------------------------------------------------------
# The three tyres
# --------------------------------------------------------------------------


def _frey(load: float) -> dict[str, float]:
    """frey_ps2 from Frey's rigid ring inputs (tyres.md section 1)."""
    F = FREY
    r_eff = radius_from_revs_per_mile(F.revs_per_mile)  # 778 rev/mile -> 0.3292 m
    r_free = F.overall_diameter / 2.0
    a = contact_half_length_from_pressure(load, F.pressure, F.rolling_tread_width)
    f = contact_fraction(a, r_eff)  # f = 2a / (2 pi R_eff), Frey's rule
    d = rigid_ring_masses(
        rim_m=F.rim_mass, rim_i=F.rim_inertia, bead_m=F.bead_mass, bead_i=F.bead_inertia,
        side_m=F.sidewall_mass, side_i=F.sidewall_inertia, summit_m=F.summit_mass,
        summit_i=F.summit_inertia, tread_m=F.tread_mass, tread_i=F.tread_inertia, f=f,
    )
    d.update(
        k_x=F.k_x, c_x=F.tau_x * F.k_x, k_z=F.k_z, c_z=F.tau_z * F.k_z,
        k_theta=F.k_theta, c_theta=F.tau_theta * F.k_theta,
        k_vr=F.k_vr, c_vr=F.tau_vr * F.k_vr, k_cr=F.k_cr, c_cr=F.tau_cr * F.k_cr,
        r_eff=r_eff, r_free=r_free, a_half=a, mu=MU_DRY,
    )
    d.update(ellipse_cams(r_free, a))
    d.update(contact_penalty(_lazy("TREADS")["frey_ps2"], a, d["m_tread"]))
    return d


def tno_tread(T: TnoFacts) -> TreadFacts:
    """The tread of a property file's tyre: tno_205_60r15's choices (`TREADS`), its own WIDTH."""
    return dataclasses.replace(_lazy("TREADS")["tno_205_60r15"], width=T.WIDTH * TREAD_OVER_SECTION_WIDTH)


def _tno_belt(load: float, T: TnoFacts | None = None) -> dict[str, float]:
    """Load-dependent part of tno_205_60r15 (or the tyre of facts `T`): deflection, contact, belt split, radii."""
    T = _lazy("TNO") if T is None else T
    r0 = T.UNLOADED_RADIUS
    rho = load / T.VERTICAL_STIFFNESS
    a = mfswift_contact_half_length(rho, r0, T.Q_RA1, T.Q_RA2)
    f = contact_fraction(a, r0)
    m_tread = f * T.BELT_MASS
    return {
        "m_tread": m_tread,
        "m_ring": (1.0 - f) * T.BELT_MASS,
        "i_ring": T.BELT_IYY - m_tread * r0**2,
        "r_eff": rolling_radius_radial(r0, rho),
        "r_free": r0,
        "a_half": a,
    }


@functools.lru_cache(maxsize=64)
def _tno_stiffnesses(T: TnoFacts | None = None) -> dict[str, float]:
    """Sidewall and residual stiffnesses of tno_205_60r15, solved once at FNOMIN.

    **Choice**: stiffness is a property of the tyre, not of the load, so the
    eigenproblems are solved with the belt split and r_eff at the file's
    nominal load FNOMIN (4000 N) and the result is used at every load. At
    another load the tread mass changes, so the model's free belt frequencies
    drift from FREQ_LONG / FREQ_WINDUP. (Solving at each load instead breaks
    down: from about 5.5 kN the growing tread mass mixes the ring-x and
    ring-theta modes so much that "the mode dominated by" no longer names two
    distinct modes, and above about 10 kN no vertical split reaches FREQ_LONG.)
    The contact stiffness in the series relations is the tread's (seed 002 Eq. 3,
    `contact_penalty`) over the FNOMIN patch; at another load the patch, and so
    k_contact, changes with it, so VERTICAL_STIFFNESS and LONGITUDINAL_STIFFNESS
    are the series totals at FNOMIN (the tread's share is small: 3.2 % of the
    vertical compliance).
    """
    T = _lazy("TNO") if T is None else T
    b = _tno_belt(T.FNOMIN, T)
    k_c = contact_penalty(tno_tread(T), b["a_half"], b["m_tread"])["k_contact"]
    k_z, k_vr = solve_vertical_split(T.VERTICAL_STIFFNESS, T.FREQ_LONG, b["m_ring"], b["m_tread"], k_c)
    # the moment arm is the ring's loaded radius r_free - e (models.rigid_ring), e = (F_z + m_ring g) / k_vr:
    # the free belt modes as `modes` "unloaded" computes them (its reference state carries
    # UNLOADED_REFERENCE_LOAD), the longitudinal stiffness on the road at FNOMIN

    r0 = T.UNLOADED_RADIUS
    k_x, k_theta, k_cr = solve_inplane_split(
        T.LONGITUDINAL_STIFFNESS, T.FREQ_LONG, T.FREQ_WINDUP,
        b["m_ring"], b["i_ring"], b["m_tread"], b["r_eff"], k_c,
        arm_unloaded=r0 - (UNLOADED_REFERENCE_LOAD + b["m_ring"] * G) / k_vr,
        arm_loaded=r0 - (T.FNOMIN + b["m_ring"] * G) / k_vr,
    )
    return {"k_x": k_x, "k_z": k_z, "k_theta": k_theta, "k_vr": k_vr, "k_cr": k_cr}


def _tno(load: float, T: TnoFacts | None = None) -> dict[str, float]:
    """tno_205_60r15 from the MF-Swift 6.2 .tir (tyres.md section 2); any property file's facts `T`.

    - deflection rho = load / VERTICAL_STIFFNESS (linear; the file's Q_FZ2 and
      bottoming terms are not used), a from the MF-Swift Q_RA relation,
      r_free = UNLOADED_RADIUS, r_eff = R0 - rho/3 (`rolling_radius_radial`).
    - masses: rim side = MASS - BELT_MASS, IYY - BELT_IYY (the tyre's non-belt
      part only: the .tir gives no rim, so the rig wheel's own rim is NOT in
      m_rim/i_rim). Belt split by the rigid ring rule: m_tread = f BELT_MASS,
      f = 2a/(2 pi R0); ring = (1 - f) BELT_MASS; i_ring = BELT_IYY - m_tread R0^2
      (tread element a point mass at the ring bottom; total belt inertia kept).
    - stiffnesses: the plain MF-Swift c_b = (2 pi FREQ)^2 m would NOT give
      FREQ_LONG / FREQ_WINDUP here, because the belt is split into ring + tread
      with residual springs between them; so k_z, k_vr solve this model's
      vertical 2-DOF and k_x, k_theta, k_cr its in-plane 3-DOF (rim fixed, no
      road) under the series relations 1/VERTICAL_STIFFNESS = 1/k_z + 1/k_vr +
      1/k_contact and 1/LONGITUDINAL_STIFFNESS = 1/k_x + r^2/k_theta + 1/k_cr +
      3/k_contact (locked rim: the ring's rotation and the contact bristle are in
      series too), at FNOMIN
      (`_tno_stiffnesses`).
    - sidewall damping c = 2 zeta sqrt(k m) (MF-Swift's definition) with zeta =
      DAMP_LONG (x, z) or DAMP_WINDUP (theta) and m the whole belt the sidewall
      carries in that mode (BELT_MASS; BELT_IYY).
    - residual damping: the .tir defines DAMP_RESIDUAL as "residual damping
      (proportional to stiffness)", i.e. a time constant in s, so c_vr =
      DAMP_RESIDUAL k_vr and c_cr = DAMP_RESIDUAL k_cr (the same form as Frey's
      C = tau K).
    - VERTICAL_DAMPING (50 N s/m) is not used: the vertical damping here is
      built from DAMP_LONG and DAMP_RESIDUAL.
    - mu = PDX1 (peak longitudinal friction at FNOMIN).
    """
    T = _lazy("TNO") if T is None else T
    d = _tno_belt(load, T)
    k = _tno_stiffnesses(T)
    d.update(k)
    d.update(
        c_x=damper_from_ratio(T.DAMP_LONG, k["k_x"], T.BELT_MASS),
        c_z=damper_from_ratio(T.DAMP_LONG, k["k_z"], T.BELT_MASS),
        c_theta=damper_from_ratio(T.DAMP_WINDUP, k["k_theta"], T.BELT_IYY),
        c_vr=T.DAMP_RESIDUAL * k["k_vr"],
        c_cr=T.DAMP_RESIDUAL * k["k_cr"],
        m_rim=T.MASS - T.BELT_MASS,
        i_rim=T.IYY - T.BELT_IYY,
        mu=T.PDX1,
    )
    d.update(ellipse_cams(d["r_free"], d["a_half"], T))
    d.update(contact_penalty(tno_tread(T), d["a_half"], d["m_tread"]))
    return d


def series_time_constant(k_z: float, tau_z: float, k_vr: float, tau_vr: float) -> float:
    """Low-frequency time constant (s) of k_z c_z in series with k_vr c_vr (c = tau k).

    Two Kelvin-Voigt elements in series have compliance sum_i 1/(k_i + j w c_i)
    ~ sum_i (1 - j w tau_i)/k_i at low frequency, i.e. one element of stiffness
    k = series(k_i) and time constant tau = k sum_i tau_i / k_i.
    """
    return series(k_z, k_vr) * (tau_z / k_z + tau_vr / k_vr)


def _van_belt(load: float) -> dict[str, float]:
    """Load-dependent part of van_225_70r15c: radii, contact, masses (see `_van`)."""
    F, V = FREY, VAN
    r_free = V.radius
    r_eff = radius_from_circumference(V.rolling_circumference)
    r_free_frey = F.overall_diameter / 2.0
    a = contact_half_length_from_pressure(load, V.pressure, _lazy("TREADS")["van_225_70r15c"].width)
    f = contact_fraction(a, r_eff)

    m_scale = V.tyre_mass / F.tyre_mass

    def piece(m_frey, i_frey):
        m = m_scale * m_frey
        gyration_ratio = math.sqrt(i_frey / m_frey) / r_free_frey
        return m, m * (gyration_ratio * r_free) ** 2

    bead_m, bead_i = piece(F.bead_mass, F.bead_inertia)
    side_m, side_i = piece(F.sidewall_mass, F.sidewall_inertia)
    summit_m, summit_i = piece(F.summit_mass, F.summit_inertia)
    tread_m, tread_i = piece(F.tread_mass, F.tread_inertia)
    seat_ratio = V.rim_seat_diameter / F.rim_seat_diameter
    d = rigid_ring_masses(
        rim_m=F.rim_mass * seat_ratio**2, rim_i=F.rim_inertia * seat_ratio**4,
        bead_m=bead_m, bead_i=bead_i, side_m=side_m, side_i=side_i,
        summit_m=summit_m, summit_i=summit_i, tread_m=tread_m, tread_i=tread_i, f=f,
    )
    d.update(r_eff=r_eff, r_free=r_free, a_half=a)
    return d


def belt_translation_frequency(k_x: float, m_belt: float) -> float:
    """Frequency (Hz) of the belt's rigid translation on its sidewalls, rim clamped: sqrt(k_x / m_b) / (2 pi).

    An axisymmetric ring on the sidewalls has one n = 1 frequency for every direction in the
    wheel plane (the flexible ring's step 4, `flexring_params.from_tyre`; MF-Swift likewise gives
    one FREQ_LONG for the "fore/aft and vertical belt mode").
    """
    return math.sqrt(k_x / m_belt) / (2.0 * math.pi)


@functools.lru_cache(maxsize=1)
def _van_stiffnesses() -> dict[str, float]:
    """Stiffnesses of van_225_70r15c, solved once at its reference load (see `_van`)."""
    F, V = FREY, VAN
    b = _van_belt(_lazy("REFERENCE_LOADS")["van_225_70r15c"])
    k_c = contact_penalty(_lazy("TREADS")["van_225_70r15c"], b["a_half"], b["m_tread"])["k_contact"]
    s = series_residual(V.k_total, k_c) / series(F.k_z, F.k_vr)  # structure: van over Frey
    k_x = s * F.k_x
    f_belt = belt_translation_frequency(k_x, b["m_ring"] + b["m_tread"])
    k_z, k_vr = solve_vertical_split(V.k_total, f_belt, b["m_ring"], b["m_tread"], k_c)
    return {
        "k_z": k_z, "k_vr": k_vr, "k_x": k_x, "k_cr": s * F.k_cr,
        "k_theta": s * F.k_theta * (V.radius / (F.overall_diameter / 2.0)) ** 2,
    }


def _van(load: float) -> dict[str, float]:
    """van_225_70r15c from seed 002 Table 1; its vertical split from its belt's translation mode.

    Given: r_free = radius, r_eff = rolling circumference / (2 pi), total
    vertical stiffness 190 N/mm and damping 0.05 N s/mm, tyre mass, pressure,
    section width, tread depth 8 mm. **Scaling rules (choices)**, borrowing
    dimensionless ratios from frey_ps2, the only rigid ring set measured piece by piece:

    - tyre pieces: Frey's mass fractions (bead, sidewall, summit, tread of his
      11.914 kg) applied to 9.37 kg; each piece's inertia m (rho_g R)^2 with
      Frey's radius-of-gyration ratio rho_g = sqrt(I/m)/R_free,frey and R =
      0.348 m.
    - rim (a 15 in steel rim; not given): Frey's rim mass scaled by the rim seat
      radius squared (a shell of proportional width and equal gauge), inertia
      by the fourth power (mass x radius of gyration^2). Seat radii from the
      size designations (R15, R18). Table 1's "rim radius 243" is not a 15 in
      seat radius (190.5 mm) and is not used.
    - contact: a = load / (pressure x width) / 2 with the rolling tread width
      = section width x Frey's 0.183/0.245 (`TREADS`); the tread's contact
      stiffness from seed 002 Eq. 3 over that patch (`contact_penalty`; 7.4e6 N/m
      at the reference load, 2.6 % of the vertical compliance).
    - structure: the 190 N/mm less the tread, k_s = series_residual(190e3,
      k_contact), is Frey's structure series(k_z, k_vr) scaled by s = k_s /
      series(frey k_z, k_vr); k_x, k_cr scaled by s, k_theta by s (R_van /
      R_frey)^2 (R = free radius).
    - **vertical split (from the belt, not Frey's ratio)**: a radial tyre's belt is a
      nearly inextensible ring on axisymmetric sidewalls, so its rigid translation on
      them is as stiff vertically as fore-aft: the unloaded belt vertical mode (rim
      clamped, off the road) is the belt's translation mode sqrt(k_x / m_b)
      (`belt_translation_frequency`; the flexible ring built for the van has exactly
      this n = 1 mode; MF-Swift likewise has one FREQ_LONG for both, 76.6 Hz for the
      TNO car tyre): 65.3 Hz. k_z and k_vr solve this model's vertical 2-DOF for that
      mode with k_z, k_vr and k_contact in series = 190 N/mm (`solve_vertical_split`),
      at the reference load (stiffness is a tyre property; the tread mass changes with
      the load). The rest of the compliance is the residual spring: the belt's
      flattening in the patch. Result: k_z = 1.161e6 N/m, k_vr = 2.344e5 N/m; of the
      29.6 mm static deflection 4.8 mm (16 %) sidewall, 24.0 mm (81 %) residual,
      0.76 mm (2.6 %) tread (TNO's measured split: 11 %, 86 %, 3 %). Cross-checked
      against the flexible ring of the van (calibrated only to the 190 N/mm total and
      the pressure-area contact length), whose belt centroid takes 22 % of its static
      deflection, the flattening 75 %, the tread 2.7 % (tests/test_flexring.py). Frey's
      own ratio (k_z 7 x softer than k_vr) put this mode at 28 Hz, with 86 % of the
      deflection in the sidewall.
    - damping: Frey's time constants tau = C/K in their ratios, all scaled by
      one factor so that the vertical pair (k_z c_z in series with k_vr c_vr)
      has the given total 0.05 N s/mm at low frequency (see
      `series_time_constant`).
    """
    F, V = FREY, VAN
    d = _van_belt(load)
    k = _van_stiffnesses()
    # the given damping belongs to the tyre's pair (k_z c_z in series with k_vr c_vr)
    tau_scale = V.c_total / (series(k["k_z"], k["k_vr"])
                             * series_time_constant(k["k_z"], F.tau_z, k["k_vr"], F.tau_vr))
    tau = {"z": F.tau_z, "vr": F.tau_vr, "x": F.tau_x, "cr": F.tau_cr, "theta": F.tau_theta}
    for name, t in tau.items():
        d[f"c_{name}"] = tau_scale * t * k[f"k_{name}"]
    d.update(k)
    d.update(mu=MU_DRY)
    d.update(ellipse_cams(d["r_free"], d["a_half"]))
    d.update(contact_penalty(_lazy("TREADS")["van_225_70r15c"], d["a_half"], d["m_tread"]))
    return d


_BUILDERS = {"frey_ps2": _frey, "tno_205_60r15": _tno, "van_225_70r15c": _van}

#: Names of the built-in tyres.
TYRE_NAMES = tuple(_BUILDERS)

#: A reference static wheel load (N) per tyre, from its source.
#: (`REFERENCE_LOADS`, made on first use.)
def _reference_loads() -> dict:
    return {
        "frey_ps2": FREY.spindle_mass_max * G,  # 589 kg spindle mass (maximum solicitation)
        "tno_205_60r15": _lazy("TNO").FNOMIN,
        "van_225_70r15c": VAN.front_axle_load * G / 2.0,  # front axle load over two wheels
    }


#: N: frey_ps2's nominal load (Frey's cleat test), and the load of a tyre that states none (a
#: parameter TOML file). Not `REFERENCE_LOADS["frey_ps2"]` (589 kg x g = 5778.09 N): the
#: command line's default has always been 5778 N.
DEFAULT_LOAD = 5778.0


def nominal_load(name_or_file) -> float:
    """The static vertical wheel load (N) a test of the tyre `name_or_file` takes when none is given.

    frey_ps2: `DEFAULT_LOAD` (5778 N); tno_205_60r15: its FNOMIN (4000 N); van_225_70r15c:
    its reference load (`REFERENCE_LOADS`, half the front axle load, 5616.225 N); an MF-Swift
    property file (.tir): its [VERTICAL] FNOMIN; anything else (a parameter TOML file, which
    states no load): `DEFAULT_LOAD`.
    """
    if name_or_file == "frey_ps2":
        return DEFAULT_LOAD
    if name_or_file in _BUILDERS:
        return float(_lazy("REFERENCE_LOADS")[name_or_file])
    if is_tir(name_or_file) and os.path.isfile(name_or_file):
        # every fact checked, as the tyre's build will: a bad file's message names all it lacks, not FNOMIN alone
        return float(rigid_ring_facts(read_tir(name_or_file))["FNOMIN"])
    return DEFAULT_LOAD


def nominal_load_source(name_or_file) -> str | None:
    """Where [`nominal_load`][] takes the load from, in words ("FNOMIN", ...), or None for a tyre
    that states none (a parameter TOML file: `DEFAULT_LOAD`)."""
    notes = {"frey_ps2": "Frey's cleat test", "tno_205_60r15": "FNOMIN",
             "van_225_70r15c": "half the front axle load"}
    if name_or_file in notes:
        return notes[name_or_file]
    return "FNOMIN" if is_tir(name_or_file) else None


def _check_name(name: str) -> None:
    if name not in _BUILDERS:
        raise ValueError(f"unknown tyre {name!r}: choose one of {', '.join(TYRE_NAMES)}")


def _check_load(load) -> float:
    try:
        v = float(load)
    except (TypeError, ValueError):
        raise ValueError(f"load = {load!r} is not a number (static vertical wheel load in N)") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"load = {load!r} N must be finite and > 0 (static vertical wheel load)")
    return v


def slip_stiffness(load: float, reference_load: float, T: TnoFacts | None = None) -> float:
    r"""Longitudinal slip stiffness $C_{F\kappa}$ (N per unit slip ratio) at `load` (N).

    Magic Formula 6.2 (pure longitudinal slip, nominal pressure, scaling factors 1):
    $$C_{F\kappa} = F_z\,(p_{Kx1} + p_{Kx2}\,df_z)\,e^{p_{Kx3}\,df_z},\qquad
      df_z = (F_z - F_{z0}) / F_{z0}.$$
    For `tno_205_60r15` these are its own .tir values with $F_{z0}$ = FNOMIN. frey_ps2 and
    van_225_70r15c publish no slip stiffness: they take the TNO tyre's load-normalised curve
    with $F_{z0}$ their own reference load (an estimate, stated as such: $C_{F\kappa}/F_z
    \approx 21.7$ at the reference load; passenger-car tyres measure 15-25). A property file's
    tyre (`tyre_from_facts`): its own PKX with its FNOMIN.
    """
    T = _lazy("TNO") if T is None else T
    dfz = (load - reference_load) / reference_load
    return load * (T.PKX1 + T.PKX2 * dfz) * math.exp(T.PKX3 * dfz)


def tyre(name: str, load: float) -> TyreParams:
    """The built-in tyre `name` at the static vertical wheel load `load` (N).

    Every value is checked with `params.check_value`; a load the derivation
    cannot carry (for example a contact patch longer than the tread allows)
    raises ValueError naming the tyre, the load and the rule.
    """
    _check_name(name)
    load = _check_load(load)
    try:
        d = _BUILDERS[name](load)
        d["c_fk"] = slip_stiffness(load, _lazy("REFERENCE_LOADS")[name])
        d = {n: check_value(n, v) for n, v in d.items()}
    except ValueError as e:
        raise ValueError(f"tyre {name!r} at load = {load:g} N: {e}") from None
    return TyreParams.from_dict(d)


def tyre_from_facts(facts: TnoFacts, load: float, label: str = "property file") -> TyreParams:
    """The rigid ring of an MF-Swift property file's facts (`io.tir.tno_facts`) at `load` (N):
    the derivation of tno_205_60r15 (`_tno`), slip stiffness from its PKX at its FNOMIN."""
    load = _check_load(load)
    try:
        d = _tno(load, facts)
        d["c_fk"] = slip_stiffness(load, facts.FNOMIN, facts)
        d = {n: check_value(n, v) for n, v in d.items()}
    except ValueError as e:
        raise ValueError(f"tyre {label!r} at load = {load:g} N: {e}") from None
    return TyreParams.from_dict(d)


def quarter_car(name: str, load: float) -> QuarterCarParams | None:
    """Quarter car published with the tyre `name`, or None where there is none.

    frey_ps2: 2007 Lexus IS350 front: k_susp = mean of the four axle springs,
    c_susp = mean of compression and rebound damping, m_unsprung = 53 kg
    (axle + rim + tyre), m_body = load / g - m_unsprung with g = 9.81.
    """
    _check_name(name)
    load = _check_load(load)
    if name != "frey_ps2":
        return None
    q = LEXUS_IS350_FRONT
    d = {
        "m_body": load / G - q.m_unsprung,
        "k_susp": float(np.mean(q.springs)),
        "c_susp": float(np.mean(q.dampers)),
        "m_unsprung": q.m_unsprung,
    }
    try:
        d = {n: check_value(n, v) for n, v in d.items()}
    except ValueError as e:
        raise ValueError(
            f"quarter car {name!r} at load = {load:g} N: {e} "
            f"(load / g must exceed the {q.m_unsprung:g} kg unsprung mass)"
        ) from None
    return QuarterCarParams(**d)
