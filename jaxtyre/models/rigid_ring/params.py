r"""Parameter objects: the tyre (rigid ring + tread mass) and the quarter car.

Every field is a scalar in SI units. The objects are `equinox.Module`s, so they
are pytrees: `jax.vmap` over a population of parameter sets is `jax.vmap` over a
`TyreParams` whose leaves carry a leading population axis.

Names follow the public contract (design.md). Rim to ring, in the wheel plane:

| name | unit | meaning |
|---|---|---|
| `k_x`, `c_x` | N/m, N s/m | longitudinal sidewall spring and damper (rim to ring) |
| `k_z`, `c_z` | N/m, N s/m | vertical sidewall spring and damper (rim to ring) |
| `k_theta`, `c_theta` | N m/rad, N m s/rad | torsional sidewall spring and damper (rim to ring) |
| `k_vr`, `c_vr` | N/m, N s/m | radial residual spring and damper (ring to tread mass) |
| `k_cr`, `c_cr` | N/m, N s/m | circumferential residual spring and damper (ring to tread mass) |
| `m_rim`, `i_rim` | kg, kg m^2 | rim side: rim + beads + half the sidewalls |
| `m_ring`, `i_ring` | kg, kg m^2 | rigid ring: belt + half the sidewalls + tread outside the patch |
| `m_tread` | kg | tread mass element: the tread inside the contact patch |
| `r_eff` | m | effective rolling radius (free rolling: spin = V / r_eff) |
| `r_free` | m | unloaded radius |
| `a_half` | m | contact half length at the nominal load |
| `a_e`, `b_e`, `c_e` | m, m, - | elliptical cam half length, half height, exponent |
| `l_s` | m | distance between the two cams of the tandem follower |

Extensions of the contract (documented in the README):

| name | unit | meaning |
|---|---|---|
| `k_contact`, `c_contact` | N/m, N s/m | unilateral tread-road contact penalty (normal); tangential bristle stiffness is `k_contact / 3` |
| `mu` | - | tread-road friction coefficient |
| `c_fk` | N | longitudinal slip stiffness $C_{F\kappa} = \partial F_x / \partial \kappa$ at this load (the bristle's rolling renewal: relaxation length of the contact $\sigma_c = C_{F\kappa} / k_t$) |
"""

from __future__ import annotations

import math

import equinox as eqx

from ...rigs import QUARTER_CAR_NAMES, QuarterCarParams  # noqa: F401 (the quarter car is every model's)

#: The contract's names, in the order of the seed paper (the ten couplings first).
COUPLING_NAMES = (
    "k_x", "c_x", "k_z", "c_z", "k_theta", "c_theta", "k_vr", "c_vr", "k_cr", "c_cr",
)
INERTIA_NAMES = ("m_rim", "i_rim", "m_ring", "i_ring", "m_tread")
GEOMETRY_NAMES = ("r_eff", "r_free", "a_half")
CAM_NAMES = ("a_e", "b_e", "c_e", "l_s")
CONTACT_NAMES = ("k_contact", "c_contact", "mu", "c_fk")
PARAM_NAMES = COUPLING_NAMES + INERTIA_NAMES + GEOMETRY_NAMES + CAM_NAMES + CONTACT_NAMES


#: Parameters that may be zero (dampers, friction); all others must be > 0.
MAY_BE_ZERO = frozenset(
    ("c_x", "c_z", "c_theta", "c_vr", "c_cr", "c_contact", "mu", "c_susp")
)


class TyreParams(eqx.Module):
    """Rigid ring + tread mass tyre, in-plane. All fields SI scalars (see module doc)."""

    k_x: float
    c_x: float
    k_z: float
    c_z: float
    k_theta: float
    c_theta: float
    k_vr: float
    c_vr: float
    k_cr: float
    c_cr: float
    m_rim: float
    i_rim: float
    m_ring: float
    i_ring: float
    m_tread: float
    r_eff: float
    r_free: float
    a_half: float
    a_e: float
    b_e: float
    c_e: float
    l_s: float
    k_contact: float
    c_contact: float
    mu: float
    c_fk: float

    def to_dict(self) -> dict[str, float]:
        return {n: float(getattr(self, n)) for n in PARAM_NAMES}

    def replace(self, **changes) -> "TyreParams":
        """A copy with some fields changed (names checked)."""
        unknown = set(changes) - set(PARAM_NAMES)
        if unknown:
            raise ValueError(f"unknown tyre parameter(s): {sorted(unknown)}")
        d = {n: getattr(self, n) for n in PARAM_NAMES}
        d.update(changes)
        return TyreParams(**d)

    @staticmethod
    def from_dict(d: dict) -> "TyreParams":
        return TyreParams(**{n: d[n] for n in PARAM_NAMES})


