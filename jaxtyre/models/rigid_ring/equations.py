r"""Rigid ring + tread mass tyre model (RRT10) and its reductions, in the wheel plane.

One model; RRT8 and RRT7 are *configurations* of it ([`Couplings`][]): which
rim-ring couplings are rigid and which parameters are absent.

## Bodies and state (ISO 8855: x forward, z up, rotation positive about +y, so a
wheel rolling forward spins with $\omega > 0$)

- rim: forward position $x_r = x_0 + V t$ and height $z_r$ come from the rig; spin $\omega_r$;
- ring: $\Delta x = x_b - x_r$, $z_b$, spin $\omega_b$, twist $\varphi = \theta_b - \theta_r$;
- tread mass $m_t$ (the rubber inside the contact patch): height $z_t$, circumferential
  deflection $u$ relative to the belt point above it, material velocity $v_t$ along
  the road (zero when rolling without slip), bristle deflection $s$ of the road contact.

## Forces (each written once; "on rim" is what the axle load cell measures)

$$F_x = k_x \Delta x + c_x \Delta\dot x, \qquad F_z = k_z (z_b - z_r) + c_z (\dot z_b - \dot z_r),
\qquad M = k_\theta \varphi + c_\theta \dot\varphi$$

act on the rim with $+$ and on the ring with $-$ sign (so $F_z > 0$ carries the load,
$F_x < 0$ pushes the axle back). Residual springs, ring to tread:

$$F_{vr} = k_{vr} e + c_{vr} \dot e,\quad e = r_{free} - (z_b - z_t) \quad\text{(compression)}$$
$$\dot u = v_t - (\dot x_b - r_{eff}\,\omega_b),\qquad F_{cr} = k_{cr} u + c_{cr} \dot u$$

$F_{vr}$ pushes the ring up and the tread down; $F_{cr}$ pulls the tread back and the ring
forward at its bottom point, where it also makes the moment $-r_l F_{cr}$ on the ring.
**Radii** (MF-Swift's rule): the kinematics use the effective rolling radius $r_{eff}$
(the belt's circumferential speed at the contact, in $\dot u$), the moments the ring's loaded
radius $r_l = z_b - z_t = r_{free} - e$ (ring centre to the contact surface). The rim's
sidewall springs act at the centres, so the axle's own loaded radius (lower by the sidewall
deflection) carries no moment in this model; a steady drive torque $T$ gives $F_x = T / r_l$.
Road contact at $x_c = x_r + \Delta x$ on the effective road $(w, \tan\beta)$ of the cams:

$$p = w(x_c) - z_t,\quad F_n = \max(0,\; k_c p + c_c \dot p)\,[p > 0],\qquad
F_t = -\operatorname{clip}(k_t s,\; \pm \mu F_n),\quad k_t = k_c / 3$$
$$\dot s = v_t - \frac{|V_c|}{\sigma_c}\,s - \frac{\operatorname{sign}(s)}{\tau_s}
  \max\!\left(0, |s| - \frac{\mu F_n}{k_t}\right),\qquad \sigma_c = \frac{C_{F\kappa}}{k_t}$$

an elasto-plastic brush with **rolling renewal**: $s$ is the mean deflection of the bristles
in the patch; new, undeflected rubber enters it at the contact's forward speed
$V_c = V + \Delta\dot x$, so $s$ relaxes over the contact's own relaxation length $\sigma_c$
($\sigma_c$ = `c_fk` / $k_t$); it sticks below the friction limit and slides above it with
relaxation time $\tau_s$. Steady slip $v_t = -\kappa V$ gives $F_t = C_{F\kappa}\,\kappa$
(the slip stiffness `c_fk`, from the .tir's PKX); in series with the carcass (rim spin held,
$1/C_x = 1/k_x + r_{eff} r_l / k_\theta + 1/k_{cr} + 1/k_t$) the whole tyre relaxes over
$\sigma = C_{F\kappa} / C_x$ travelled (MF-Swift's $\sigma_\kappa$), and a fore-aft or wind-up
motion slower than $V/\sigma$ sees the slip damping $C_{F\kappa}/V$.

The rim's spin is free (a state), driven by a torque $T(t)$ on the rim, or prescribed by the
rig (a slip-ratio test: $\omega_r = (1 + \kappa) V / r_{eff}$; [`RimMotion`][] `spin`).
Slip ratio (SAE J670 / ISO 8855): $\kappa = (r_{eff}\,\omega_r - V) / V$, positive when driving.

Following Schmeitz, the effective road is a plane of height $w$ inclined by $\beta$: the
normal contact force acts along its normal $n = (-\sin\beta, \cos\beta)$ and the radial
residual spring lies along the same line through the ring centre (so the normal
force has no moment about the axle: a free-rolling wheel running onto a cleat is
pushed back by $\approx -F_z \tan\beta$), while the friction force and the
circumferential spring act along the plane, $t = (\cos\beta, \sin\beta)$ and x.
Deflections are measured vertically (small slopes).

## Equations of motion (g = 9.81 m/s^2; $c = \cos\beta$, $s_\beta = \sin\beta$)

$$m_t \dot v_t = -(F_n - F_{vr}) s_\beta + F_t c - F_{cr},\qquad
  m_t \ddot z_t = (F_n - F_{vr}) c + F_t s_\beta - m_t g$$
$$m_b \Delta\ddot x = -F_x + F_{cr} - F_{vr} s_\beta,\qquad m_b \ddot z_b = -F_z + F_{vr} c - m_b g$$
$$I_b \dot\omega_b = -M - r_l F_{cr},\qquad I_r \dot\omega_r = M + T$$

With the rotation rigid (RRT8, RRT7): $\varphi \equiv 0$, $(I_r + I_b)\dot\omega = -r_l F_{cr} + T$.
With the rim's spin prescribed, $\dot\omega_r$ is not integrated ($\omega_r$ is the rig's).
The rim's vertical equation belongs to the rig (fixed: $\dot z_r = 0$; quarter car:
$m_r \ddot z_r = F_z - F_s - m_r g$).
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp

from ...constants import G  # noqa: F401 (m/s^2, re-exported: other modules import it from here)
from .params import TyreParams

TAU_SLIDE = 1.0e-4  # s, relaxation time of the sliding bristle (regularised Coulomb)
TANGENTIAL_RATIO = 1.0 / 3.0  # bristle stiffness / normal contact stiffness (FTire's rule)

ROTATION = "theta"


class Couplings(eqx.Module):
    """Which rim-ring couplings are rigid and which parameters are absent (set to zero).

    `rigid` may hold `"theta"` (rim and ring rotate as one body; `k_theta`, `c_theta`
    then have no effect). `absent` holds parameter names whose value is replaced by 0.
    """

    name: str = eqx.field(static=True)
    rigid: frozenset = eqx.field(static=True, default=frozenset())
    absent: frozenset = eqx.field(static=True, default=frozenset())

    def apply(self, p: TyreParams) -> TyreParams:
        """Parameters with the absent ones set to zero (and rigid ones made irrelevant)."""
        gone = set(self.absent)
        if ROTATION in self.rigid:
            gone |= {"k_theta", "c_theta"}
        if not gone:
            return p
        return p.replace(**{n: 0.0 * getattr(p, n) for n in gone})

    @property
    def removed(self) -> tuple[str, ...]:
        """Names of the parameters this configuration deletes (for reports)."""
        out = set(self.absent)
        if ROTATION in self.rigid:
            out |= {"k_theta", "c_theta"}
        return tuple(sorted(out))


RRT10 = Couplings("rrt10")
RRT8 = Couplings("rrt8", rigid=frozenset({ROTATION}))
RRT7 = Couplings("rrt7", rigid=frozenset({ROTATION}), absent=frozenset({"c_z"}))
MODELS = {c.name: c for c in (RRT10, RRT8, RRT7)}


class TyreState(NamedTuple):
    """State of the tyre (units: m, m/s, rad/s, rad). See the module docstring."""

    dx: jnp.ndarray  # ring x minus rim x
    vdx: jnp.ndarray  # its rate
    z_b: jnp.ndarray  # ring centre height
    vz_b: jnp.ndarray
    w_r: jnp.ndarray  # rim spin
    w_b: jnp.ndarray  # ring spin
    phi: jnp.ndarray  # ring twist relative to the rim
    u: jnp.ndarray  # tread circumferential deflection relative to the belt
    v_t: jnp.ndarray  # tread material velocity along the road
    z_t: jnp.ndarray  # tread (contact surface) height
    vz_t: jnp.ndarray
    s: jnp.ndarray  # bristle deflection of the road contact


class RimMotion(NamedTuple):
    """What the rig imposes on the rim at this instant.

    `torque` (N m, about +y: positive drives) acts on the rim; `spin` (rad/s), when not
    None, is the rim's prescribed spin (a slip-ratio test), replacing the state's `w_r`.
    """

    x: jnp.ndarray  # m, forward position
    vx: jnp.ndarray  # m/s (constant forward speed in both rigs)
    z: jnp.ndarray  # m
    vz: jnp.ndarray  # m/s
    torque: jnp.ndarray | float = 0.0  # N m, on the rim
    spin: jnp.ndarray | None = None  # rad/s, prescribed rim spin (None: free, a state)


class TyreForces(NamedTuple):
    """Forces of one instant (N, N m). `fx_rim`, `fz_rim`: the tyre's force on the rim."""

    fx_rim: jnp.ndarray
    fz_rim: jnp.ndarray
    m_rim: jnp.ndarray
    f_vr: jnp.ndarray
    f_cr: jnp.ndarray
    f_n: jnp.ndarray
    f_t: jnp.ndarray
    tan_beta: jnp.ndarray
    u_dot: jnp.ndarray
    s_dot: jnp.ndarray
    pen: jnp.ndarray
    r_l: jnp.ndarray  # m, loaded radius: ring centre to contact surface (the moment arm)
    w_rim: jnp.ndarray  # rad/s, the rim's spin (the state's, or the rig's where prescribed)


