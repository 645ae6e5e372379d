r"""Ride study: a van on milled shoulder rumble strips, predicted blind (seed 002).

Seed 002 drove a JMC Ford Transit minibus over milled shoulder rumble strips and measured
the front axle's vertical vibration acceleration at 35 combinations of groove depth and
speed (and simulated the same with FTire in ADAMS). Those values are withheld from this
project: this experiment predicts them **blind**, from physics and the stated vehicle and
tyre data only (`shared/reference/tyres.md` section 3, `scenarios.md` "Shoulder rumble
strips"). Nothing here is fitted to, or tuned against, any acceleration value.

## The model

- **Tyre**: `van_225_70r15c` (RRT10), derived in `jaxtyre.tyres._van` from seed 002's
  Table 1 (vertical stiffness 190 N/mm, damping 0.05 N s/mm, mass 9.37 kg, radius 0.348 m,
  rolling circumference) with Frey's dimensionless ratios for what the table lacks, at the
  static wheel load of the front corner, 1145 kg g / 2 = 5616 N. Cams from the TNO
  MF-Swift ratios (`tyres.ellipse_cams`).
- **Quarter car**: the front corner ([`van_front_corner`][]): corner mass from the front
  axle load, unsprung mass from a McPherson corner build-up, suspension wheel rate from a
  ride frequency and damper from a damping ratio typical of a light commercial van; every
  choice with its reason in [`CORNER_CHOICES`][]. Linear spring and damper (a real damper is
  stiffer in rebound than in compression: the linear damper stands for their mean).
- **Road**: milled circular-segment grooves (`road.groove_height`: the arc of the milling
  drum of radius $R = (w^2/4 + d^2)/(2d)$), width $w$ = 160 mm along the travel, depths
  6, 8, 10, 13, 15 mm, centre-to-centre period 305 mm (FHWA's 12 in; the seed gives none),
  on an otherwise flat, smooth road.

## One case: the crossing and its window

The wheel starts settled in static equilibrium on the flat lead-in. The contact point
(the wheel centre's x) meets the strip when the front cam ($l_s/2$ ahead of it) reaches the
leading edge of the first groove, at $t_c$ = `T_CONTACT` = 0.05 s for every case. Each
case has its own number of grooves $N$, the most for which the crossing, from that first
contact until the rear cam leaves the last groove plus a settling time
$t_\mathrm{settle}$ = `T_SETTLE` = 0.1 s (one period of the ~10 Hz wheel-hop mode, several
of its decay times), fits in the seed's simulated duration $T$ of that speed (3 s at 10-30
km/h, 2 s at 30-50, 1.5 s at 50-70, 1.2 s above 70):

$$ N = \max\left(1,\ \left\lfloor \frac{V (T - t_c - t_\mathrm{settle}) - w - l_s}{p} \right\rfloor + 1\right), $$

so the crossing fills all but 0.15 s of the duration (51 to 85 grooves: a steady response
is reached; the strips are long). The window is $[t_c,\ t_c + ((N-1)p + w + l_s)/V + t_\mathrm{settle}]$
(clipped to $T$). Over it: **peak** = max $|\ddot z_\mathrm{axle}|$ and **rms** =
$\sqrt{\mathrm{mean}\ \ddot z_\mathrm{axle}^2}$ of the front axle's (the rim's) vertical
acceleration, kinematic (gravity removed), sampled at 2 kHz, unfiltered.

## Batching: every case and every assumption set in ONE vmapped call

The rig is the ordinary `rigs.QuarterCar` and the simulator the ordinary
`simulate.make_simulator` ([`batch_simulator`][]): its `run(p, qc, road, rig_data)` takes
the rig (speed, start position), the quarter car, the tyre and the road as traced leaves,
so one compilation is vmapped over every member. The road of each member is the
library's: `road.rumble` ([`strip_profile`][], first leading edge at x = 0) through
`road.envelope` ([`strip_road`][]), an `EffectiveRoad`. To build 55 envelopes rather than
372 (one per set, depth and groove count), each (assumption set, depth) gets the envelope
of its longest strip, and a member with $N$ grooves takes that table cut off after the
middle of the land after its $N$-th groove ([`shorter_strip`][]): it equals the envelope
of $N$ grooves, because the cam over one groove rests on that groove's own edges and the
next groove's influence starts more than $p - w - l_s$ = 89 mm later (a test checks it
against the direct envelope). The members' tables are stacked, zero-padded to one grid
(630 x 52311 samples each of $w$, $\tan\beta$, $\mathrm{d}w/\mathrm{d}x$). Every member
integrates the common duration 3 s on the same time grid; the result of case $k$ up to its
own $T_k$ is, by causality, that of a run of duration $T_k$ (only its window is
evaluated). The nominal set and the 17 one-at-a-time variations (below) are 18 x 35 = 630
members of one call (the tyre parameters are per member too: one variation changes the
tyre).

## Uncertainty

Each assumed quantity ([`VARIATIONS`][]) is set to the low and to the high end of its
plausible range, the others nominal, and all 35 cases are rerun (in the same batch):
unsprung mass, suspension spring, suspension damper, groove period, the four cam ratios,
and (one-sided) the split of the tyre's 190 N/mm between sidewall and residual springs,
which `tyres._van` borrows from Frey and which puts the unloaded belt vertical mode at
28 Hz, where MF-Swift's measured car tyre has 77 Hz. The bands on the plot are the
min/max over the variants and the nominal (with and without the tyre split); the table
gives per assumption the median (over the 35 cases) relative change of peak and of rms
at each end, and the largest one.

The flexible ring model does not exist yet: `accel_peak_flexring_ms2` is omitted.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import time
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ..models.rigid_ring import RRT10, G
from ..params import QuarterCarParams
from ..rigs import QuarterCar
from ..road import DEFAULT_DX, EffectiveRoad, Profile, envelope, groove_radius, rumble
from ..scenario import QUIET_MARGIN, STABLE_LAMBDA_DT, fastest_rate
from ..simulate import DEFAULT_DT, DEFAULT_SAMPLE_RATE, Solver, make_simulator
from ..tyres import FREY, REFERENCE_LOADS, TNO, VAN, contact_penalty, series, solve_vertical_split, tyre, vertical_modes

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
        return self.speed_kmh / 3.6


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
    k_ride = qc.k_susp * k_tyre / (qc.k_susp + k_tyre)
    return math.sqrt(k_ride / qc.m_body) / (2.0 * math.pi)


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
    return QuarterCarParams(m_body=m_body, k_susp=k, c_susp=2.0 * zeta * math.sqrt(k * m_body),
                            m_unsprung=m_unsprung)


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
    height R0, c_e = order, l_s = shift a).
    """

    m_unsprung: float = NOMINAL_CORNER.m_unsprung  # kg
    k_susp: float = NOMINAL_CORNER.k_susp  # N/m
    c_susp: float = NOMINAL_CORNER.c_susp  # N s/m
    period: float = DEFAULT_PERIOD  # m
    ellips_length: float = TNO.ELLIPS_LENGTH
    ellips_height: float = TNO.ELLIPS_HEIGHT
    ellips_order: float = TNO.ELLIPS_ORDER
    ellips_shift: float = TNO.ELLIPS_SHIFT
    belt_vertical_hz: float | None = None  # Hz; None: the tyre's own split (Frey's ratio k_z : k_vr)

    def corner(self) -> QuarterCarParams:
        return QuarterCarParams(m_body=CORNER_MASS - self.m_unsprung, k_susp=self.k_susp, c_susp=self.c_susp,
                                m_unsprung=self.m_unsprung)

    def cams(self, p) -> dict:
        """Cam shape for tyre `p` (as `tyres.ellipse_cams`, with these ratios)."""
        return {"a_e": self.ellips_length * float(p.r_free), "b_e": self.ellips_height * float(p.r_free),
                "c_e": self.ellips_order, "l_s": self.ellips_shift * float(p.a_half)}

    def tyre(self, p):
        """The tyre with this split of its vertical stiffness (`retune_vertical_split`), or `p` itself."""
        return p if self.belt_vertical_hz is None else retune_vertical_split(p, self.belt_vertical_hz)

    def road_key(self) -> tuple:
        return (self.period, self.ellips_length, self.ellips_height, self.ellips_order, self.ellips_shift)


