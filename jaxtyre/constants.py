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

#: m/s per km/h: `speed_ms = speed_kmh * KMH`.
KMH = 1.0 / 3.6

__all__ = ["G", "KMH"]