def loaded_radius(p: TyreParams, y: TyreState):
    r"""The ring's loaded radius $r_l = z_b - z_t$ (m): the moment arm of the contact forces."""
    return y.z_b - y.z_t


def slip_ratio(r_eff, w_rim, vx):
    r"""$\kappa = (r_{eff}\,\omega_r - V) / V$ (SAE J670), 0 where the wheel stands."""
    moving = jnp.abs(vx) > 1e-9
    return jnp.where(moving, (r_eff * w_rim - vx) / jnp.where(moving, vx, 1.0), 0.0)


def relaxation_length_contact(p: TyreParams):
    r"""The contact's own relaxation length $\sigma_c = C_{F\kappa} / k_t$ (m), $k_t = k_c / 3$."""
    return p.c_fk / (TANGENTIAL_RATIO * p.k_contact)


def relaxation_length(p: TyreParams, y: TyreState | None = None):
    r"""MF-Swift's $\sigma_\kappa = C_{F\kappa} / C_x$ (m): the slip stiffness over the longitudinal
    stiffness from the rim (spin held) to the road, springs in series,
    $1/C_x = 1/k_x + r_{eff} r_l / k_\theta + 1/k_{cr} + 1/k_t$ (RRT8/7: no $k_\theta$ term;
    pass `p` with the configuration applied, and the state for $r_l$, default $r_{eff}$)."""
    r_l = p.r_eff if y is None else loaded_radius(p, y)
    twist = jnp.where(p.k_theta > 0, p.r_eff * r_l / jnp.where(p.k_theta > 0, p.k_theta, 1.0), 0.0)
    compliance = 1.0 / p.k_x + twist + 1.0 / p.k_cr + 1.0 / (TANGENTIAL_RATIO * p.k_contact)
    return p.c_fk * compliance