def belt_vertical_frequency(p) -> float:
    """Lowest vertical mode (Hz) of the ring + tread on the clamped rim, off the road (`tyres.vertical_modes`)."""
    return float(vertical_modes(float(p.k_z), float(p.k_vr), float(p.m_ring), float(p.m_tread))[0][0])


def retune_vertical_split(p, belt_vertical_hz: float):
    r"""The tyre `p` with its 190 N/mm split between sidewall $k_z$ and residual $k_{vr}$ (and contact
    penalty) so that the unloaded belt vertical mode is `belt_vertical_hz` (`tyres.solve_vertical_split`).

    The damping follows the van's own rule (`tyres._van`): Frey's time constants $\tau_z, \tau_{vr}$
    scaled by one factor $s$ so that the pair in series has the given 0.05 N s/mm at low frequency,
    $c = k^2 s (\tau_z/k_z + \tau_{vr}/k_{vr})$ with $k$ = series($k_z, k_{vr}$); the contact penalty is
    re-derived from the new $k_{vr}$ (`tyres.contact_penalty`). Everything else is unchanged.
    """
    m_ring, m_tread = float(p.m_ring), float(p.m_tread)
    k_z, k_vr = solve_vertical_split(VAN.k_total, belt_vertical_hz, m_ring, m_tread)
    s = VAN.c_total / (series(k_z, k_vr) ** 2 * (FREY.tau_z / k_z + FREY.tau_vr / k_vr))
    return p.replace(k_z=k_z, k_vr=k_vr, c_z=s * FREY.tau_z * k_z, c_vr=s * FREY.tau_vr * k_vr,
                     **contact_penalty(k_vr, m_tread))