def _short(value, limit: int = 40) -> str:
    """`repr(value)` for a message, shortened when long (a huge integer: its digit count)."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 128:
        digits = int(value.bit_length() * 0.30103) + 1  # str() of > 4300 digits would raise
        return f"{'-' if value < 0 else ''}<an integer of about {digits} digits>"
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}..."


def check_value(name: str, value) -> float:
    """Validate one parameter value; raise ValueError naming the value and the rule."""
    try:
        v = float(value)
    except OverflowError:  # an integer beyond float range
        raise ValueError(f"parameter {name} = {_short(value)} must be finite (an integer beyond the "
                         f"float range, about 1.8e308)") from None
    except (TypeError, ValueError):
        raise ValueError(f"parameter {name} = {_short(value)} is not a number") from None
    if not math.isfinite(v):
        raise ValueError(f"parameter {name} = {_short(value)} must be finite")
    if name in MAY_BE_ZERO:
        if v < 0:
            raise ValueError(f"parameter {name} = {v:g} must be >= 0")
    elif v <= 0:
        raise ValueError(f"parameter {name} = {v:g} must be > 0")
    if name == "mu" and v > 5:
        raise ValueError(f"parameter mu = {v:g} must be <= 5 (friction coefficient)")
    return v


#: Largest cam half length, in unloaded radii (ELLIPS_LENGTH).
MAX_CAM_LENGTH = 3.0


#: The dimensionless geometry (`models.rigid_ring_ratios.RATIO_NAMES`; typed here so that this
#: module imports no model).
RATIO_NAMES = ("ellips_length", "ellips_height", "ellips_order", "ellips_shift", "q_ra1", "q_ra2")


#: The cam spacing built from the ratios is at most this many unloaded radii (a contact patch
#: is a fraction of the radius; the cap bounds the window the cams are rebuilt in).
L_S_MAX_OVER_R0 = 1.0


#: The .tir keys they stand for.
TIR_KEYS = {"ellips_length": "ELLIPS_LENGTH", "ellips_height": "ELLIPS_HEIGHT", "ellips_order": "ELLIPS_ORDER",
            "ellips_shift": "ELLIPS_SHIFT", "q_ra1": "Q_RA1", "q_ra2": "Q_RA2"}


def check_ratio(name: str, value) -> float:
    """One ratio's value, checked against its physical range (ValueError naming the rule)."""
    if name not in RATIO_NAMES:
        raise ValueError(f"unknown geometry ratio {name!r} (known: {', '.join(RATIO_NAMES)})")
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} = {value!r} is not a number") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} = {v!r} must be finite")
    if name == "ellips_order" and v <= 1.0:
        raise ValueError(f"{name} = {v:g} must be > 1 (a superellipse of order <= 1 has corners, not a rounded cam)")
    if name == "ellips_length" and not 0 < v <= MAX_CAM_LENGTH:
        raise ValueError(f"{name} = {v:g} must be in (0, {MAX_CAM_LENGTH:g}] unloaded radii (a cam longer than "
                         f"{MAX_CAM_LENGTH:g} radii is not a tyre's filter; MF-Swift's TNO tyre has 1.46)")
    if name in ("ellips_height", "ellips_shift") and v <= 0:
        raise ValueError(f"{name} = {v:g} must be > 0")
    if name in ("q_ra1", "q_ra2") and v < 0:
        raise ValueError(f"{name} = {v:g} must be >= 0")
    return v


def check_ratio_bounds(bounds: dict) -> dict:
    """`bounds` {ratio: (lower, upper)}: both ends inside the physical range, lower < upper
    (a lower bound of 0 only for the q_ra)."""
    out = {}
    for n, (lo, hi) in bounds.items():
        lo, hi = check_ratio(n, lo), check_ratio(n, hi)
        if not (0 <= lo < hi if n in ("q_ra1", "q_ra2") else 0 < lo < hi):
            raise ValueError(f"geometry bound {n} = [{lo:g}, {hi:g}] must satisfy 0 < lower < upper")
        out[n] = (lo, hi)
    return out
