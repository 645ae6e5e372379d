r"""Test rigs: they couple the tyre model to a road and say what is measured.

Both rigs drive the rim forward at a constant speed $V$ (m/s) over the road, so
$x_r(t) = x_0 + V t$; they differ in the rim's vertical motion.

- [`FixedAxle`][]: the axle height is fixed at the height that gives the static
  vertical load (the tyre's force on the rim, $F_z$) on the flat lead-in. Measured: the
  axle forces $F_x, F_z$.
- [`Drum`][]: the fixed axle above a drum of radius $R_d$ (SAE J2730), the road on its surface
  (`road.drum`): the contact patch is shorter, so the tyre's contact stiffness and cam spacing
  are those of `road.drum.on_drum`; the drum's sag enters the effective road.
- [`QuarterCar`][]: a sprung mass on a linear suspension spring and damper above the
  wheel. The rim body of the tyre model is the unsprung mass less the ring and tread.
  The suspension force (compression positive, pushing the body up and the rim down)
  is $F_s = m_s g + k_s (\Delta z_r - \Delta z_s) + c_s (\dot z_r - \dot z_s)$ with
  $\Delta$ the displacement from static equilibrium; so
  $m_s \ddot z_s = F_s - m_s g$ and $m_r \ddot z_r = F_z - F_s - m_r g$.

The rim spins freely unless a [`Drive`][] says otherwise (both rigs): a drive or brake
torque step on the rim, or a slip-ratio step that prescribes the rim's spin from the forward
speed, $\omega_r = (1 + \kappa) V / r_{eff}$ (a slip-controlled test rig).

The wheel starts on the flat lead-in, settled in exact static equilibrium, free rolling, and
its centre passes the obstacle's reference point `x_ref` at `t_obstacle` (s).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp

from ...rigs import RIG_NAMES, Drive, suspension_force
from ...road.drum import on_drum
from .equations import Couplings, G, RimMotion, TyreState, static_state, tyre_rhs
from .params import QuarterCarParams, TyreParams


def _driven(drive, t, rim: RimMotion, p) -> RimMotion:
    return rim if drive is None else drive.apply(t, rim, p)


class RigState(NamedTuple):
    """Vertical state of the rim and body (absolute heights, m, and rates).

    The fixed axle keeps it constant (its derivative is zero), so both rigs share one
    state layout (diffrax cannot carry an empty pytree through its step buffers).
    """

    z_r: jnp.ndarray
    vz_r: jnp.ndarray
    z_s: jnp.ndarray
    vz_s: jnp.ndarray


class State(NamedTuple):
    tyre: TyreState
    rig: RigState


class Setup(NamedTuple):
    """Constants a rig derives once from the parameters (static heights)."""

    z_axle0: jnp.ndarray  # m, static rim height
    z_body0: jnp.ndarray  # m, static body height (0 for the fixed axle)


class FixedAxle(eqx.Module):
    """Fixed axle height, constant forward speed (drum or flat-track cleat test)."""

    speed: float  # m/s
    load: float  # N, static F_z
    x_start: float  # m, rim position at t = 0
    z_road0: float = 0.0  # m, road height under the wheel at t = 0
    name: str = eqx.field(static=True, default="fixed-axle")
    drive: Drive | None = None

    def initial(self, p: TyreParams, qc=None):
        y, z_r = static_state(p, self.load, self.speed, self.z_road0)
        zero = jnp.zeros_like(z_r)
        return State(y, RigState(z_r, zero, zero, zero)), Setup(z_r, zero)

    def rim(self, t, state: State, setup: Setup) -> RimMotion:
        zero = jnp.zeros_like(setup.z_axle0)
        return RimMotion(self.x_start + self.speed * t, self.speed + zero, setup.z_axle0, zero)

    def rhs(self, t, state: State, p, cfg: Couplings, road, setup: Setup, qc=None):
        dy, f = tyre_rhs(p, cfg, state.tyre, _driven(self.drive, t, self.rim(t, state, setup), p), road)
        zero = jnp.zeros_like(state.rig.z_r)
        return State(dy, RigState(zero, zero, zero, zero)), f


class Drum(FixedAxle):
    """The fixed axle above a drum of radius `drum_radius` (m; inf: a flat belt, the fixed axle
    exactly): the tyre's contact is that of the shorter patch on the drum (`road.drum.on_drum`:
    `k_contact`, `c_contact`), the static state with it; the road is the drum's effective road
    (`road.drum.drum_envelope`). The parameters passed in stay the tyre's own (flat-road) values."""

    name: str = eqx.field(static=True, default="drum")
    drum_radius: float = math.inf

    def initial(self, p: TyreParams, qc=None):
        return super().initial(on_drum(p, self.drum_radius), qc)

    def rhs(self, t, state: State, p, cfg: Couplings, road, setup: Setup, qc=None):
        return super().rhs(t, state, on_drum(p, self.drum_radius), cfg, road, setup, qc)