NOMINAL = Assumptions()
_m_s = NOMINAL_CORNER.m_body

#: name -> (low, high, unit, reason). One at a time: the others stay nominal.
VARIATIONS = {
    "m_unsprung": (*CORNER_RANGES["m_unsprung"], "kg",
                   "front unsprung mass per corner of a McPherson 1.9-3.3 t van, wheel and tyre included; "
                   "k_susp and c_susp kept"),
    "k_susp": (wheel_rate_for(1.2, _m_s), wheel_rate_for(1.5, _m_s), "N/m",
               "the wheel rates of ride frequencies 1.2 and 1.5 Hz (nominal masses); c_susp kept"),
    "c_susp": (2 * 0.25 * math.sqrt(NOMINAL_CORNER.k_susp * _m_s), 2 * 0.35 * math.sqrt(NOMINAL_CORNER.k_susp * _m_s),
               "N s/m", "damping ratios 0.25 and 0.35 on the nominal spring and sprung mass"),
    "period": (0.275, 0.335, "m",
               "groove period (not in the seed): FHWA 12 in (305 mm) +-10 %, i.e. 275-335 mm, "
               "milled land of 115-175 mm between 160 mm grooves"),
    "ellips_length": (1.0, 1.6, "-",
                      "a_e / R0: the MF-Swift generic default 1.0 up to the measured TNO 205/60 R15 value 1.46 + 10 %"),
    "ellips_height": (0.86, 1.05, "-",
                      "b_e / R0: the TNO value 0.955 +-10 %, containing the generic default 1.0"),
    "ellips_order": (1.37, 1.8, "-",
                     "c_e: the TNO value 1.526 - 10 % up to the MF-Swift generic default 1.8"),
    "ellips_shift": (0.75, 0.92, "-",
                     "l_s / a: the TNO value 0.833 +-10 %, containing the generic default 0.8"),
    "belt_vertical_hz": (None, TNO.FREQ_LONG, "Hz", (
        "how the tyre's 190 N/mm is split between sidewall (k_z, rim-ring) and residual (k_vr, ring-tread) "
        "springs, read as the unloaded belt vertical mode: nominal Frey's ratio (tyres._van), 28.4 Hz; other "
        "end MF-Swift's measured TNO 205/60 R15 FREQ_LONG 76.6 Hz (stiff sidewall, soft residual). One-sided: "
        "the nominal is the low end")),
}


def variant_sets() -> list[tuple[str, str, Assumptions]]:
    """`[(name, "nominal" | "low" | "high", Assumptions), ...]`: the nominal first, then each variation."""
    out = [("nominal", "nominal", NOMINAL)]
    for name, (lo, hi, *_rest) in VARIATIONS.items():
        for end, v in (("low", lo), ("high", hi)):
            if v is not None:  # None: this end is the nominal (one-sided range)
                out.append((name, end, dataclasses.replace(NOMINAL, **{name: v})))
    return out


