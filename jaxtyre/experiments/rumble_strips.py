r"""Ride study: a van on milled shoulder rumble strips, predicted blind (seed 002), by two tyre models.

Seed 002 drove a JMC Ford Transit minibus over milled shoulder rumble strips and measured
the front axle's vertical vibration acceleration at 35 combinations of groove depth and
speed (and simulated the same with FTire in ADAMS). Those values are withheld from this
project: this experiment predicts them **blind**, from physics and the stated vehicle and
tyre data only (`shared/reference/tyres.md` section 3, `scenarios.md` "Shoulder rumble
strips"). Nothing here is fitted to, or tuned against, any acceleration value.

Every (depth, speed) cell is predicted by two structurally different tyre models on the
same quarter car, road and window:

- **RRT10** (`models.rigid_ring`): the rigid ring `van_225_70r15c` (`tyres._van`) at the
  static wheel load of the front corner, 1145 kg g / 2 = 5616 N, riding on the two-cam
  effective road (`road.envelope` with the TNO MF-Swift cam ratios, `tyres.ellipse_cams`):
  the cams envelop the grooves *before* the tyre model sees them.
- **The flexible ring** (`models.flexring`, `flexring_tyres.flexring_tyre`, used as it is):
  a belt of `FLEX_SEGMENTS` nodes with 5 tread blocks per segment touching the actual milled
  profile (averaged over one block's footprint, `flexring_scenario.contact_road`); the belt
  envelops the grooves itself, and its own modes (n = 0, 1, 2 ...) are in the response.

## The model

- **Quarter car**: the front corner ([`van_front_corner`][]): corner mass from the front
  axle load, unsprung mass from a McPherson corner build-up, suspension wheel rate from a
  ride frequency and damper from a damping ratio typical of a light commercial van; every
  choice with its reason in [`CORNER_CHOICES`][]. Linear spring and damper. The flexible
  ring's rim carries the unsprung mass less the belt, so both models carry the same masses.
- **Road**: milled circular-segment grooves (`road.groove_height`: the arc of the milling
  drum of radius $R = (w^2/4 + d^2)/(2d)$), width $w$ = 160 mm along the travel, depths
  6, 8, 10, 13, 15 mm, centre-to-centre period 305 mm (FHWA's 12 in; the seed gives none),
  on an otherwise flat, smooth road.

## One case: the crossing and its windows

The wheel starts settled in static equilibrium on the flat lead-in (RRT10: the rig's static
start, integrated from just before anything changes; the flexible ring: its steady-rolling
start, `flexring.integrator.rolling_start`, integrated from t = 0). The **contact patch** (half
length $a$ = the tyre's pressure-area `a_half`, which the flexible ring is calibrated to)
meets the strip when its front edge reaches the leading edge of the first groove, at
$t_c$ = `T_CONTACT` = 0.05 s for every case and both models (the RRT10 cams, $l_s/2 < a$
ahead of the centre, feel the groove a little later). Each case has its own number of
grooves $N$, the most for which the crossing, from that first contact until the patch's
rear edge leaves the last groove plus a settling time $t_\mathrm{settle}$ = `T_SETTLE` =
0.1 s, fits in the seed's simulated duration $T$ of that speed (3 s at 10-30 km/h, 2 s at
30-50, 1.5 s at 50-70, 1.2 s above 70):

$$ N = \max\left(1,\ \left\lfloor \frac{V (T - t_c - t_\mathrm{settle}) - w - 2a}{p} \right\rfloor + 1\right). $$

Metrics of the front axle's (the rim's) vertical acceleration, kinematic (gravity removed),
sampled at 2 kHz:

- **unfiltered** (`accel_peak_ms2`, `accel_rms_ms2`; `_flexring_` for the flexible ring):
  max $|\ddot z|$ and rms over the **crossing window**
  $[t_c,\ t_c + ((N-1)p + w + 2a)/V + t_\mathrm{settle}]$;
- **band-limited** (`accel_*_filtered_*`): the same window of the record band-passed
  0.5-200 Hz ([`band_limited`][]: a 2nd-order Butterworth high-pass and low-pass, applied
  forward and backward, so zero phase; $|H|^2$, -6 dB at both edges), the record of the
  case's own duration only (the backward pass is not causal), extended by rest (zeros) at
  both ends;
- **steady** (`accel_*_steady_*`): the band-limited signal over the **steady window**
  $[t_c + t_\mathrm{entry},\ t_c + ((N-1)p + w + 2a)/V]$: the entry transient (the first
  `T_ENTRY` = 0.2 s of the crossing, in which the wheel hop excited by the first grooves
  decays: its decay rate from the hand-built 2-DOF eigenproblem, `summary.json`
  `entry_transient`) and the exit are excluded; what is left is the periodic response to
  the groove train.

## Batching

Each model runs through its own batch solve. RRT10 ([`rrt10_builds`][], [`simulate_sets`][]):
one build per case (`RigidRingModel.build_alike`, `rigs.QuarterCar`), all sharing one solver
(the step and stages that hold every assumption set's tyre, from just before first contact);
a member is its case's build with its own road (`road.envelope` of `road.rumble`: one
envelope per (road set, depth) of its longest strip, cut after each member's last groove,
[`shorter_strip`][]), start position and quarter car as leaves, solved with its tyre by
`model.stacked_solve` (`solve_stacked`): the nominal set and every one-at-a-time variation
are members of one vmapped solve of common duration 3 s. The flexible ring ([`flex_batch`][]):
`models.flexring.batch.build_batch` of a build per seed duration (four compilations), each
member's ring, `FlexRig` ([`flex_rig`][]), block road ([`cut_block_roads`][]) and static shape
(one static solve per ring, load and speed, moved to each member's start) its own. Both
batches are split over the JAX CPU devices (`jaxtyre.sharding`; one device per core under
`jaxtyre experiment`: `run.shards_population`).

## Uncertainty

Each assumed quantity ([`variations`][]) is set to the low and to the high end of its
plausible range, the others nominal, and all 35 cases are rerun: unsprung mass, suspension
spring, suspension damper, groove period, the contact stiffness (RRT10's `k_contact`, the
flexible ring's tread blocks, x 0.5 .. x 2, damping ratio kept), the four cam ratios and the
split of the tyre's 190 N/mm between sidewall and residual springs (RRT10 only: the flexible
ring has no cams and its own vertical structure). The flexible ring runs the variations of
`FLEX_VARIATIONS` (the ones that act on it and are not negligible for RRT10).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import tempfile
import time
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ..constants import kmh_to_ms, ms_to_kmh
from ..features import butter2, sosfiltfilt
from ..model import stacked_solve
from ..models import build, get_model
from ..models.rigid_ring.equations import RRT10, G
from ..models.rigid_ring.rigs import QuarterCar
from ..models.rigid_ring.simulate import DEFAULT_DT, Solver
from ..models.rigid_ring.step import cheapest_step, fastest_rate, rkc_stages, spectrum
from ..models.rigid_ring.tyres import (FREY, REFERENCE_LOADS, TNO, VAN, damper_from_ratio, series, tyre,
                                       vertical_modes)
from ..rigs import QuarterCarParams
from ..road import DEFAULT_DX, EffectiveRoad, Profile, envelope, groove_radius, rumble
from ..scenario import Scenario
from ..sharding import padded_size, shard_batch, unshard
from ..trace import DEFAULT_SAMPLE_RATE

# --------------------------------------------------------------------------
# Facts (scenarios.md "Shoulder rumble strips", seed 002 Tables 3 and 4)
# --------------------------------------------------------------------------

TYRE = "van_225_70r15c"
DEPTHS_MM = (6.0, 8.0, 10.0, 13.0, 15.0)
#: km/h, one row per depth (scenarios.md table; row i belongs to DEPTHS_MM[i])
SPEEDS_KMH = (
    (21.41, 33.63, 47.15, 51.74, 62.15, 74.48, 80.4),
    (20.67, 37.69, 45.58, 50.1, 69.45, 78.72, 82.74),
    (21.24, 34.48, 49.06, 55.6, 67.06, 73.96, 80.45),
    (19.57, 31.03, 47.06, 55.98, 64.97, 73.95, 86.79),
    (19.93, 35.18, 45.05, 58.62, 68.23, 74.43, 89.16),
)
GROOVE_WIDTH = 0.160  # m, along the direction of travel
DEFAULT_PERIOD = 0.305  # m, FHWA 12 in centre-to-centre (the seed gives none)


def seed_duration(speed_kmh: float) -> float:
    """The seed's simulated duration (s): 3 s at 10-30 km/h, 2 s at 30-50, 1.5 s at 50-70, 1.2 s above 70."""
    if speed_kmh <= 30.0:
        return 3.0
    if speed_kmh <= 50.0:
        return 2.0
    if speed_kmh <= 70.0:
        return 1.5
    return 1.2


@dataclasses.dataclass(frozen=True)
class Case:
    depth: float  # m
    speed_kmh: float
    duration: float  # s, the seed's simulated duration at this speed

    @property
    def speed(self) -> float:
        return kmh_to_ms(self.speed_kmh)


#: The 35 cases, depth-major in the order of the scenarios.md table.
CASES = tuple(Case(d * 1e-3, v, seed_duration(v)) for d, row in zip(DEPTHS_MM, SPEEDS_KMH) for v in row)

#: the command line's options for this experiment (name -> (type, help)): none (`run`'s keywords
#: are for tests and scripts)
OPTIONS: dict = {}

# --------------------------------------------------------------------------
# The van's front corner (choices, each with its reason; never tuned to accelerations)
# --------------------------------------------------------------------------

