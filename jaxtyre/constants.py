"""Physical constants, unit conversions and the sign convention, written once.

## Sign convention (ISO 8855, in the wheel's plane)

- x points forward (the direction of travel), z up.
- `Fx` (N): the longitudinal force of the tyre on the axle, positive forward. A cleat gives
  a negative lobe (the wheel is pushed back) before a positive one.
- `Fz` (N): the vertical force of the tyre on the axle, i.e. the wheel load, positive up;
  it equals the static load at rest and rises on a cleat.
- Road heights `z` (m) are positive up; the distance `x` (m) is travelled forward.

Every module takes these from here (`from jaxtyre.constants import G, KMH`) instead of
typing the numbers again.
"""

from __future__ import annotations

#: Standard acceleration of gravity, m/s^2 (the project's value: m_body = load / G, the static
#: loads and the models' weight terms all use it).
G = 9.81

#: m/s per km/h: `speed_ms = speed_kmh * KMH` (`kmh_to_ms_by_factor`).
KMH = 1.0 / 3.6


# km/h <-> m/s, written once. `v / 3.6` and `v * KMH` may differ in the last bit, so each site
# keeps the arithmetic it has always had: the speeds of a `Scenario` (and everything that must
# equal them bit for bit) divide (`kmh_to_ms`); a traced speed of `Built.rig_at` multiplies by
# the factor (`kmh_to_ms_by_factor`). Both work on floats and arrays (NumPy, JAX) alike.


def kmh_to_ms(v):
    """km/h -> m/s as `v / 3.6` (`Scenario.speed`)."""
    return v / 3.6


def ms_to_kmh(v):
    """m/s -> km/h as `v * 3.6`."""
    return v * 3.6


def kmh_to_ms_by_factor(v):
    """km/h -> m/s as `v * KMH` (one multiplication; may differ from `kmh_to_ms` in the last bit)."""
    return v * KMH


__all__ = ["G", "KMH", "kmh_to_ms", "kmh_to_ms_by_factor", "ms_to_kmh"]