# --------------------------------------------------------------------------
# Road geometry and crossing windows
# --------------------------------------------------------------------------

T_CONTACT = 0.05  # s, time of the first cam contact with the first groove, every case
T_SETTLE = 0.10  # s, settling after the rear cam leaves the last groove
X_LEAD = 0.10  # m, grid before the first groove's leading edge (x = 0)


def groove_count(case: Case, period: float, l_s: float, t_contact: float = T_CONTACT,
                 t_settle: float = T_SETTLE, width: float = GROOVE_WIDTH) -> int:
    """Grooves N such that first contact + crossing + settling fits in the case's duration (module doc)."""
    travel = case.speed * (case.duration - t_contact - t_settle) - width - l_s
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
    case: 55 instead of 372.
    """
    tabs = np.stack([np.asarray(eff.w), np.asarray(eff.tan_beta), np.asarray(eff.dwdx)])
    out = np.zeros((3, eff.n if n_samples is None else n_samples))
    i = _strip_end(eff, n_grooves, period)
    out[:, :i] = tabs[:, :i]
    return out


def _strip_end(eff: EffectiveRoad, n_grooves: int, period: float) -> int:
    """Number of grid points of `eff` at or before `x_cut`, the middle of the land after groove n."""
    x_cut = float(groove_centres(n_grooves, period)[-1] + period / 2.0)
    return int(np.searchsorted(np.asarray(eff.x), x_cut, side="right"))


class Crossing(NamedTuple):
    n_grooves: int
    x_start: float  # m, rim x at t = 0
    x_cut: float  # m, the strip ends here (middle of the land after the last groove)
    t_window: tuple  # (s, s)


def crossing(case: Case, a: Assumptions, l_s: float, l_s_nominal: float) -> Crossing:
    """The case's road cut-off, start position and evaluation window under assumptions `a`.

    The groove count comes from the nominal l_s (so a cam variation does not change the road);
    the start and window use the set's own l_s.
    """
    n = groove_count(case, a.period, l_s_nominal)
    V = case.speed
    x_first = -l_s / 2.0  # contact x when the front cam reaches x = 0
    x_start = x_first - V * T_CONTACT
    travel = (n - 1) * a.period + GROOVE_WIDTH + l_s
    t_end = min(T_CONTACT + travel / V + T_SETTLE, case.duration)
    x_cut = float(groove_centres(n, a.period)[-1] + a.period / 2.0)
    return Crossing(n, x_start, x_cut, (T_CONTACT, t_end))


# --------------------------------------------------------------------------
# The batched rig and road
# --------------------------------------------------------------------------


@functools.lru_cache(maxsize=8)
def batch_simulator(duration: float, sample_rate: float, dt: float, t_start: float, x0: float, dx: float):
    """Jitted `f(p, qc, w, tan_beta, dwdx, rig) -> (az_axle, Fz_road, ok)`, vmapped over members.

    One `simulate.make_simulator` on the ordinary `rigs.QuarterCar`: each member's speed, start position
    (`rig`: a `QuarterCar` of arrays), quarter car (`QuarterCarParams`), tyre (`TyreParams`) and effective
    road (an `EffectiveRoad` on the grid `x0 + i dx`) are traced leaves, so one compilation serves every
    member. The road tables `w, tan_beta, dwdx` are (members, n): member m's road is row m.
    """
    template = QuarterCar(speed=1.0, load=0.0, x_start=0.0)  # its leaves are replaced by each member's
    sim = make_simulator(template, RRT10, duration, sample_rate, Solver(dt=dt), t_start=t_start)

    def member(p, qc, w, tan_beta, dwdx, rig):
        tr = sim(p, qc, EffectiveRoad(x0=x0, dx=dx, w=w, tan_beta=tan_beta, dwdx=dwdx), rig)
        return tr.az_axle, tr.Fz_road, tr.ok

    return jax.jit(jax.vmap(member))


def van_tyre():
    """The van tyre at the front corner's static wheel load (N)."""
    load = REFERENCE_LOADS[TYRE]
    return tyre(TYRE, load), load