#: kg, static mass on one front wheel: front axle load 1145 kg (seed 002 Table 2) over two wheels.
CORNER_MASS = VAN.front_axle_load / 2.0
#: N/m, the tyre's vertical stiffness (seed 002 Table 1), in series with the suspension in the ride rate.
K_TYRE = VAN.k_total

#: The chosen values and why (units SI; `summary.json` repeats them).
CORNER_CHOICES = {
    "m_unsprung": (50.0, "kg", (
        "McPherson front corner of a 1.9-3.3 t van, everything below the spring that moves with the "
        "wheel: tyre 9.4 kg (Table 1) + 15x6.5 steel rim ~9.5 + ventilated disc and caliper ~11 + hub and "
        "bearing ~4 + knuckle ~6 + the damper tube and half the coil spring ~5 + half the lower arm ~2.5 + "
        "half the tie rod and drive shaft ~2.5 = ~50 kg; typical 45-60 kg for this class")),
    "ride_frequency_hz": (1.35, "Hz", (
        "front ride frequency of a light commercial van, sprung mass on the ride rate (suspension in "
        "series with the 190 N/mm tyre; Gillespie's definition): 1.2-1.5 Hz, vans sprung for payload sit "
        "higher than cars (1.0-1.2 Hz); the middle of the range")),
    "damping_ratio": (0.30, "-", (
        "suspension damping ratio c / (2 sqrt(k_susp m_body)) of a comfort-tuned van, 0.25-0.35 "
        "(the linear damper stands for the mean of a stiffer rebound and a softer compression); the middle")),
}
#: The plausible ranges (low, high) of the corner choices.
CORNER_RANGES = {"m_unsprung": (45.0, 60.0), "ride_frequency_hz": (1.2, 1.5), "damping_ratio": (0.25, 0.35)}


def wheel_rate_for(ride_frequency_hz: float, m_body: float, k_tyre: float = K_TYRE) -> float:
    r"""Suspension wheel rate $k_s$ (N/m) that gives the sprung mass the ride frequency (Hz).

    Ride rate $K = (2\pi f)^2 m_s$ is $k_s$ in series with the tyre $k_t$, so $k_s = K k_t / (k_t - K)$.
    """
    k_ride = (2.0 * math.pi * ride_frequency_hz) ** 2 * m_body
    return k_ride * k_tyre / (k_tyre - k_ride)


def ride_frequency(qc: QuarterCarParams, k_tyre: float = K_TYRE) -> float:
    r"""Ride frequency (Hz): $\frac{1}{2\pi}\sqrt{K/m_s}$ with the ride rate $K = k_s k_t/(k_s + k_t)$."""
    return math.sqrt(series(qc.k_susp, k_tyre) / qc.m_body) / (2.0 * math.pi)


def damping_ratio(qc: QuarterCarParams) -> float:
    r"""Suspension damping ratio $\zeta = c_s / (2\sqrt{k_s m_s})$ (Gillespie)."""
    return qc.c_susp / (2.0 * math.sqrt(qc.k_susp * qc.m_body))


def wheel_hop_frequency(qc: QuarterCarParams, k_tyre: float = K_TYRE) -> float:
    r"""Wheel-hop frequency (Hz), body held: $\frac{1}{2\pi}\sqrt{(k_s + k_t)/m_u}$."""
    return math.sqrt((qc.k_susp + k_tyre) / qc.m_unsprung) / (2.0 * math.pi)


def van_front_corner(m_unsprung: float = CORNER_CHOICES["m_unsprung"][0],
                     ride_frequency_hz: float = CORNER_CHOICES["ride_frequency_hz"][0],
                     zeta: float = CORNER_CHOICES["damping_ratio"][0],
                     corner_mass: float = CORNER_MASS) -> QuarterCarParams:
    """The van's front-corner quarter car from the choices (see `CORNER_CHOICES` for the reasons).

    m_body = corner mass - m_unsprung (the wheel load stays 1145 kg g / 2); k_susp from the ride
    frequency on the ride rate; c_susp = 2 zeta sqrt(k_susp m_body).
    """
    m_body = corner_mass - m_unsprung
    k = wheel_rate_for(ride_frequency_hz, m_body)
    return QuarterCarParams(m_body=m_body, k_susp=k, c_susp=damper_from_ratio(zeta, k, m_body), m_unsprung=m_unsprung)


NOMINAL_CORNER = van_front_corner()

# --------------------------------------------------------------------------
# Every assumed quantity of a run, and the one-at-a-time variations
# --------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Assumptions:
    """The assumed (not given) quantities of one run; the defaults are the nominal choices.

    The corner's physical values are varied, not the reasons behind them: changing the unsprung
    mass keeps the spring and damper (m_body = corner mass - m_unsprung); changing the spring keeps
    the damper, and vice versa. Cams: the MF-Swift dimensionless ratios (a_e = length R0, b_e =
    height R0, c_e = order, l_s = shift a). `k_contact_factor` scales the tread-road contact
    stiffness of both models (RRT10's k_contact and tangential bristle, the flexible ring's blocks,
    radial and tangential) with their damping ratio kept (damping x sqrt(factor)).
    """

    m_unsprung: float = NOMINAL_CORNER.m_unsprung  # kg
    k_susp: float = NOMINAL_CORNER.k_susp  # N/m
    c_susp: float = NOMINAL_CORNER.c_susp  # N s/m
    period: float = DEFAULT_PERIOD  # m
    ellips_length: float = TNO.ELLIPS_LENGTH
    ellips_height: float = TNO.ELLIPS_HEIGHT
    ellips_order: float = TNO.ELLIPS_ORDER
    ellips_shift: float = TNO.ELLIPS_SHIFT
    belt_vertical_hz: float | None = None  # Hz; None: the tyre's own split (tyres._van)
    k_contact_factor: float = 1.0  # x the tyre's own contact stiffness

    def corner(self) -> QuarterCarParams:
        return QuarterCarParams(m_body=CORNER_MASS - self.m_unsprung, k_susp=self.k_susp, c_susp=self.c_susp,
                                m_unsprung=self.m_unsprung)

    def cams(self, p) -> dict:
        """Cam shape for tyre `p` (as `tyres.ellipse_cams`, with these ratios)."""
        return {"a_e": self.ellips_length * float(p.r_free), "b_e": self.ellips_height * float(p.r_free),
                "c_e": self.ellips_order, "l_s": self.ellips_shift * float(p.a_half)}

    def tyre(self, p):
        """The RRT10 tyre `p` with this split of its vertical stiffness (`retune_vertical_split`) and
        contact stiffness factor."""
        q = p if self.belt_vertical_hz is None else retune_vertical_split(p, self.belt_vertical_hz)
        f = self.k_contact_factor
        if f == 1.0:
            return q
        return q.replace(k_contact=float(q.k_contact) * f, c_contact=float(q.c_contact) * math.sqrt(f))

    def flex_tyre(self, pf):
        """The flexible ring `pf` with this contact stiffness factor (its tread blocks, radial and tangential)."""
        f = self.k_contact_factor
        if f == 1.0:
            return pf
        s = math.sqrt(f)
        return pf.replace(k_block=pf.k_block * f, kt_block=pf.kt_block * f,
                          c_block=pf.c_block * s, ct_block=pf.ct_block * s)

    def road_key(self) -> tuple:
        return (self.period, self.ellips_length, self.ellips_height, self.ellips_order, self.ellips_shift)


def belt_vertical_frequency(p) -> float:
    """Lowest vertical mode (Hz) of the ring + tread on the clamped rim, off the road (`tyres.vertical_modes`)."""
    return float(vertical_modes(float(p.k_z), float(p.k_vr), float(p.m_ring), float(p.m_tread))[0][0])


def _vertical_total(p) -> float:
    """The tyre's static vertical stiffness (N/m): k_z, k_vr and k_contact in series."""
    return series(float(p.k_z), float(p.k_vr), float(p.k_contact))


def frey_split_frequency(p) -> float:
    r"""The unloaded belt vertical mode (Hz) of tyre `p` with its sidewall and residual springs in Frey's
    ratio $k_z : k_{vr}$ (frey_ps2, the only rigid ring measured piece by piece), same total and contact."""
    k_tot, k_c = _vertical_total(p), float(p.k_contact)
    s = (1.0 / FREY.k_z + 1.0 / FREY.k_vr) / (1.0 / k_tot - 1.0 / k_c)
    return float(vertical_modes(s * FREY.k_z, s * FREY.k_vr, float(p.m_ring), float(p.m_tread))[0][0])