def tyre_forces(p: TyreParams, y: TyreState, rim: RimMotion, road) -> TyreForces:
    """All internal and contact forces of the tyre (see the module docstring)."""
    fx = p.k_x * y.dx + p.c_x * y.vdx
    dz, vdz = y.z_b - rim.z, y.vz_b - rim.vz
    fz = p.k_z * dz + p.c_z * vdz
    w_rim = y.w_r if rim.spin is None else rim.spin
    m = p.k_theta * y.phi + p.c_theta * (y.w_b - w_rim)

    e = p.r_free - (y.z_b - y.z_t)
    e_dot = y.vz_t - y.vz_b
    f_vr = p.k_vr * e + p.c_vr * e_dot
    vx_b = rim.vx + y.vdx
    u_dot = y.v_t - (vx_b - p.r_eff * y.w_b)
    f_cr = p.k_cr * y.u + p.c_cr * u_dot

    w, tan_beta, dwdx = road(rim.x + y.dx)
    pen = w - y.z_t
    pen_dot = dwdx * vx_b - y.vz_t
    in_contact = pen > 0.0
    f_n = jnp.where(in_contact, jnp.maximum(p.k_contact * pen + p.c_contact * pen_dot, 0.0), 0.0)
    k_t = TANGENTIAL_RATIO * p.k_contact
    f_lim = p.mu * f_n
    # `where`, not just the clip: at s = 0 with no contact the clip's limits meet and
    # its derivative (a tie of min/max) would be 1/4, a spurious stiffness in `modes`
    f_t = jnp.where(in_contact, -jnp.clip(k_t * y.s, -f_lim, f_lim), 0.0)
    excess = jnp.maximum(jnp.abs(y.s) - f_lim / k_t, 0.0)
    renewal = jnp.abs(vx_b) / relaxation_length_contact(p)  # 1/s: fresh rubber enters the patch
    s_dot = y.v_t - renewal * y.s - jnp.sign(y.s) * excess / TAU_SLIDE
    return TyreForces(fx, fz, m, f_vr, f_cr, f_n, f_t, tan_beta, u_dot, s_dot, pen,
                      loaded_radius(p, y), w_rim + jnp.zeros_like(fx))