def choose_step(p, load: float) -> tuple[float, float]:
    """(dt, |lambda|max): the default 1e-4 s if Tsit5 survives the tyre's fastest mode, else shorter."""
    rate = fastest_rate(p, RRT10, load)
    dt = DEFAULT_DT
    while rate * dt > STABLE_LAMBDA_DT:
        dt /= 2.0
    return dt, rate


def simulate_sets(sets: Sequence[Assumptions], cases: Sequence[Case] = CASES, time_scale: float = 1.0,
                  sample_rate: float = DEFAULT_SAMPLE_RATE, dt: float | None = None) -> dict:
    """Every (assumption set, case) pair as one vmapped call. Returns arrays and per-member metadata.

    `time_scale` shortens every duration (tests); the physics is the same.
    """
    p, load = van_tyre()
    tyres_ = [a.tyre(p) for a in sets]
    steps = [choose_step(q, load) for q in tyres_]
    rate = max(r for _, r in steps)
    if dt is None:
        dt = min(d for d, _ in steps)
    cases = [dataclasses.replace(c, duration=c.duration * time_scale) for c in cases]
    duration = max(c.duration for c in cases)
    ls_nom = NOMINAL.cams(p)["l_s"]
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
        l_s = a.cams(p)["l_s"]
        ri = road_keys.index(a.road_key())
        for ci, c in enumerate(cases):
            cr = crossing(c, a, l_s, ls_nom)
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
    rows = np.asarray([keys.index((ri, cases[ci].depth)) for si, ci, ri, _ in members], dtype=np.int32)
    ends = np.asarray([np.searchsorted(grid, cr.x_cut, side="right") for *_, cr in members], dtype=np.int32)
    tables = np.zeros((3, len(members), n_samples))
    for m, (r, i) in enumerate(zip(rows, ends)):
        tables[:, m, :i] = longest_tabs[:, r, :i]
    tables = tuple(jnp.asarray(t) for t in tables)
    del longest_tabs
    t_env = time.perf_counter() - t0

    def stack(trees):
        return jax.tree_util.tree_map(lambda *xs: jnp.asarray(np.asarray(xs, dtype=float)), *trees)

    pb = stack([tyres_[si] for si, *_ in members])
    qcs = [sets[si].corner() for si, *_ in members]
    qc = stack(qcs)
    rig = QuarterCar(speed=jnp.asarray([cases[ci].speed for _, ci, _, _ in members]),
                     load=jnp.asarray([(q.m_body + q.m_unsprung) * G for q in qcs]),
                     x_start=jnp.asarray([cr.x_start for *_, cr in members]),
                     z_road0=jnp.zeros(len(members)))
    t_start = T_CONTACT - QUIET_MARGIN
    f = batch_simulator(float(duration), float(sample_rate), float(dt), float(t_start), x0, dx)
    t1 = time.perf_counter()
    compiled = f.lower(pb, qc, *tables, rig).compile()
    t2 = time.perf_counter()
    az, fz_road, ok = jax.block_until_ready(compiled(pb, qc, *tables, rig))
    t3 = time.perf_counter()
    az, fz_road, ok = np.asarray(az), np.asarray(fz_road), np.asarray(ok)
    ts = np.linspace(0.0, duration, az.shape[1])
    S, C = len(sets), len(cases)
    peak = np.empty((S, C))
    rms = np.empty((S, C))
    lift = np.empty((S, C))
    for m, (si, ci, _, cr) in enumerate(members):
        win = (ts >= cr.t_window[0] - 1e-12) & (ts <= cr.t_window[1] + 1e-12)
        a_w = az[m, win]
        peak[si, ci] = np.max(np.abs(a_w))
        rms[si, ci] = np.sqrt(np.mean(a_w**2))
        lift[si, ci] = np.count_nonzero(fz_road[m, win] <= 0.0) / sample_rate  # s off the road
    return {
        "p": p, "load": load, "dt": dt, "fastest_rate": rate, "cases": cases, "sets": list(sets),
        "duration": duration, "sample_rate": sample_rate, "t": ts, "az": az.reshape(S, C, -1),
        "fz_road": fz_road.reshape(S, C, -1), "ok": ok.reshape(S, C),
        "crossings": [[members[si * C + ci][3] for ci in range(C)] for si in range(S)],
        "peak": peak, "rms": rms, "airborne_s": lift,
        "members": len(members), "road_tables": tuple(tables[0].shape), "n_envelopes": len(longest),
        "n_road_sets": len(road_keys),
        "envelope_s": t_env, "compile_s": t2 - t1, "run_s": t3 - t2,
    }