def retune_vertical_split(p, belt_vertical_hz: float):
    r"""The tyre `p` with its vertical stiffness split between sidewall $k_z$ and residual $k_{vr}$ so that the
    unloaded belt vertical mode is `belt_vertical_hz`, with the same total (k_z, k_vr, k_contact in series)
    and the same contact.

    Bisection on $\ln k_z$: the lowest mode of `tyres.vertical_modes` rises monotonically from
    $\sqrt{k/(m_\mathrm{ring}+m_\mathrm{tread})}$ to $\sqrt{k/m_\mathrm{tread}}$. The damping follows the van's
    rule (`tyres._van`): Frey's time constants $\tau_z, \tau_{vr}$ scaled by one factor $s$ so that the pair in
    series has the given 0.05 N s/mm at low frequency, $c = k^2 s (\tau_z/k_z + \tau_{vr}/k_{vr})$ with $k$ =
    series($k_z, k_{vr}$). Everything else is unchanged.
    """
    m_ring, m_tread = float(p.m_ring), float(p.m_tread)
    k_tot, k_c = _vertical_total(p), float(p.k_contact)
    rest = 1.0 / k_tot - 1.0 / k_c  # compliance of k_z and k_vr in series

    def split(log_kz):
        kz = math.exp(log_kz)
        return kz, 1.0 / (rest - 1.0 / kz)

    def lowest(log_kz):
        return vertical_modes(*split(log_kz), m_ring, m_tread)[0][0]

    lo, hi = -math.log(rest) + 1e-9, -math.log(rest) + math.log(1e6)
    if not lowest(lo) < belt_vertical_hz < lowest(hi):
        raise ValueError(f"no sidewall/residual split gives a {belt_vertical_hz:g} Hz belt vertical mode "
                         f"(reachable {lowest(lo):.4g} .. {lowest(hi):.4g} Hz)")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if lowest(mid) < belt_vertical_hz else (lo, mid)
        if hi - lo < 1e-14:
            break
    k_z, k_vr = split(0.5 * (lo + hi))
    s = VAN.c_total / (series(k_z, k_vr) ** 2 * (FREY.tau_z / k_z + FREY.tau_vr / k_vr))
    return p.replace(k_z=k_z, k_vr=k_vr, c_z=s * FREY.tau_z * k_z, c_vr=s * FREY.tau_vr * k_vr)


NOMINAL = Assumptions()
_m_s = NOMINAL_CORNER.m_body

#: The variations that the flexible ring runs too (it has no cams and its own vertical structure; the
#: suspension spring and damper moved RRT10's predictions by 2 % and 10 % at most).
FLEX_VARIATIONS = ("m_unsprung", "period", "k_contact_factor")


@functools.lru_cache(maxsize=1)
def variations() -> dict:
    """name -> (low, high, unit, reason). One at a time: the others stay nominal. A None end is the nominal."""
    p, _ = van_tyre()
    f_frey, f_own = frey_split_frequency(p), belt_vertical_frequency(p)
    lo_split = None if abs(f_frey - f_own) < 1e-6 * f_own else f_frey
    hi_split = None if abs(TNO.FREQ_LONG - f_own) < 1e-6 * f_own else TNO.FREQ_LONG
    return {
        "m_unsprung": (*CORNER_RANGES["m_unsprung"], "kg",
                       "front unsprung mass per corner of a McPherson 1.9-3.3 t van, wheel and tyre included; "
                       "k_susp and c_susp kept"),
        "k_susp": (wheel_rate_for(1.2, _m_s), wheel_rate_for(1.5, _m_s), "N/m",
                   "the wheel rates of ride frequencies 1.2 and 1.5 Hz (nominal masses); c_susp kept"),
        "c_susp": (damper_from_ratio(0.25, NOMINAL_CORNER.k_susp, _m_s),
                   damper_from_ratio(0.35, NOMINAL_CORNER.k_susp, _m_s),
                   "N s/m", "damping ratios 0.25 and 0.35 on the nominal spring and sprung mass"),
        "period": (0.275, 0.335, "m",
                   "groove period (not in the seed): FHWA 12 in (305 mm) +-10 %, i.e. 275-335 mm, "
                   "milled land of 115-175 mm between 160 mm grooves"),
        "k_contact_factor": (0.5, 2.0, "x", (
            "tread-road contact stiffness x 0.5 .. x 2 (RRT10 k_contact and its tangential bristle; the flexible "
            "ring's tread blocks), damping ratio kept: seed 002 Eq. 3 (c = P/100 dA/h E) with the positive "
            "profile P 60-80 %, Shore 60-70 (E 3.7-5.9 MPa) and the tread worn to new (h 4-10 mm) spans about "
            "a factor 4")),
        "ellips_length": (1.0, 1.6, "-",
                          "a_e / R0: the MF-Swift generic default 1.0 up to the measured TNO 205/60 R15 value 1.46 + 10 %"),
        "ellips_height": (0.86, 1.05, "-",
                          "b_e / R0: the TNO value 0.955 +-10 %, containing the generic default 1.0"),
        "ellips_order": (1.37, 1.8, "-",
                         "c_e: the TNO value 1.526 - 10 % up to the MF-Swift generic default 1.8"),
        "ellips_shift": (0.75, 0.92, "-",
                         "l_s / a: the TNO value 0.833 +-10 %, containing the generic default 0.8"),
        "belt_vertical_hz": (lo_split, hi_split, "Hz", (
            "how the tyre's 190 N/mm is split between sidewall (k_z, rim-ring) and residual (k_vr, ring-tread) "
            f"springs, read as the unloaded belt vertical mode: Frey's ratio gives {f_frey:.1f} Hz, MF-Swift's "
            f"measured TNO 205/60 R15 FREQ_LONG {TNO.FREQ_LONG:g} Hz (stiff sidewall, soft residual); the van's own "
            f"split (tyres._van) {f_own:.1f} Hz. An end equal to the nominal is not run")),
    }


class VariantSet(NamedTuple):
    name: str  # "nominal" or the varied assumption
    end: str  # "nominal", "low" or "high"
    assumptions: Assumptions
    flexring: bool  # the flexible ring runs this set too


def variant_sets(flex_variations: Sequence[str] = FLEX_VARIATIONS) -> list[VariantSet]:
    """The nominal first, then each variation's low and high end (`variations`)."""
    out = [VariantSet("nominal", "nominal", NOMINAL, True)]
    for name, (lo, hi, *_rest) in variations().items():
        for end, v in (("low", lo), ("high", hi)):
            if v is not None:  # None: this end is the nominal
                out.append(VariantSet(name, end, dataclasses.replace(NOMINAL, **{name: v}), name in flex_variations))
    return out


# --------------------------------------------------------------------------
# Road geometry and crossing windows
# --------------------------------------------------------------------------

T_CONTACT = 0.05  # s, time of the patch's first contact with the first groove, every case
T_SETTLE = 0.10  # s, settling after the patch leaves the last groove
T_ENTRY = 0.20  # s, entry transient left out of the steady window
X_LEAD = 0.10  # m, grid before the first groove's leading edge (x = 0)


def groove_count(case: Case, period: float, a_half: float, t_contact: float = T_CONTACT,
                 t_settle: float = T_SETTLE, width: float = GROOVE_WIDTH) -> int:
    """Grooves N such that first contact + crossing + settling fits in the case's duration (module doc)."""
    travel = case.speed * (case.duration - t_contact - t_settle) - width - 2.0 * a_half
    return max(1, int(math.floor(travel / period + 1e-9)) + 1)


def groove_centres(n: int, period: float, width: float = GROOVE_WIDTH) -> np.ndarray:
    """Centres (m) of the n grooves: the first one's leading edge at x = 0."""
    return width / 2.0 + period * np.arange(n)


def strip_centre(n: int, period: float, width: float = GROOVE_WIDTH) -> float:
    """Centre (m) of a strip of n grooves whose first leading edge is at x = 0 (`road.rumble`'s x_ref)."""
    return width / 2.0 + period * (n - 1) / 2.0


def strip_profile(depth: float, n_grooves: int, period: float, dx: float = DEFAULT_DX,
                  width: float = GROOVE_WIDTH) -> Profile:
    """The milled strip, `road.rumble`, placed with its first leading edge at x = 0, flat `X_LEAD` either side."""
    return rumble(depth=depth, width=width, period=period, count=n_grooves,
                  x_ref=strip_centre(n_grooves, period, width), dx=dx, margin=X_LEAD)


def strip_road(depth: float, n_grooves: int, period: float, cam: dict, dx: float = DEFAULT_DX,
               profile: Profile | None = None) -> EffectiveRoad:
    """The two-cam effective road (`road.envelope`) of `strip_profile`; `cam`: a_e, b_e, c_e, l_s (m, -).
    `profile`: that strip's `strip_profile` if already built (it does not depend on the cams)."""
    prof = strip_profile(depth, n_grooves, period, dx) if profile is None else profile
    return envelope(prof, cam["a_e"], cam["b_e"], cam["c_e"], cam["l_s"])


def shorter_strip(eff: EffectiveRoad, n_grooves: int, period: float, n_samples: int | None = None) -> np.ndarray:
    """`(w, tan_beta, dwdx)` (a (3, n_samples) array) of the first `n_grooves` of the strip whose effective
    road is `eff`, on `eff`'s grid extended (flat) to `n_samples`: `eff`'s tables, zero beyond the middle
    of the land after groove n (`x_cut`).

    Equal to `strip_road(..., n_grooves, ...)` (the test checks it to 1e-12): up to `x_cut` each cam rests
    on the same lands whether groove n+1 exists or not (the next groove starts (p - w)/2 = 72.5 mm after
    `x_cut`, beyond the front cam's l_s/2 = 28 mm), and from the middle of the land on both cams sit on
    flat road, where the effective road is exactly 0. One envelope per (set, depth) instead of one per
    case. The flexible ring's block road is cut at the same place (`cut_block_roads`).
    """
    tabs = np.stack([np.asarray(eff.w), np.asarray(eff.tan_beta), np.asarray(eff.dwdx)])
    out = np.zeros((3, eff.n if n_samples is None else n_samples))
    i = _strip_end(eff, n_grooves, period)
    out[:, :i] = tabs[:, :i]
    return out


def _strip_end(eff, n_grooves: int, period: float) -> int:
    """Number of grid points of `eff` at or before `x_cut`, the middle of the land after groove n."""
    x_cut = float(groove_centres(n_grooves, period)[-1] + period / 2.0)
    return int(np.searchsorted(np.asarray(eff.x), x_cut, side="right"))