def tyre_rhs(p: TyreParams, cfg: Couplings, y: TyreState, rim: RimMotion, road):
    """Time derivative of the tyre state, and its forces.

    `p` must already have `cfg.apply` applied. Returns `(dy, forces)`.
    """
    rigid = ROTATION in cfg.rigid
    if rim.spin is not None and rigid:  # rim and ring turn as one at the rig's spin
        y = y._replace(w_b=rim.spin + jnp.zeros_like(y.w_b))
    f = tyre_forces(p, y, rim, road)
    cos_b = jnp.reciprocal(jnp.sqrt(1.0 + f.tan_beta**2))
    sin_b = f.tan_beta * cos_b
    f_net_n = f.f_n - f.f_vr  # along the road normal, on the tread
    a_t = (-f_net_n * sin_b + f.f_t * cos_b - f.f_cr) / p.m_tread
    az_t = (f_net_n * cos_b + f.f_t * sin_b) / p.m_tread - G
    a_dx = (-f.fx_rim + f.f_cr - f.f_vr * sin_b) / p.m_ring
    az_b = (-f.fz_rim + f.f_vr * cos_b) / p.m_ring - G
    ring_moment = -f.m_rim - f.r_l * f.f_cr
    prescribed = rim.spin is not None
    zero = jnp.zeros_like(y.phi)
    if rigid:
        dw = (ring_moment + rim.torque) / (p.i_ring + p.i_rim)  # m_rim is zero here: k, c removed
        dw_r, dw_b, dphi = (zero, zero, zero) if prescribed else (dw, dw, zero)
    else:
        dw_b = ring_moment / p.i_ring
        dw_r = zero if prescribed else (f.m_rim + rim.torque) / p.i_rim
        dphi = y.w_b - f.w_rim
    dy = TyreState(
        dx=y.vdx, vdx=a_dx, z_b=y.vz_b, vz_b=az_b, w_r=dw_r, w_b=dw_b, phi=dphi,
        u=f.u_dot, v_t=a_t, z_t=y.vz_t, vz_t=az_t, s=f.s_dot,
    )
    return dy, f


def static_state(p: TyreParams, load, speed, z_road=0.0) -> tuple[TyreState, jnp.ndarray]:
    r"""Exact static equilibrium on a flat road at height `z_road` under `load`.

    `load` (N) is the tyre's vertical force on the rim, $F_z$. Returns the tyre
    state (free rolling at `speed` m/s: $\omega = V / r_{eff}$) and the rim height.

    Vertical balance, top down: $F_z = k_z \Delta z$; $F_{vr} = F_z + m_b g$;
    $F_n = F_{vr} + m_t g$, so the deflection of the axle is
    $\delta = F_z/k_z + (F_z + m_b g)/k_{vr} + (F_z + (m_b + m_t) g)/k_c$.
    """
    dtype = jnp.result_type(p.k_z, load, float)  # float64, or float32 where every input is (a float32 search)
    load = jnp.asarray(load, dtype=dtype)
    f_vr = load + p.m_ring * G
    f_n = f_vr + p.m_tread * G
    z_t = z_road - f_n / p.k_contact
    z_b = z_t + p.r_free - f_vr / p.k_vr
    z_r = z_b - load / p.k_z
    w = jnp.asarray(speed, dtype=dtype) / p.r_eff
    zero = jnp.zeros_like(load)
    y = TyreState(
        dx=zero, vdx=zero, z_b=z_b, vz_b=zero, w_r=w + zero, w_b=w + zero, phi=zero,
        u=zero, v_t=zero, z_t=z_t, vz_t=zero, s=zero,
    )
    return y, z_r


def static_deflection(p: TyreParams, load):
    """Axle travel from touching the road unloaded to carrying `load` (m): the series springs."""
    return load / p.k_z + (load + p.m_ring * G) / p.k_vr + (load + (p.m_ring + p.m_tread) * G) / p.k_contact


def tyre_energy(p: TyreParams, y: TyreState, rim: RimMotion, road):
    """Mechanical energy (J) of the tyre for the undamped, frictionless model.

    Kinetic (ring translation relative to the rim frame is added to the rim's velocity),
    spring, contact and gravity potential. The bristle is excluded (frictionless: mu = 0).
    """
    vx_b = rim.vx + y.vdx
    kin = 0.5 * p.m_ring * (vx_b**2 + y.vz_b**2) + 0.5 * p.i_ring * y.w_b**2
    kin += 0.5 * p.i_rim * y.w_r**2 + 0.5 * p.m_tread * (y.v_t**2 + y.vz_t**2)
    e = p.r_free - (y.z_b - y.z_t)
    pot = 0.5 * (p.k_x * y.dx**2 + p.k_z * (y.z_b - rim.z) ** 2 + p.k_theta * y.phi**2)
    pot += 0.5 * (p.k_vr * e**2 + p.k_cr * y.u**2)
    w, _, _ = road(rim.x + y.dx)
    pen = jnp.maximum(w - y.z_t, 0.0)
    pot += 0.5 * p.k_contact * pen**2
    pot += G * (p.m_ring * y.z_b + p.m_tread * y.z_t)
    return kin + pot