# --------------------------------------------------------------------------
# The experiment
# --------------------------------------------------------------------------


def uncertainty_table(res: dict, names: Sequence[str]) -> tuple[list[str], list[list]]:
    """Per assumption: its range and the median (over cases) relative change of peak and rms at each end."""
    peak0, rms0 = res["peak"][0], res["rms"][0]
    header = ["assumption", "unit", "nominal", "low", "high",
              "peak_median_rel_change_low", "peak_median_rel_change_high",
              "rms_median_rel_change_low", "rms_median_rel_change_high",
              "peak_max_abs_rel_change", "rms_max_abs_rel_change"]
    rows = []
    labels = res["set_labels"]
    for name in names:
        lo, hi, unit, _ = VARIATIONS[name]
        nominal = nominal_value(name, res["p"])
        idx = [labels.index((name, end)) if (name, end) in labels else 0 for end in ("low", "high")]
        rp = [res["peak"][i] / peak0 - 1.0 for i in idx]
        rr = [res["rms"][i] / rms0 - 1.0 for i in idx]
        rows.append([name, unit, nominal, nominal if lo is None else lo, nominal if hi is None else hi,
                     float(np.median(rp[0])), float(np.median(rp[1])), float(np.median(rr[0])), float(np.median(rr[1])),
                     float(max(np.abs(rp[0]).max(), np.abs(rp[1]).max())),
                     float(max(np.abs(rr[0]).max(), np.abs(rr[1]).max()))])
    return header, rows


def nominal_value(name: str, p) -> float:
    """The nominal value of an assumed quantity (the belt frequency from the tyre's own split)."""
    if name == "belt_vertical_hz":
        return belt_vertical_frequency(p)
    return float(getattr(NOMINAL, name))


def _assumptions_record(p, dt, rate) -> dict:
    q = NOMINAL_CORNER
    cam = NOMINAL.cams(p)
    rec = {
        "corner_mass_kg": {"value": CORNER_MASS, "reason": "front axle load 1145 kg (seed 002 Table 2) / 2; "
                           "the table's vehicle mass 1910 kg is less than its axle loads' sum 2055 kg: the axle "
                           "loads (the measured state, presumably with driver and instruments) are used"},
        "wheel_load_N": {"value": CORNER_MASS * G, "reason": "corner mass x g, g = 9.81"},
    }
    for name, (v, unit, why) in CORNER_CHOICES.items():
        rec[name] = {"value": v, "unit": unit, "range": list(CORNER_RANGES[name]), "reason": why}
    rec["m_body_kg"] = {"value": q.m_body, "reason": "corner mass - m_unsprung"}
    rec["k_susp_N_per_m"] = {"value": q.k_susp, "range": list(VARIATIONS["k_susp"][:2]),
                             "reason": "wheel rate: ride rate (2 pi f)^2 m_body in series with the tyre's 190 N/mm"}
    rec["c_susp_Ns_per_m"] = {"value": q.c_susp, "range": list(VARIATIONS["c_susp"][:2]),
                              "reason": "2 zeta sqrt(k_susp m_body)"}
    rec["derived_check"] = {"ride_frequency_hz": ride_frequency(q), "damping_ratio": damping_ratio(q),
                            "wheel_hop_hz": wheel_hop_frequency(q),
                            "rim_body_kg": q.m_unsprung - float(p.m_ring + p.m_tread)}
    rec["groove"] = {"shape": "circular segment of the milling drum, R = (w^2/4 + d^2) / (2 d)",
                     "width_m": GROOVE_WIDTH, "depths_mm": list(DEPTHS_MM),
                     "drum_radius_m": {f"{d:g}": groove_radius(d * 1e-3, GROOVE_WIDTH) for d in DEPTHS_MM}}
    rec["period_m"] = {"value": DEFAULT_PERIOD, "range": list(VARIATIONS["period"][:2]),
                       "reason": VARIATIONS["period"][3]}
    for k, name in (("a_e", "ellips_length"), ("b_e", "ellips_height"), ("c_e", "ellips_order"), ("l_s", "ellips_shift")):
        rec[f"cam_{k}"] = {"value": cam[k], "ratio": float(getattr(NOMINAL, name)),
                           "ratio_range": list(VARIATIONS[name][:2]), "reason": VARIATIONS[name][3]
                           + "; nominal: TNO MF-Swift 205/60 R15 ratios (tyres.ellipse_cams), the only measured set"}
    rec["tyre"] = {"name": TYRE, "model": "rrt10", "derivation": "jaxtyre.tyres._van (Frey ratios for what "
                   "seed 002 Table 1 lacks)", "static_wheel_load_N": REFERENCE_LOADS[TYRE], "params": p.to_dict()}
    rec["belt_vertical_hz"] = {"value": belt_vertical_frequency(p), "range": [belt_vertical_frequency(p), TNO.FREQ_LONG],
                               "reason": VARIATIONS["belt_vertical_hz"][3]}
    rec["road_elsewhere"] = "flat and smooth (no roughness between or around the grooves)"
    rec["suspension"] = "linear spring and damper (no bump stop, no rebound/compression asymmetry, no friction)"
    rec["integration"] = {"solver": "Tsit5, fixed step", "dt_s": dt, "fastest_mode_per_s": rate,
                          "lambda_dt": rate * dt, "stability_limit": STABLE_LAMBDA_DT}
    return rec