class Crossing(NamedTuple):
    n_grooves: int
    x_start: float  # m, rim x at t = 0
    x_cut: float  # m, the strip ends here (middle of the land after the last groove)
    t_window: tuple  # (s, s): first contact .. the patch leaves the last groove + settling
    t_steady: tuple  # (s, s): first contact + T_ENTRY (at most half the crossing) .. the patch leaves the last groove


def crossing(case: Case, period: float, a_half: float) -> Crossing:
    """The case's groove count, road cut-off, start position and windows (the same for both models and
    every variant with this period): the patch of half length `a_half` meets the first groove at T_CONTACT."""
    n = groove_count(case, period, a_half)
    V = case.speed
    x_start = -a_half - V * T_CONTACT
    travel = (n - 1) * period + GROOVE_WIDTH + 2.0 * a_half
    t_exit = T_CONTACT + travel / V
    t_end = min(t_exit + T_SETTLE, case.duration)
    x_cut = float(groove_centres(n, period)[-1] + period / 2.0)
    t_entry = min(T_ENTRY, 0.5 * (t_exit - T_CONTACT))  # at most half the crossing (short test runs)
    return Crossing(n, x_start, x_cut, (T_CONTACT, t_end), (T_CONTACT + t_entry, t_exit))


# --------------------------------------------------------------------------
# The band-limited metric: a zero-phase Butterworth band-pass (`features.sosfiltfilt`)
# --------------------------------------------------------------------------

BAND_HZ = (0.5, 200.0)  # Hz, the band-limited metric's pass band


def band_sections(fs: float, band: tuple = BAND_HZ) -> np.ndarray:
    """The band-pass as second-order sections (2, 6): high-pass at band[0], low-pass at band[1] (`features.butter2`)."""
    return np.stack([butter2("highpass", band[0], fs), butter2("lowpass", band[1], fs)])


def band_pad(fs: float, band: tuple = BAND_HZ) -> int:
    r"""Samples of rest (zeros) put before and after a record for `band_limited`: three decay times
    $\sqrt2/\omega_c$ of the high-pass's poles, $\omega_c = 2\pi f_\mathrm{lo}$ (1.35 s at 0.5 Hz)."""
    return int(math.ceil(3.0 * math.sqrt(2.0) * fs / (2.0 * math.pi * band[0])))


def band_limited(x: np.ndarray, fs: float, band: tuple = BAND_HZ) -> np.ndarray:
    """`x` (along its last axis, sampled at `fs`) band-passed by `band_sections`, zero phase (`sosfiltfilt`).

    The record is extended by `band_pad` samples of zeros at both ends, then filtered without further padding
    (each pass starting at rest): before the record the van stood settled on the flat lead-in and after it
    settles on the flat road, so the acceleration there is zero. (scipy's default odd extension of 15
    samples, with each pass started in the steady state of its first sample, makes the 0.5 Hz high-pass
    ring for about a second after a record that ends mid-oscillation: a 60 Hz sine of amplitude 3 gains a
    peak of 3.8 near the end.)
    """
    n = band_pad(fs, band)
    pad = [(0, 0)] * (np.ndim(x) - 1) + [(n, n)]
    y = sosfiltfilt(band_sections(fs, band), np.pad(np.asarray(x, dtype=float), pad), padlen=0)
    return y[..., n:-n]


METRICS = ("peak", "rms", "peak_filtered", "rms_filtered", "peak_steady", "rms_steady")


def window_metrics(az: np.ndarray, t: np.ndarray, crossings: Sequence[Crossing], fs: float) -> dict:
    """Per member (rows of `az`, all of one duration, sampled at `t`): the six metrics of the module docstring.

    Returns {metric: array (members,)}.
    """
    filt = band_limited(az, fs)
    out = {k: np.empty(len(az)) for k in METRICS}
    for m, cr in enumerate(crossings):
        win = (t >= cr.t_window[0] - 1e-12) & (t <= cr.t_window[1] + 1e-12)
        std = (t >= cr.t_steady[0] - 1e-12) & (t <= cr.t_steady[1] + 1e-12)
        for key, sig, mask in (("", az[m], win), ("_filtered", filt[m], win), ("_steady", filt[m], std)):
            out["peak" + key][m] = np.max(np.abs(sig[mask]))
            out["rms" + key][m] = np.sqrt(np.mean(sig[mask] ** 2))
    return out


# --------------------------------------------------------------------------
# Batched runs: RRT10 and the flexible ring, each through its model's own batch solve
# --------------------------------------------------------------------------


def _stacked(trees):
    """Parameter sets stacked on a new leading axis, every leaf as float64 (`model.solve_stacked`'s `params`)."""
    return jax.tree_util.tree_map(lambda *xs: jnp.asarray(np.asarray(xs, dtype=float)), *trees)


def van_tyre():
    """The van tyre (RRT10) at the front corner's static wheel load (N)."""
    load = REFERENCE_LOADS[TYRE]
    return tyre(TYRE, load), load


def choose_step(p, load: float, sample_rate: float = DEFAULT_SAMPLE_RATE) -> tuple[float, float]:
    """(dt, |lambda|max): the cheapest RKC2 step of at most 1e-4 s that divides the output interval
    and holds the tyre's spectrum (`scenario.cheapest_step`, as a build chooses it)."""
    ev = spectrum(p, RRT10, load)
    fix = cheapest_step(ev, 1.0 / sample_rate, DEFAULT_DT)
    if fix is None:
        raise ValueError(f"the tyre's fastest mode (|lambda| = {fastest_rate(p, RRT10, load):.4g} 1/s) needs a "
                         f"step shorter than any RKC2 step of the output interval holds")
    return fix[0], fastest_rate(p, RRT10, load)


def stages_of(tyres_, load: float, dt: float) -> int:
    """RKC2's stages at `dt` that hold every tyre of the sets (the most any of them needs)."""
    need = [rkc_stages(q, RRT10, load, dt) for q in tyres_]
    if any(s is None for s in need):
        raise ValueError(f"dt = {dt:g} s: no RKC2 stage count holds every tyre of the sets; use a shorter step")
    return max(need)


def _cases(cases: Sequence[Case], time_scale: float) -> list[Case]:
    return [dataclasses.replace(c, duration=c.duration * time_scale) for c in cases]


def rrt10_builds(cases: Sequence[Case], duration: float, sample_rate: float, dt: float, stages: int) -> list:
    """One RRT10 build per case (`RigidRingModel.build_alike`, the van tyre on the quarter car, a flat road,
    the case's speed, the common `duration`), all sharing one solver: RKC2 at `dt` with `stages`, integrated
    from `QUIET_MARGIN` before the first contact (`T_CONTACT`). A member of the study is such a build with its
    own road, start position and quarter car (leaves) and solves with its own tyre (`model.solve_stacked`)."""
    from ..models.rigid_ring.roads import QUIET_MARGIN

    _, load = van_tyre()
    with tempfile.TemporaryDirectory() as folder:  # the quarter-car rig needs a quarter car: the nominal corner
        corner = os.path.join(folder, "van_front_corner.toml")
        with open(corner, "w", encoding="utf-8") as fh:
            fh.write("".join(f"{k} = {v!r}\n" for k, v in NOMINAL_CORNER.to_dict().items()))
        scns = [Scenario(model="rrt10", tyre=TYRE, rig="quarter-car", road="flat", speed_kmh=c.speed_kmh,
                         max_speed_kmh=c.speed_kmh, load=load, duration=duration, sample_rate=sample_rate, dt=dt,
                         params_file=corner) for c in cases]
        return get_model("rrt10").build_alike(scns, spec=Solver(dt=dt, stages=stages),
                                              t_start=T_CONTACT - QUIET_MARGIN)


