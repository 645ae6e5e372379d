"""The rigs as data: their names and the drive (torque or slip-ratio step) every model takes."""

from __future__ import annotations


import equinox as eqx
import jax.numpy as jnp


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