def compute(cases: Sequence[Case] = CASES, uncertainty: bool = True, time_scale: float = 1.0) -> dict:
    sets = variant_sets() if uncertainty else variant_sets()[:1]
    res = simulate_sets([a for *_, a in sets], cases, time_scale=time_scale)
    res["set_labels"] = [(n, e) for n, e, _ in sets]
    return res


def run(out_dir: str, cases: Sequence[Case] = CASES, uncertainty: bool = True, time_scale: float = 1.0) -> dict:
    """Compute, then write predictions.csv, uncertainty.csv, rumble_strips.png, rumble_traces.png, summary.json."""
    from ..io.results import write_json, write_table
    from ..plots import write_rumble_png, write_rumble_traces_png

    t0 = time.perf_counter()
    res = compute(cases, uncertainty, time_scale)
    cs = res["cases"]
    peak, rms = res["peak"], res["rms"]
    lo_p, hi_p = peak.min(axis=0), peak.max(axis=0)
    lo_r, hi_r = rms.min(axis=0), rms.max(axis=0)
    cross = res["crossings"][0]
    header = ["depth_mm", "speed_kmh", "accel_peak_ms2", "accel_rms_ms2", "duration_s", "n_grooves",
              "window_start_s", "window_end_s", "groove_rate_hz", "airborne_s",
              "accel_peak_band_low_ms2", "accel_peak_band_high_ms2", "accel_rms_band_low_ms2", "accel_rms_band_high_ms2"]
    rows = []
    for k, c in enumerate(cs):
        cr = cross[k]
        rows.append([round(c.depth * 1e3, 6), c.speed_kmh, float(peak[0, k]), float(rms[0, k]), c.duration,
                     cr.n_grooves, cr.t_window[0], cr.t_window[1], c.speed / DEFAULT_PERIOD,
                     float(res["airborne_s"][0, k]), float(lo_p[k]), float(hi_p[k]), float(lo_r[k]), float(hi_r[k])])
    write_table(os.path.join(out_dir, "predictions.csv"), header, rows)

    unc = None
    if uncertainty:
        uh, ur = uncertainty_table(res, list(VARIATIONS))
        write_table(os.path.join(out_dir, "uncertainty.csv"), uh, ur)
        unc = {r[0]: dict(zip(uh[1:], r[1:])) for r in ur}
        ch = ["assumption", "end", "value", "depth_mm", "speed_kmh", "accel_peak_ms2", "accel_rms_ms2", "airborne_s"]
        case_rows = []
        for si, (n, e) in enumerate(res["set_labels"]):
            val = "" if n == "nominal" else float(getattr(res["sets"][si], n))
            for k, c in enumerate(cs):
                case_rows.append([n, e, val, round(c.depth * 1e3, 6), c.speed_kmh, float(peak[si, k]),
                                  float(rms[si, k]), float(res["airborne_s"][si, k])])
        write_table(os.path.join(out_dir, "uncertainty_cases.csv"), ch, case_rows)

    depths = [c.depth * 1e3 for c in cs]
    speeds = [c.speed_kmh for c in cs]
    bands = []
    if uncertainty:
        core = [i for i, (n, _) in enumerate(res["set_labels"]) if n != "belt_vertical_hz"]
        bands = [("all assumptions, tyre k_z/k_vr split included", lo_p, hi_p, lo_r, hi_r),
                 ("quarter car, groove period, cams", peak[core].min(axis=0), peak[core].max(axis=0),
                  rms[core].min(axis=0), rms[core].max(axis=0))]
    write_rumble_png(os.path.join(out_dir, "rumble_strips.png"), depths, speeds, peak[0], rms[0], bands,
                     "van_225_70r15c front corner (RRT10 quarter car) on milled rumble strips: blind prediction; "
                     "bands: min/max over the one-at-a-time assumption ranges")
    # example traces: slowest and fastest case of the deepest and the shallowest depth
    picks = []
    for d in (min(depths), max(depths)):
        ks = [k for k in range(len(cs)) if depths[k] == d]
        picks += [min(ks, key=lambda k: speeds[k]), max(ks, key=lambda k: speeds[k])]
    picks = list(dict.fromkeys(picks))
    write_rumble_traces_png(os.path.join(out_dir, "rumble_traces.png"), res["t"],
                            {f"{depths[k]:g} mm, {speeds[k]:g} km/h": (res["az"][0, k], cross[k].t_window) for k in picks},
                            "front axle vertical acceleration (gravity removed), nominal assumptions")
    summary = {
        "experiment": "rumble-strips",
        "blind": ("predicted from physics and the stated vehicle/tyre data only (tyres.md section 3, scenarios.md); "
                  "seed 002's measured and FTire accelerations are withheld and nothing was fitted or tuned to any "
                  "acceleration value"),
        "assumptions": _assumptions_record(res["p"], res["dt"], res["fastest_rate"]),
        "variations": {n: {"low": v[0], "high": v[1], "unit": v[2], "reason": v[3]} for n, v in VARIATIONS.items()},
        "crossing": {"first_contact_s": T_CONTACT, "settling_s": T_SETTLE,
                     "rule": "N grooves: the most for which first contact + ((N-1) p + w + l_s) / V + settling fits in "
                             "the seed's duration; window from first contact to the rear cam leaving the last "
                             "groove plus settling",
                     "peak": "max |az_axle| over the window (2 kHz samples, unfiltered, gravity removed)",
                     "rms": "sqrt(mean az_axle^2) over the window"},
        "durations_s": {"10-30 km/h": 3.0, "30-50 km/h": 2.0, "50-70 km/h": 1.5, ">70 km/h": 1.2,
                        "time_scale": time_scale},
        "batching": {"method": "one jax.vmap call over (assumption set x case) of simulate.make_simulator on "
                               "rigs.QuarterCar: rig speed and start position, quarter car, tyre and the "
                               "EffectiveRoad (road.envelope of road.rumble, the set's longest strip cut after "
                               "the case's grooves) are per-member leaves; common duration "
                               f"{res['duration']:g} s, each case evaluated over its own window",
                     "envelopes": res["n_envelopes"],
                     "members": res["members"], "assumption_sets": len(res["sets"]), "cases": len(cs),
                     "road_tables": list(res["road_tables"]), "envelope_s": res["envelope_s"],
                     "compile_s": res["compile_s"], "run_s": res["run_s"], "all_ok": bool(res["ok"].all())},
        "predictions": [{"depth_mm": r[0], "speed_kmh": r[1], "accel_peak_ms2": r[2], "accel_rms_ms2": r[3],
                         "n_grooves": r[5]} for r in rows],
        "uncertainty": unc,
        "bands": ("predictions.csv accel_*_band_*: min/max over the nominal and every variant (the plot's light band); "
                  "the plot's dark band leaves out the tyre's k_z/k_vr split" if uncertainty else None),
        "flexring": "accel_peak_flexring_ms2 omitted: the flexible ring model does not exist yet",
    }
    summary["wall_s"] = time.perf_counter() - t0
    write_json(os.path.join(out_dir, "summary.json"), summary)
    return summary