def simulate_sets(sets: Sequence[Assumptions], cases: Sequence[Case] = CASES, time_scale: float = 1.0,
                  sample_rate: float = DEFAULT_SAMPLE_RATE, dt: float | None = None) -> dict:
    """RRT10: every (assumption set, case) pair as one vmapped solve (`rrt10_builds`, `model.stacked_solve`)
    split over the JAX devices (`sharding.shard_batch`). Returns arrays and per-member metadata.

    `time_scale` shortens every duration (tests); the physics is the same.
    """
    p, load = van_tyre()
    tyres_ = [a.tyre(p) for a in sets]
    steps = [choose_step(q, load, sample_rate) for q in tyres_]
    rate = max(r for _, r in steps)
    if dt is None:
        dt = min(d for d, _ in steps)
    stages = stages_of(tyres_, load, dt)
    cases = _cases(cases, time_scale)
    duration = max(c.duration for c in cases)
    a_half = float(p.a_half)
    dx = DEFAULT_DX
    x0 = -X_LEAD
    depths = sorted({c.depth for c in cases})
    road_keys = []
    for a in sets:
        if a.road_key() not in road_keys:
            road_keys.append(a.road_key())
    # members and the longest strip per road
    members = []
    n_max = {}
    for si, a in enumerate(sets):
        ri = road_keys.index(a.road_key())
        for ci, c in enumerate(cases):
            cr = crossing(c, a.period, a_half)
            members.append((si, ci, ri, cr))
            n_max[ri] = max(n_max.get(ri, 1), cr.n_grooves)
    t0 = time.perf_counter()
    longest = {}  # (road, depth) -> the effective road of the road's longest strip
    profiles = {}  # (period, depth, grooves) -> its profile: the cam variants share one
    for ri, key in enumerate(road_keys):
        a = next(s for s in sets if s.road_key() == key)
        for d in depths:
            pk = (a.period, d, n_max[ri])
            if pk not in profiles:
                profiles[pk] = strip_profile(d, n_max[ri], a.period, dx)
            longest[ri, d] = strip_road(d, n_max[ri], a.period, a.cams(p), dx, profile=profiles[pk])
    n_samples = max(e.n for e in longest.values())
    for e in longest.values():  # every grid starts at -X_LEAD (to rounding): one table shape, one x0
        assert abs(e.x0 - x0) < 1e-9 * dx and e.dx == dx
    # every member's own strip (`shorter_strip`, done for all members at once)
    keys = list(longest)
    grid = x0 + dx * np.arange(n_samples)
    longest_tabs = np.zeros((3, len(keys), n_samples))
    for k, key in enumerate(keys):
        e = longest[key]
        longest_tabs[:, k, :e.n] = np.stack([np.asarray(e.w), np.asarray(e.tan_beta), np.asarray(e.dwdx)])
    M = len(members)
    rows = np.asarray([keys.index((ri, cases[ci].depth)) for si, ci, ri, _ in members], dtype=np.int32)
    ends = np.asarray([np.searchsorted(grid, cr.x_cut, side="right") for *_, cr in members], dtype=np.int32)
    tables = np.zeros((3, M, n_samples))
    for m, (r, i) in enumerate(zip(rows, ends)):
        tables[:, m, :i] = longest_tabs[:, r, :i]
    del longest_tabs
    t_env = time.perf_counter() - t0

    # the members: a build of the case with the member's road, start and quarter car, solved with its tyre
    builds = rrt10_builds(cases, float(duration), float(sample_rate), float(dt), stages)
    qcs = [a.corner() for a in sets]
    alike = []
    for m, (si, ci, _, cr) in enumerate(members):
        b, q = builds[ci], qcs[si]
        road = EffectiveRoad(x0=x0, dx=dx, w=tables[0, m], tan_beta=tables[1, m], dwdx=tables[2, m])
        rig = dataclasses.replace(b.rig, load=(q.m_body + q.m_unsprung) * G, x_start=cr.x_start)
        alike.append(dataclasses.replace(b, road=road, rig=rig, extra=q))
    Mp = padded_size(M)  # a multiple of the device count: the pad repeats the last member
    solve, leaves = stacked_solve(alike + [alike[-1]] * (Mp - M))
    params = _stacked([tyres_[si] for si, *_ in members] + [tyres_[members[-1][0]]] * (Mp - M))
    del alike, tables

    def outputs(ls, pp):
        tr = solve(ls, pp)
        return tr.az_axle, tr.Fz_road, tr.ok

    args, _ = shard_batch((leaves, params))
    del leaves
    t1 = time.perf_counter()
    compiled = jax.jit(outputs).lower(*args).compile()
    t2 = time.perf_counter()
    az, fz_road, ok = unshard(jax.block_until_ready(compiled(*args)), M)
    t3 = time.perf_counter()
    ts = np.linspace(0.0, duration, az.shape[1])
    S, C = len(sets), len(cases)
    metrics = {k: np.empty((S, C)) for k in METRICS}
    lift = np.empty((S, C))
    t4 = time.perf_counter()
    for T in sorted({c.duration for c in cases}):  # each case's record up to its own duration (causal)
        ms = [m for m, (_, ci, _, _) in enumerate(members) if cases[ci].duration == T]
        n_T = int(round(T * sample_rate)) + 1
        met = window_metrics(az[ms, :n_T], ts[:n_T], [members[m][3] for m in ms], sample_rate)
        for j, m in enumerate(ms):
            si, ci, _, cr = members[m]
            for k in METRICS:
                metrics[k][si, ci] = met[k][j]
            win = (ts >= cr.t_window[0] - 1e-12) & (ts <= cr.t_window[1] + 1e-12)
            lift[si, ci] = np.count_nonzero(fz_road[m, win] <= 0.0) / sample_rate  # s off the road
    t5 = time.perf_counter()
    return {
        "p": p, "load": load, "dt": dt, "stages": stages, "fastest_rate": rate, "cases": cases, "sets": list(sets),
        "duration": duration, "sample_rate": sample_rate, "t": ts, "az": az.reshape(S, C, -1),
        "fz_road": fz_road.reshape(S, C, -1), "ok": ok.reshape(S, C),
        "crossings": [[members[si * C + ci][3] for ci in range(C)] for si in range(S)],
        "metrics": metrics, "peak": metrics["peak"], "rms": metrics["rms"], "airborne_s": lift,
        "members": M, "road_tables": (Mp, n_samples), "n_envelopes": len(longest),
        "n_road_sets": len(road_keys), "devices": len(jax.devices()),
        "envelope_s": t_env, "compile_s": t2 - t1, "run_s": t3 - t2, "metrics_s": t5 - t4,
    }


# --- the flexible ring ---------------------------------------------------------------------------------

#: belt segments and tread blocks per segment of the flexible ring (`flex_convergence` chose them)
FLEX_SEGMENTS = 100
FLEX_BLOCKS = 5


def flex_van(n_seg: int = FLEX_SEGMENTS, n_blocks: int = FLEX_BLOCKS):
    """The van's flexible ring (`flexring_tyres.flexring_tyre`, as calibrated there)."""
    from ..models.flexring.tyres import flexring_tyre

    return flexring_tyre(TYRE, n_seg, n_blocks)


def flex_rig(pf, qc: QuarterCarParams, speed: float, x_start: float):
    """The flexible ring's quarter car `qc` at `speed` (m/s) from rim position `x_start` (m) on flat road
    (`flexring.scenario.quarter_car_spec`: the rim carries the unsprung mass less the belt) as a `FlexRig`."""
    from ..models.flexring.integrator import FlexRig
    from ..models.flexring.scenario import quarter_car_spec

    spec, load = quarter_car_spec(pf, qc, speed)
    return FlexRig(True, spec.speed, spec.m_rim, spec.m_body, spec.k_susp, spec.c_susp, load, x_start, 0.0)


def cut_block_roads(road, n_grooves: Sequence[int], period: float) -> list:
    """The block road `road` (`flexring.scenario.contact_road` of the longest strip) once per entry of
    `n_grooves`, flat (0) beyond the middle of the land after its last groove, as `shorter_strip` cuts the
    cams' road (the block's footprint, 4 mm, never reaches the land's middle, so each is the block road of
    its own strip)."""
    from ..models.flexring.equations import ContactRoad

    z = np.asarray(road.z)
    x = float(road.x0) + float(road.dx) * np.arange(z.size)
    out = []
    for n in n_grooves:
        row = np.zeros(z.size)
        i = int(np.searchsorted(x, float(groove_centres(n, period)[-1] + period / 2.0), side="right"))
        row[:i] = z[:i]
        out.append(ContactRoad(float(road.x0), float(road.dx), row))
    return out


@functools.lru_cache(maxsize=16)
def flex_build(duration: float, sample_rate: float = DEFAULT_SAMPLE_RATE, n_seg: int = FLEX_SEGMENTS,
               n_blocks: int = FLEX_BLOCKS):
    """The flexible ring's build (`jaxtyre.build`) that a batch of `duration` runs on: the van's ring
    (`flex_van(n_seg, n_blocks)`) at rest on a flat road. The batch takes from it only its solver's statics
    (the output grid, the simulator); every member brings its ring, rig, road and start (`flex_batch`).
    Its flat road serves the members' static solves too: one compilation for all (on any flat grid the
    static shape is the same, bit for bit)."""
    return build(Scenario(model="flexring", tyre=TYRE, road="flat", speed_kmh=0.0, load=CORNER_MASS * G,
                          duration=duration, sample_rate=sample_rate, segments=n_seg, blocks=n_blocks))


def flex_batch(b, rings, rigs, roads, shapes, dt: float):
    """The flexible ring's members as one `FlexBatch` (`models.flexring.batch.build_batch`) of the build `b`
    (`flex_build`) at the common step `dt`: each member's ring, quarter car (`FlexRig`, `flex_rig`), road
    (`ContactRoad`, one grid) and static shape (`static_solve` at rim position 0 on a flat road, moved to
    its start); every parameter leaf stacked, the members padded to a multiple of the device count."""
    from ..models.flexring.batch import build_batch

    return build_batch(b, params=list(rings), rigs=list(rigs), roads=list(roads), shapes=list(shapes), dt=dt,
                       pad=True, shared_params=False)


