r"""The rigs as data, for every model: their names, the drive (a torque or slip-ratio step) and
the quarter car (its parameters and its suspension law).

How a model's tyre couples to a rig is the model's own (the rigid ring in
`models/rigid_ring/rigs.py`, the flexible ring in `models/flexring/integrator.py`); what the rig
is, is written once here. The quarter car: the rim (unsprung mass, less what the tyre model
carries itself) and the body (`m_body`) joined by the suspension spring `k_susp` and damper
`c_susp`; with `rel` the rim's rise relative to the body's from the static state and `rel_v`
its rate, the suspension pushes the body up and the rim down with

$$F_s = m_\mathrm{body}\,g + k_\mathrm{susp}\,\mathrm{rel} + c_\mathrm{susp}\,\mathrm{rel}_v .$$
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from .constants import G

RIG_NAMES = ("fixed-axle", "quarter-car", "drum")


DRIVE_KINDS = ("free", "torque", "slip")


class Drive(eqx.Module):
    """What turns the rim: `kind` "torque" (a step of `value` N m on the rim, positive
    driving, from `time` s) or "slip" (the slip ratio steps from 0 to `value` at `time`;
    the rim's spin is then the rig's, not a state). Free rolling: no `Drive` at all."""

    kind: str = eqx.field(static=True)
    value: float
    time: float

    def __check_init__(self):
        if self.kind not in DRIVE_KINDS[1:]:
            raise ValueError(f"drive kind {self.kind!r} is unknown: choose torque or slip")

    def step(self, t):
        return jnp.where(t >= self.time, self.value, 0.0)

    def apply(self, t, rim: RimMotion, p: TyreParams) -> RimMotion:
        if self.kind == "torque":
            return rim._replace(torque=self.step(t) + jnp.zeros_like(rim.vx))
        return rim._replace(spin=(1.0 + self.step(t)) * rim.vx / p.r_eff)


#: Quarter-car names: sprung mass, suspension spring and damper, and the whole
#: unsprung mass (axle + rim + tyre; the rim body of the tyre model gets what is
#: left after the ring and tread masses).
QUARTER_CAR_NAMES = ("m_body", "k_susp", "c_susp", "m_unsprung")


class QuarterCarParams(eqx.Module):
    """Quarter car: sprung mass on a linear spring and damper above the wheel."""

    m_body: float  # kg, sprung mass of this corner
    k_susp: float  # N/m, suspension spring at the wheel
    c_susp: float  # N s/m, suspension damper at the wheel
    m_unsprung: float  # kg, axle + rim + tyre

    def to_dict(self) -> dict[str, float]:
        return {n: float(getattr(self, n)) for n in QUARTER_CAR_NAMES}

    def replace(self, **changes) -> "QuarterCarParams":
        d = self.to_dict()
        d.update(changes)
        return QuarterCarParams(**d)


def suspension_force(m_body, k_susp, c_susp, rel, rel_v):
    """$F_s$ (N) of the module docstring: up on the body, down on the rim."""
    return m_body * G + k_susp * rel + c_susp * rel_v


def suspension_energy(m_body, k_susp, rel):
    r"""The suspension's potential energy from the static state (J): $m_\mathrm{body} g\,\mathrm{rel} + k\,\mathrm{rel}^2/2$."""
    return m_body * G * rel + 0.5 * k_susp * rel**2