class QuarterCar(eqx.Module):
    """Quarter car: body on a suspension spring and damper, the tyre model as the wheel."""

    speed: float  # m/s
    load: float  # N, static wheel load on the road (= (m_body + m_unsprung) g); informative
    x_start: float  # m
    z_road0: float = 0.0  # m
    name: str = eqx.field(static=True, default="quarter-car")
    drive: Drive | None = None

    @staticmethod
    def rim_mass(p: TyreParams, qc: QuarterCarParams):
        """Mass of the rim body: the unsprung mass less the tyre's ring and tread (kg)."""
        return qc.m_unsprung - p.m_ring - p.m_tread

    def initial(self, p: TyreParams, qc: QuarterCarParams):
        fz0 = (qc.m_body + self.rim_mass(p, qc)) * G  # the rim carries body and rim weight
        y, z_r = static_state(p, fz0, self.speed, self.z_road0)
        z_s = z_r + 0.0  # body reference height: displacements are what matters
        zero = jnp.zeros_like(z_r)
        return State(y, RigState(z_r, zero, z_s, zero)), Setup(z_r, z_s)

    def rim(self, t, state: State, setup: Setup) -> RimMotion:
        r = state.rig
        return RimMotion(self.x_start + self.speed * t, self.speed + jnp.zeros_like(r.z_r), r.z_r, r.vz_r)

    def suspension_force(self, state: State, setup: Setup, qc: QuarterCarParams):
        r = state.rig
        rel = (r.z_r - setup.z_axle0) - (r.z_s - setup.z_body0)
        return suspension_force(qc.m_body, qc.k_susp, qc.c_susp, rel, r.vz_r - r.vz_s)

    def rhs(self, t, state: State, p, cfg: Couplings, road, setup: Setup, qc: QuarterCarParams):
        dy, f = tyre_rhs(p, cfg, state.tyre, _driven(self.drive, t, self.rim(t, state, setup), p), road)
        fs = self.suspension_force(state, setup, qc)
        m_r = self.rim_mass(p, qc)
        r = state.rig
        dr = RigState(r.vz_r, (f.fz_rim - fs) / m_r - G, r.vz_s, fs / qc.m_body - G)
        return State(dy, dr), f


def make_rig(name: str, speed: float, load: float, x_start: float, z_road0: float = 0.0,
             drive: Drive | None = None, drum_radius: float | None = None):
    if name == "fixed-axle":
        return FixedAxle(speed, load, x_start, z_road0, drive=drive)
    if name == "drum":
        if drum_radius is None:
            raise ValueError("rig = 'drum' needs drum_radius (the drum's outer radius, m)")
        return Drum(speed, load, x_start, z_road0, drive=drive, drum_radius=float(drum_radius))
    if name == "quarter-car":
        return QuarterCar(speed, load, x_start, z_road0, drive=drive)
    raise ValueError(f"rig '{name}' is unknown: choose one of {', '.join(RIG_NAMES)}")