def simulate_flex_sets(sets: Sequence[Assumptions], cases: Sequence[Case] = CASES, time_scale: float = 1.0,
                       sample_rate: float = DEFAULT_SAMPLE_RATE, n_seg: int = FLEX_SEGMENTS,
                       n_blocks: int = FLEX_BLOCKS, dt: float | None = None, dt_factor: float = 1.0) -> dict:
    """The flexible ring: every (assumption set, case) pair, one batch (`flex_batch`) per seed duration.

    The windows are `crossing`'s with the RRT10 tyre's `a_half` (the flexible ring is calibrated to that
    contact length), so both models are evaluated over the same time. `dt` default: the smallest of the
    sets' stable steps (`static_and_step` on a flat road, `stable_step`) x `dt_factor` (rounded to divide
    the output interval). One build per seed duration (`flex_build`).
    """
    from ..models.flexring.integrator import stable_step
    from ..models.flexring.params import block_pitch
    from ..models.flexring.scenario import contact_road
    from ..models.flexring.static import static_and_step, static_solve

    p, _ = van_tyre()
    a_half = float(p.a_half)
    base = flex_van(n_seg, n_blocks)
    rings = [a.flex_tyre(base) for a in sets]
    cases = _cases(cases, time_scale)
    dx = DEFAULT_DX
    pitch = float(block_pitch(base))
    t0 = time.perf_counter()
    builds = {T: flex_build(float(T), float(sample_rate), n_seg, n_blocks) for T in sorted({c.duration for c in cases})}
    flat = next(iter(builds.values())).road  # the static solves' flat road
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    corners = [a.corner() for a in sets]
    # the static loads (the rim carries the unsprung mass less the belt, the belt's weight is on its own nodes)
    loads = [float(flex_rig(base, q, 0.0, 0.0).load) for q in corners]
    if dt is None:
        steps = {}
        for si, a in enumerate(sets):
            key = (a.k_contact_factor, round(loads[si], 9))
            if key not in steps:
                limit_ = static_and_step(rings[si], flat, loads[si], 0.0, 0.0)[2]
                steps[key] = (stable_step(limit_, sample_rate), limit_)
        limit = min(v[1] for v in steps.values())
        dt_max = min(v[0] for v in steps.values()) * dt_factor
    else:
        limit, dt_max = float("nan"), dt
    t_step = time.perf_counter() - t0
    # members and their static shapes (one static solve per ring, load and speed, at x = 0 on flat road)
    members = []
    shapes = {}
    for si, a in enumerate(sets):
        for ci, c in enumerate(cases):
            cr = crossing(c, a.period, a_half)
            key = (a.k_contact_factor, round(loads[si], 9), c.speed_kmh)
            if key not in shapes:
                shapes[key] = static_solve(rings[si], flat, loads[si], x_r=0.0,
                                           spin=c.speed / float(rings[si].r_belt))[0]
            members.append((si, ci, cr, key))
    t_static = time.perf_counter() - t0 - t_step
    roads = {}  # member -> its block road, the longest strip of its (period, depth) cut after its grooves
    x0 = None
    for period in sorted({a.period for a in sets}):
        for d in sorted({c.depth for c in cases}):
            ms = [m for m, (si, ci, _, _) in enumerate(members) if sets[si].period == period and cases[ci].depth == d]
            grooves = [members[m][2].n_grooves for m in ms]
            longest = contact_road(strip_profile(d, max(grooves), period, dx), pitch)
            x0 = float(longest.x0) if x0 is None else x0
            assert abs(float(longest.x0) - x0) < 1e-9 * dx and float(longest.dx) == dx
            for m, r in zip(ms, cut_block_roads(longest, grooves, period)):
                roads[m] = r
    n_z = max(r.z.size for r in roads.values())
    for m, r in roads.items():  # one grid: every road extended (flat) to the longest
        roads[m] = r._replace(x0=x0, z=np.concatenate([r.z, np.zeros(n_z - r.z.size)]))
    t_road = time.perf_counter() - t0 - t_step - t_static
    S, C = len(sets), len(cases)
    metrics = {k: np.full((S, C), np.nan) for k in METRICS}
    lift = np.full((S, C), np.nan)
    ok_all = np.zeros((S, C), dtype=bool)
    az_out, azb_out, t_out = {}, {}, {}
    build_s, compile_s, run_s, metrics_s = t_build, 0.0, 0.0, 0.0
    dt_used, devices = None, 1
    for T, b in builds.items():
        t1 = time.perf_counter()
        ms = [m for m, (_, ci, _, _) in enumerate(members) if cases[ci].duration == T]
        fb = flex_batch(b, [rings[members[m][0]] for m in ms],
                        [flex_rig(base, corners[members[m][0]], cases[members[m][1]].speed, members[m][2].x_start)
                         for m in ms],
                        [roads[m] for m in ms], [shapes[members[m][3]] for m in ms], float(dt_max))
        dt_used, devices = fb.dt, fb.devices
        t2 = time.perf_counter()
        fb.run.lower(fb.params, fb.rig, fb.road, fb.start.q0, fb.start.qd0).compile()  # fills run's cache
        t3 = time.perf_counter()
        tr = unshard(jax.block_until_ready(fb()), len(ms))
        t4 = time.perf_counter()
        az, fz, az_b, ok = tr.az_axle, tr.Fz_road, tr.az_body, tr.ok
        ts = np.linspace(0.0, T, az.shape[1])
        met = window_metrics(az, ts, [members[m][2] for m in ms], sample_rate)
        for j, m in enumerate(ms):
            si, ci, cr, _ = members[m]
            for k in METRICS:
                metrics[k][si, ci] = met[k][j]
            win = (ts >= cr.t_window[0] - 1e-12) & (ts <= cr.t_window[1] + 1e-12)
            lift[si, ci] = np.count_nonzero(fz[j, win] <= 0.0) / sample_rate
            ok_all[si, ci] = ok[j]
            az_out[si, ci], azb_out[si, ci], t_out[si, ci] = az[j], az_b[j], ts
        build_s += t2 - t1
        compile_s += t3 - t2
        run_s += t4 - t3
        metrics_s += time.perf_counter() - t4
    return {
        "params": base, "n_seg": n_seg, "n_blocks": n_blocks, "dt": dt_used, "dt_limit": limit,
        "block_pitch_m": pitch, "cases": cases, "sets": list(sets), "sample_rate": sample_rate,
        "metrics": metrics, "peak": metrics["peak"], "rms": metrics["rms"], "airborne_s": lift, "ok": ok_all,
        "az": az_out, "az_body": azb_out, "t": t_out, "crossings": [[members[si * C + ci][2] for ci in range(C)] for si in range(S)],
        "members": len(members), "static_solves": len(shapes), "devices": devices,
        "step_s": t_step, "static_s": t_static, "road_s": t_road, "build_s": build_s, "compile_s": compile_s,
        "run_s": run_s, "metrics_s": metrics_s,
    }


# --------------------------------------------------------------------------
# The experiment
# --------------------------------------------------------------------------

UNCERTAINTY_METRICS = ("peak", "rms", "rms_steady")


def nominal_value(name: str, p) -> float:
    """The nominal value of an assumed quantity (the belt frequency from the tyre's own split)."""
    if name == "belt_vertical_hz":
        return belt_vertical_frequency(p)
    return float(getattr(NOMINAL, name))


def uncertainty_table(res: dict, p) -> tuple[list[str], list[list]]:
    """Per assumption that `res` ran (its `set_labels`): its range, and per metric of `UNCERTAINTY_METRICS` the
    median (over the cases) relative change at each end and the largest one; `influence` is the largest of
    the medians' magnitudes (the ranking)."""
    labels = res["set_labels"]
    header = ["assumption", "unit", "nominal", "low", "high"]
    for k in UNCERTAINTY_METRICS:
        header += [f"{k}_median_rel_change_low", f"{k}_median_rel_change_high", f"{k}_max_abs_rel_change"]
    header.append("influence")
    rows = []
    for name, (lo, hi, unit, _) in variations().items():
        idx = [labels.index((name, end)) if (name, end) in labels else 0 for end in ("low", "high")]
        if idx == [0, 0]:
            continue  # not run by this model
        nominal = nominal_value(name, p)
        row = [name, unit, nominal, nominal if lo is None else lo, nominal if hi is None else hi]
        medians = []
        for k in UNCERTAINTY_METRICS:
            base = res["metrics"][k][0]
            rel = [res["metrics"][k][i] / base - 1.0 for i in idx]
            med = [float(np.median(r)) for r in rel]
            medians += med
            row += [*med, float(max(np.abs(rel[0]).max(), np.abs(rel[1]).max()))]
        row.append(float(max(abs(m) for m in medians)))
        rows.append(row)
    return header, rows


def entry_transient(q: QuarterCarParams, k_tyre: float = K_TYRE) -> dict:
    """The 2-DOF quarter car's modes (body on k_s, c_s over the unsprung mass on the tyre's stiffness):
    frequencies (Hz), damping ratios, decay rates (1/s), and what is left of the wheel hop after T_ENTRY."""
    M = np.diag([q.m_body, q.m_unsprung])
    K = np.array([[q.k_susp, -q.k_susp], [-q.k_susp, q.k_susp + k_tyre]])
    Cm = np.array([[q.c_susp, -q.c_susp], [-q.c_susp, q.c_susp + VAN.c_total]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M, K), -np.linalg.solve(M, Cm)]])
    lam = np.linalg.eigvals(A)
    lam = sorted(lam[lam.imag > 0], key=abs)
    body, hop = lam
    return {"body_hz": abs(body) / (2 * math.pi), "body_zeta": -body.real / abs(body), "body_decay_per_s": -body.real,
            "wheel_hop_hz": abs(hop) / (2 * math.pi), "wheel_hop_zeta": -hop.real / abs(hop),
            "wheel_hop_decay_per_s": -hop.real, "t_entry_s": T_ENTRY,
            "wheel_hop_left_after_t_entry": math.exp(hop.real * T_ENTRY)}


def _assumptions_record(p, dt, rate, flex: dict | None) -> dict:
    q = NOMINAL_CORNER
    cam = NOMINAL.cams(p)
    var = variations()
    rec = {
        "corner_mass_kg": {"value": CORNER_MASS, "reason": "front axle load 1145 kg (seed 002 Table 2) / 2; "
                           "the table's vehicle mass 1910 kg is less than its axle loads' sum 2055 kg: the axle "
                           "loads (the measured state, presumably with driver and instruments) are used"},
        "wheel_load_N": {"value": CORNER_MASS * G, "reason": "corner mass x g, g = 9.81"},
    }
    for name, (v, unit, why) in CORNER_CHOICES.items():
        rec[name] = {"value": v, "unit": unit, "range": list(CORNER_RANGES[name]), "reason": why}
    rec["m_body_kg"] = {"value": q.m_body, "reason": "corner mass - m_unsprung"}
    rec["k_susp_N_per_m"] = {"value": q.k_susp, "range": list(var["k_susp"][:2]),
                             "reason": "wheel rate: ride rate (2 pi f)^2 m_body in series with the tyre's 190 N/mm"}
    rec["c_susp_Ns_per_m"] = {"value": q.c_susp, "range": list(var["c_susp"][:2]),
                              "reason": "2 zeta sqrt(k_susp m_body)"}
    rec["derived_check"] = {"ride_frequency_hz": ride_frequency(q), "damping_ratio": damping_ratio(q),
                            "wheel_hop_hz": wheel_hop_frequency(q),
                            "rim_body_kg": float(QuarterCar.rim_mass(p, q))}
    rec["entry_transient"] = entry_transient(q)
    rec["groove"] = {"shape": "circular segment of the milling drum, R = (w^2/4 + d^2) / (2 d)",
                     "width_m": GROOVE_WIDTH, "depths_mm": list(DEPTHS_MM),
                     "drum_radius_m": {f"{d:g}": groove_radius(d * 1e-3, GROOVE_WIDTH) for d in DEPTHS_MM}}
    rec["period_m"] = {"value": DEFAULT_PERIOD, "range": list(var["period"][:2]), "reason": var["period"][3]}
    for k, name in (("a_e", "ellips_length"), ("b_e", "ellips_height"), ("c_e", "ellips_order"), ("l_s", "ellips_shift")):
        rec[f"cam_{k}"] = {"value": cam[k], "ratio": float(getattr(NOMINAL, name)),
                           "ratio_range": list(var[name][:2]), "reason": var[name][3]
                           + "; nominal: TNO MF-Swift 205/60 R15 ratios (tyres.ellipse_cams), the only measured set"}
    rec["k_contact"] = {"rrt10_N_per_m": float(p.k_contact), "factor_range": list(var["k_contact_factor"][:2]),
                        "reason": var["k_contact_factor"][3]}
    rec["tyre"] = {"name": TYRE, "model": "rrt10", "derivation": "jaxtyre.models.rigid_ring.tyres._van", "static_wheel_load_N":
                   REFERENCE_LOADS[TYRE], "static_vertical_stiffness_N_per_m": _vertical_total(p), "params": p.to_dict()}
    rec["belt_vertical_hz"] = {"value": belt_vertical_frequency(p), "range": list(var["belt_vertical_hz"][:2]),
                               "reason": var["belt_vertical_hz"][3]}
    if flex is not None:
        pf = flex["params"]
        rec["flexring"] = {"segments": flex["n_seg"], "blocks_per_segment": flex["n_blocks"],
                           "block_pitch_m": flex["block_pitch_m"], "belt_mass_kg": float(pf.belt_mass),
                           "rim_mass_kg": NOMINAL.m_unsprung - float(pf.belt_mass),
                           "k_block_N_per_m": float(pf.k_block), "dt_s": flex["dt"],
                           "stability_limit_s": flex["dt_limit"],
                           "params": {k: (float(v) if not isinstance(v, int) else v) for k, v in vars(pf).items()},
                           "derivation": "jaxtyre.models.flexring.tyres.flexring_tyre (as calibrated there)"}
    rec["road_elsewhere"] = "flat and smooth (no roughness between or around the grooves)"
    rec["suspension"] = "linear spring and damper (no bump stop, no rebound/compression asymmetry, no friction)"
    rec["integration"] = {"rrt10": {"solver": "RKC2, fixed step (scenario.cheapest_step)", "dt_s": dt,
                                    "fastest_mode_per_s": rate, "lambda_dt": rate * dt}}
    if flex is not None:
        from ..models.flexring.integrator import SCHEME_KINDS, SCHEMES

        rec["integration"]["flexring"] = {"solver": SCHEME_KINDS[SCHEMES[0]] + " (flexring.integrator)",
                                          "dt_s": flex["dt"], "stability_limit_s": flex["dt_limit"]}
    return rec


def compute(cases: Sequence[Case] = CASES, uncertainty: bool = True, time_scale: float = 1.0,
            flexring: bool = True, flex_variations: Sequence[str] = FLEX_VARIATIONS,
            n_seg: int = FLEX_SEGMENTS) -> dict:
    """Both models over `cases`: `{"rrt10": simulate_sets(...), "flexring": simulate_flex_sets(...) or None}`,
    each with its `set_labels` [(name, end), ...] (the nominal first)."""
    vs = variant_sets(flex_variations) if uncertainty else variant_sets(flex_variations)[:1]
    rr = simulate_sets([v.assumptions for v in vs], cases, time_scale=time_scale)
    rr["set_labels"] = [(v.name, v.end) for v in vs]
    fx = None
    if flexring:
        fv = [v for v in vs if v.flexring]
        fx = simulate_flex_sets([v.assumptions for v in fv], cases, time_scale=time_scale, n_seg=n_seg)
        fx["set_labels"] = [(v.name, v.end) for v in fv]
    return {"rrt10": rr, "flexring": fx}


#: cases and discretisations of the flexible ring's convergence check (`flex_convergence`)
CONVERGENCE_CASES = (Case(0.010, 67.06, 1.5), Case(0.015, 19.93, 3.0), Case(0.006, 80.4, 1.2), Case(0.013, 47.06, 2.0))
CONVERGENCE_RUNS = ((60, 5, 1.0), (100, 5, 1.0), (150, 5, 1.0), (100, 5, 0.5), (100, 10, 1.0))


def flex_convergence(cases: Sequence[Case] = CONVERGENCE_CASES, runs=CONVERGENCE_RUNS,
                     time_scale: float = 0.5) -> dict:
    """The flexible ring's metrics on `cases` (durations x `time_scale`) for each (segments, blocks, dt factor)
    of `runs`, and each run's largest relative difference from the finest one (the most segments, then the
    shortest step)."""
    out = []
    for n_seg, n_blocks, f in runs:
        t0 = time.perf_counter()
        r = simulate_flex_sets([NOMINAL], cases, time_scale=time_scale, n_seg=n_seg, n_blocks=n_blocks, dt_factor=f)
        out.append({"segments": n_seg, "blocks": n_blocks, "dt_factor": f, "dt_s": r["dt"],
                    "metrics": {k: [float(v) for v in r["metrics"][k][0]] for k in METRICS},
                    "run_s": r["run_s"], "wall_s": time.perf_counter() - t0})
    ref_seg = max(out, key=lambda o: (o["segments"], -o["dt_s"], o["blocks"]))
    ref_dt = min((o for o in out if o["segments"] == FLEX_SEGMENTS), key=lambda o: o["dt_s"])
    for o in out:
        for label, ref in (("vs_most_segments", ref_seg), ("vs_shortest_step", ref_dt)):
            o[label] = {k: float(np.max(np.abs(np.asarray(o["metrics"][k]) / np.asarray(ref["metrics"][k]) - 1.0)))
                        for k in METRICS}
    return {"cases": [{"depth_mm": c.depth * 1e3, "speed_kmh": c.speed_kmh, "duration_s": c.duration * time_scale}
                      for c in cases], "time_scale": time_scale, "runs": out,
            "reference_segments": {k: ref_seg[k] for k in ("segments", "blocks", "dt_factor")},
            "reference_step": {k: ref_dt[k] for k in ("segments", "blocks", "dt_factor")}}


def _band(res: dict, metric: str, keep=lambda name: True):
    idx = [i for i, (n, _) in enumerate(res["set_labels"]) if keep(n)]
    v = res["metrics"][metric][idx]
    return v.min(axis=0), v.max(axis=0)


def _plots(out_dir: str, res: dict, uncertainty: bool) -> None:
    from ..plots import rumble_figure, rumble_traces_figure, save

    rr, fx = res["rrt10"], res["flexring"]
    cs = rr["cases"]
    depths = np.array([c.depth * 1e3 for c in cs])
    speeds = np.array([c.speed_kmh for c in cs])
    for fname, (kp, kr), what in (("rumble_strips.png", ("peak", "rms"), "unfiltered"),
                                  ("rumble_strips_steady.png", ("peak_steady", "rms_steady"),
                                   "band-limited 0.5-200 Hz, steady part of the crossing")):
        bands = []
        if uncertainty:
            bands = [("RRT10: all assumptions", *_band(rr, kp), *_band(rr, kr)),
                     ("RRT10: quarter car, period, contact", *_band(rr, kp, lambda n: n in FLEX_VARIATIONS + ("nominal", "k_susp", "c_susp")),
                      *_band(rr, kr, lambda n: n in FLEX_VARIATIONS + ("nominal", "k_susp", "c_susp")))]
        fig = rumble_figure(depths, speeds, rr["metrics"][kp][0], rr["metrics"][kr][0], bands,
                            f"van_225_70r15c front corner on milled rumble strips, blind prediction ({what}); "
                            "red: RRT10, green: flexible ring; bands: one-at-a-time assumption ranges")
        if fx is not None:
            axes = np.array(fig.axes).reshape(2, -1)
            ds = sorted(set(depths))
            for j, d in enumerate(ds):
                k = np.flatnonzero(depths == d)
                k = k[np.argsort(speeds[k])]
                for r, key in enumerate((kp, kr)):
                    a = axes[r, j]
                    if uncertainty and len(fx["set_labels"]) > 1:
                        lo, hi = _band(fx, key)
                        a.fill_between(speeds[k], lo[k], hi[k], color="C2", alpha=0.15, lw=0,
                                       label="flexible ring: its assumptions" if (j == 0 and r == 0) else None)
                    a.plot(speeds[k], fx["metrics"][key][0][k], "s--", color="C2", ms=3.5,
                           label="flexible ring (nominal)" if (j == 0 and r == 0) else None)
            axes[0, 0].legend(fontsize=7, loc="upper left")
        save(fig, os.path.join(out_dir, fname))
    # example traces: slowest and fastest case of the deepest and the shallowest depth, and the resonant one
    picks = []
    for d in (min(depths), max(depths)):
        ks = [k for k in range(len(cs)) if depths[k] == d]
        picks += [min(ks, key=lambda k: speeds[k]), max(ks, key=lambda k: speeds[k])]
    picks.append(int(np.argmax(rr["metrics"]["rms"][0])))
    picks = list(dict.fromkeys(picks))
    cross = rr["crossings"][0]
    fig = rumble_traces_figure(rr["t"], {f"{depths[k]:g} mm, {speeds[k]:g} km/h": (rr["az"][0, k], cross[k].t_window)
                                         for k in picks},
                               "front axle vertical acceleration (gravity removed), nominal; blue: RRT10, "
                               "green: flexible ring")
    if fx is not None:
        for a, k in zip(fig.axes, picks):
            a.plot(fx["t"][0, k], fx["az"][0, k], lw=0.5, color="C2", alpha=0.8)
    save(fig, os.path.join(out_dir, "rumble_traces.png"))


def _check_options(convergence=None) -> dict:
    if convergence is None:
        return {}
    if convergence not in (0, 1):
        raise ValueError(f"--convergence = {convergence}: 0 or 1")
    return {"convergence": bool(convergence)}


#: the command line's options for this experiment (name -> (type, help))
OPTIONS: dict = {"convergence": (int, "rumble-strips: 1 = also run the flexible ring's segment / step convergence "
                                      "check (writes convergence.json; about 2 minutes more)")}

MODEL_KEYS = (("rrt10", ""), ("flexring", "_flexring"))


def run(out_dir: str, cases: Sequence[Case] = CASES, uncertainty: bool = True, time_scale: float = 1.0,
        flexring: bool = True, convergence: bool = False, segments: int = FLEX_SEGMENTS) -> dict:
    """Compute (`compute`), then write the files (`write_results`); returns the summary."""
    t0 = time.perf_counter()
    res = compute(cases, uncertainty, time_scale, flexring, n_seg=segments)
    return write_results(out_dir, res, uncertainty, time_scale, convergence, t0)


def write_results(out_dir: str, res: dict, uncertainty: bool, time_scale: float = 1.0, convergence: bool = False,
                  t0: float | None = None) -> dict:
    """Write predictions.csv, uncertainty.csv, uncertainty_cases.csv, rumble_strips.png, rumble_strips_steady.png,
    rumble_traces.png, summary.json (and, with `convergence`, convergence.json) of `compute`'s `res`."""
    from ..io.results import write_json, write_table

    t0 = time.perf_counter() if t0 is None else t0
    rr, fx = res["rrt10"], res["flexring"]
    models = [(m, suffix) for m, suffix in MODEL_KEYS if res[m] is not None]
    cs = rr["cases"]
    cross = rr["crossings"][0]
    header = ["depth_mm", "speed_kmh"]
    for kind in ("", "_filtered", "_steady"):
        for m, suffix in models:
            header += [f"accel_peak{kind}{suffix}_ms2", f"accel_rms{kind}{suffix}_ms2"]
    header += ["duration_s", "n_grooves", "window_start_s", "window_end_s", "steady_start_s", "steady_end_s",
               "groove_rate_hz"] + [f"airborne{suffix}_s" for _, suffix in models]
    if uncertainty:
        for m, suffix in models:
            header += [f"accel_peak{suffix}_unc_low_ms2", f"accel_peak{suffix}_unc_high_ms2",
                       f"accel_rms{suffix}_unc_low_ms2", f"accel_rms{suffix}_unc_high_ms2"]
    rows = []
    for k, c in enumerate(cs):
        cr = cross[k]
        row = [round(c.depth * 1e3, 6), c.speed_kmh]
        for kind in ("", "_filtered", "_steady"):
            for m, _ in models:
                row += [float(res[m]["metrics"]["peak" + kind][0, k]), float(res[m]["metrics"]["rms" + kind][0, k])]
        row += [c.duration, cr.n_grooves, cr.t_window[0], cr.t_window[1], cr.t_steady[0], cr.t_steady[1],
                c.speed / DEFAULT_PERIOD] + [float(res[m]["airborne_s"][0, k]) for m, _ in models]
        if uncertainty:
            for m, _ in models:
                lp, hp = _band(res[m], "peak")
                lr, hr = _band(res[m], "rms")
                row += [float(lp[k]), float(hp[k]), float(lr[k]), float(hr[k])]
        rows.append(row)
    write_table(os.path.join(out_dir, "predictions.csv"), header, rows)

    unc = None
    if uncertainty:
        unc = {}
        table_rows, uh = [], None
        for m, _ in models:
            uh, ur = uncertainty_table(res[m], rr["p"])
            table_rows += [[m] + r for r in ur]
            unc[m] = {r[0]: dict(zip(uh[1:], r[1:])) for r in ur}
        write_table(os.path.join(out_dir, "uncertainty.csv"), ["model"] + uh, table_rows)
        ch = ["model", "assumption", "end", "value", "depth_mm", "speed_kmh"] + [f"accel_{k}_ms2" for k in METRICS] \
            + ["airborne_s"]
        case_rows = []
        for m, _ in models:
            for si, (n, e) in enumerate(res[m]["set_labels"]):
                val = "" if n == "nominal" else float(getattr(res[m]["sets"][si], n))
                for k, c in enumerate(cs):
                    case_rows.append([m, n, e, val, round(c.depth * 1e3, 6), c.speed_kmh]
                                     + [float(res[m]["metrics"][q][si, k]) for q in METRICS]
                                     + [float(res[m]["airborne_s"][si, k])])
        write_table(os.path.join(out_dir, "uncertainty_cases.csv"), ch, case_rows)
    _plots(out_dir, res, uncertainty)
    conv = None
    if convergence:
        conv = flex_convergence()
        write_json(os.path.join(out_dir, "convergence.json"), conv)
    timing = {"rrt10": {k: rr[k] for k in ("envelope_s", "compile_s", "run_s", "metrics_s")}}
    if fx is not None:
        timing["flexring"] = {k: fx[k] for k in ("step_s", "static_s", "road_s", "build_s", "compile_s", "run_s",
                                                 "metrics_s")}
    summary = {
        "experiment": "rumble-strips",
        "blind": ("predicted from physics and the stated vehicle/tyre data only (tyres.md section 3, scenarios.md); "
                  "seed 002's measured and FTire accelerations are withheld and nothing was fitted or tuned to any "
                  "acceleration value"),
        "models": [m for m, _ in models],
        "assumptions": _assumptions_record(rr["p"], rr["dt"], rr["fastest_rate"], fx),
        "variations": {n: {"low": v[0], "high": v[1], "unit": v[2], "reason": v[3],
                           "flexring": n in FLEX_VARIATIONS} for n, v in variations().items()},
        "crossing": {"first_contact_s": T_CONTACT, "settling_s": T_SETTLE, "entry_s": T_ENTRY,
                     "rule": "N grooves: the most for which first contact + ((N-1) p + w + 2 a) / V + settling fits "
                             "in the seed's duration (a: the tyre's pressure-area half contact length); window from "
                             "the patch's first contact to its rear edge leaving the last groove plus settling; "
                             "the same for both models",
                     "peak": "max |az_axle| over the window (2 kHz samples, unfiltered, gravity removed)",
                     "rms": "sqrt(mean az_axle^2) over the window",
                     "filtered": f"the same over the window of the record band-passed {BAND_HZ[0]:g}-{BAND_HZ[1]:g} Hz "
                                 "(2nd-order Butterworth high-pass and low-pass, forward and backward: zero phase, "
                                 "-6 dB at the edges), the record of the case's own duration",
                     "steady": "the band-passed record over [first contact + entry_s, the patch leaving the last "
                               "groove]: without the entry transient and the exit"},
        "durations_s": {"10-30 km/h": 3.0, "30-50 km/h": 2.0, "50-70 km/h": 1.5, ">70 km/h": 1.2,
                        "time_scale": time_scale},
        "batching": {"rrt10": {"method": "one vmapped solve over (assumption set x case) of RigidRingModel."
                                         "build_alike's shared solver (model.stacked_solve) on rigs.QuarterCar; road, "
                                         "start, quarter car and tyre per member; common duration, each case over its "
                                         "own window",
                               "members": rr["members"], "assumption_sets": len(rr["sets"]),
                               "envelopes": rr["n_envelopes"], "road_tables": list(rr["road_tables"]),
                               "devices": rr["devices"], "all_ok": bool(rr["ok"].all())}},
        "timing_s": timing,
        "predictions": [dict(zip(header, r)) for r in rows],
        "uncertainty": unc,
        "bands": ("predictions.csv *_unc_low/high: min/max over the nominal and every variant that model ran"
                  if uncertainty else None),
    }
    if fx is not None:
        summary["batching"]["flexring"] = {
            "method": "one models.flexring.batch.build_batch per seed duration over (assumption set x case); "
                      "ring, block road, static shape and FlexRig per member",
            "members": fx["members"], "assumption_sets": len(fx["sets"]), "static_solves": fx["static_solves"],
            "devices": fx["devices"], "all_ok": bool(fx["ok"].all())}
    if conv is not None:
        summary["convergence"] = conv
    summary["wall_s"] = time.perf_counter() - t0
    write_json(os.path.join(out_dir, "summary.json"), summary)
    return summary


run.check_options = _check_options
run.shards_population = True  # the CLI splits the CPU into one JAX device per core for it
