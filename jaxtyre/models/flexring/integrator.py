r"""Time integration of the flexible ring on the fixed-axle and quarter-car rigs.

The flexible ring is not integrated with diffrax: its friction is an implicit update
once per step (seed 002 Eq. 2), which a Runge-Kutta stage structure would evaluate at
stage times that are not steps. Two schemes, both with one evaluation of the tyre's forces a
step (`"imex"`: of its explicit part, and two of the extension's), and the block tips updated implicitly after each drift (`SCHEMES`; their measured
convergence, slower than second order once contact, friction and the dampers' half-step velocity
enter: `docs/results/flexring_schemes.md`):

- **`"imex"`** (the default): the belt's extension beyond its prestress (the stiff,
  4 kHz, belt-wide mode that alone limits an explicit step; `models.flexring_extension`) by
  the trapezoidal rule, everything else by velocity Verlet: with $a^E$ the explicit forces'
  acceleration and $a^I$ the extension's,

  $$\dot q^{+} = \dot q_n + \tfrac{h}{2} a^E_n,\quad
  q_{n+1} = q_n + h\dot q^{+} + \tfrac{h^2}{4}(a^I_0 + a^I_1),\quad
  \dot q^{-} = \dot q^{+} + \tfrac{h}{2}(a^I_0 + a^I_1),$$
  $$a^E_{n+1} = M^{-1} Q^E(q_{n+1}, \dot q_n + \tfrac{h}{2}(a^E_n + a^I_0), x^\mathrm{tip}_n),\quad
  \dot q_{n+1} = \dot q^{-} + \tfrac{h}{2} a^E_{n+1},$$

  $a^I_0 = a^I(q_n, \dot q^{+})$, and $a^I_1 = a^I(q_{n+1}, \dot q^{-})$ linearised once about the
  explicit guess ($a^I_1 = a^I_0$; one linear solve, `flexring_extension.extension_solve`). The
  explicit dampers see the half-step velocity of the whole acceleration, as in Verlet (with
  $\dot q^{-}$ instead, which lags by $\tfrac{h}{2}a^E$, and $a^E$ balances the extension's
  large forces, the error was of first order: 8 N in Fx at 5e-5 s against Verlet's 1 N).
  The step is limited by the explicit part's fastest mode (`flexring_static.longest_step`).
- **`"verlet"`**: velocity Verlet on everything (kick-drift-kick), the dampers evaluated
  with the half-step velocity:

  $$\dot q_{n+\frac12} = \dot q_n + \tfrac{\Delta t}{2} a_n,\quad
  q_{n+1} = q_n + \Delta t\,\dot q_{n+\frac12},\quad
  a_{n+1} = M^{-1} Q(q_{n+1}, \dot q_{n+\frac12}, x^\mathrm{tip}_n),\quad
  \dot q_{n+1} = \dot q_{n+\frac12} + \tfrac{\Delta t}{2} a_{n+1}.$$

Prescribed coordinates (the rim's $x$, its $z$ on the fixed axle, and its spin on a rig with
`spin_prescribed`) keep their velocity; the extension acts on the belt's nodes only.
The loop is two nested `jax.lax.scan`s (steps within an output sample, samples), compiled
once per shape.

The rigs match `jaxtyre.rigs`: the rim moves forward at a constant speed; on the fixed
axle its height is held where the static load is carried on the flat lead-in, and it
spins freely; on the quarter car the rim (the unsprung mass less the belt) and the body
move vertically on the suspension $F_s = m_s g + k_s(\Delta z_r - \Delta z_s) + c_s(\dot z_r - \dot z_s)$.
The start is the static shape at the rolling speed's spin ($\Omega = V/R$), its nodes
moving along the stationary deformed contour, $\dot X_i = V e_x - \Omega\,(X_{i+1} - X_{i-1})/(2\Delta\varphi)$.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ...rigs import suspension_energy, suspension_force
from ...trace import MAX_FORCE, Trace, sample_times
from .equations import (
    BODY_Z,
    RIM_THETA,
    RIM_X,
    RIM_Z,
    G,
    WindowTips,
    from_soa,
    gravity_mask,
    masses,
    n_coords,
    nodes,
    potential,
    strains,
    to_soa,
    tyre_forces_window,
    window_tips,
)
from .extension import extension_forces, extension_solve, green
from .params import FlexRingParams

STEP_SAFETY = 0.8  # of the longest stable step at the static state (the contact stiffens at the obstacle)
SCHEMES = ("imex", "verlet")  # the module docstring's; the first is the default
SCHEME_KINDS = {  # what summaries say of each
    "imex": "IMEX: velocity Verlet, the belt's extension by the trapezoidal rule, implicit friction",
    "verlet": "velocity Verlet + implicit friction",
}


def check_scheme(scheme: str) -> str:
    if scheme not in SCHEMES:
        raise ValueError(f"scheme = {scheme!r} must be one of {', '.join(SCHEMES)}")
    return scheme


class RigSpec(NamedTuple):
    """What the integrator needs to know of the rig (all floats, SI)."""

    quarter_car: bool
    speed: float  # m/s
    m_rim: float  # kg (quarter car: unsprung mass less the belt)
    m_body: float  # kg (quarter car)
    k_susp: float
    c_susp: float
    spin_prescribed: bool = False  # the rim's spin keeps its initial velocity (a slip-ratio rig)


class FlexRig(eqx.Module):
    """The rig as pytree leaves (SI): what `RigSpec` holds, plus the load and the start.

    `quarter_car` is static (it selects the equations); everything else may be traced, so
    a speed or a suspension sweeps under `jax.vmap`.
    """

    quarter_car: bool = eqx.field(static=True)
    speed: float  # m/s
    m_rim: float  # kg
    m_body: float  # kg
    k_susp: float  # N/m
    c_susp: float  # N s/m
    load: float  # N, static load on the rim (fixed axle: the test's; quarter car: (m_rim + m_body) g)
    x_start: float  # m, rim position at t = 0
    z_road0: float  # m, road height there
    spin_prescribed: bool = eqx.field(static=True, default=False)  # rim spin held at its initial value


class FlexState(NamedTuple):
    """The integrator's state; `q`, `qd`, `a`, `Q` in the `to_soa` layout (all node x, all node z, the rim)."""

    q: jnp.ndarray
    qd: jnp.ndarray
    a: jnp.ndarray
    x_tip: WindowTips  # the contact window's block tips and its start
    Q: jnp.ndarray  # the tyre's generalised forces at q
    f_road: jnp.ndarray  # N, sum of the block normal forces at q
    work: jnp.ndarray  # J, work done on the tyre by the prescribed axle motion


def free_mask(p: FlexRingParams, rig: RigSpec):
    m = jnp.ones(n_coords(p)).at[RIM_X].set(0.0)
    if not rig.quarter_car:
        m = m.at[RIM_Z].set(0.0).at[BODY_Z].set(0.0)
    if getattr(rig, "spin_prescribed", False):  # slip-ratio rig: the rim turns at its initial spin
        m = m.at[RIM_THETA].set(0.0)
    return m


def external_forces(p: FlexRingParams, rig: RigSpec, q, qd, q0):
    """Gravity and the suspension on the rim and body (N), by coordinate."""
    m = masses(p, rig.m_rim, rig.m_body)
    f = -G * m * gravity_mask(p)
    if rig.quarter_car:
        rel = (q[RIM_Z] - q0[RIM_Z]) - (q[BODY_Z] - q0[BODY_Z])
        fs = suspension_force(rig.m_body, rig.k_susp, rig.c_susp, rel, qd[RIM_Z] - qd[BODY_Z])
        f = f.at[RIM_Z].add(-fs).at[BODY_Z].add(fs)
    return f


def rolling_start(p: FlexRingParams, q_static, speed: float, spin: float):
    """Velocities of the steady rolling start from the static shape (see the module docstring)."""
    X = nodes(p, q_static)
    dX = -spin * (jnp.roll(X, -1, axis=0) - jnp.roll(X, 1, axis=0)) / (2.0 * p.dphi)
    dX = dX.at[:, 0].add(speed)
    qd = jnp.zeros(n_coords(p)).at[: 2 * p.n_seg].set(dX.reshape(-1))
    return qd.at[RIM_X].set(speed).at[RIM_THETA].set(spin)


rolling_start_jit = jax.jit(rolling_start)  # at build time: one compilation instead of an op-by-op run


class FlexOutput(NamedTuple):
    Fx: jnp.ndarray  # N, tyre on rim, + forward
    Fz: jnp.ndarray  # N, tyre on rim, + up
    Fz_road: jnp.ndarray  # N, sum of the block normal forces
    z_rim: jnp.ndarray
    az_rim: jnp.ndarray
    z_body: jnp.ndarray
    az_body: jnp.ndarray
    x_rim: jnp.ndarray
    energy: jnp.ndarray  # J, mechanical energy less the axle's work (constant when undamped, frictionless); NaN unless asked for


def energy(p: FlexRingParams, rig: RigSpec, road, q, qd, q0):
    """Kinetic + potential (springs, pressure, contact, gravity, suspension spring) energy (J)."""
    m = masses(p, rig.m_rim, rig.m_body)
    e = 0.5 * jnp.sum(m * qd * qd * free_mask(p, rig)) + potential(p, road, q)
    e += G * jnp.sum(m * q * gravity_mask(p) * free_mask(p, rig))
    if rig.quarter_car:
        rel = (q[RIM_Z] - q0[RIM_Z]) - (q[BODY_Z] - q0[BODY_Z])
        e += suspension_energy(rig.m_body, rig.k_susp, rel)
    return e


def make_flex_simulator(p: FlexRingParams, rig: RigSpec, duration: float, sample_rate: float, dt: float,
                        return_states: bool = False, scheme: str = SCHEMES[0], with_energy: bool = False):
    """`run(p, road, q0, qd0) -> (outputs per sample, [states])`, jit-able; `scheme` one of `SCHEMES`.

    `dt` must divide the output interval (it is rounded down to do so). `with_energy`: fill
    `FlexOutput.energy` (else NaN): the energy of every segment and block at every sample and the
    axle's work at every step, 25 more XLA kernels a sample and 5 more a step (79 instead of 74;
    the model interface's solve never computed it: XLA dropped what its `Trace` does not return).
    """
    imex = check_scheme(scheme) == "imex"
    ts = np.asarray(sample_times(duration, sample_rate))
    interval = float(ts[1] - ts[0])
    k = max(1, int(math.ceil(interval / dt - 1e-9)))
    h = interval / k
    n = n_coords(p)

    def run(p, road, q0, qd0, rig_data=None):
        rig_ = rig if rig_data is None else rig_data  # leaves (speed, masses, suspension) at call time
        # the state is in the `to_soa` layout (all node x, all node z, the rim): the forces' own
        M = to_soa(p, masses(p, rig_.m_rim, rig_.m_body))
        free = to_soa(p, free_mask(p, rig_))
        q0s, qd0s = to_soa(p, q0), to_soa(p, qd0)

        nodes_only = jnp.zeros(4, q0s.dtype)
        G = green(p, 0.25 * h * h * p.k_ext + 0.5 * h * p.c_ext) if imex else None  # loop-invariant

        def accel(q, qd, x_tip):  # imex: the explicit part
            f = tyre_forces_window(p, road, q, qd, x_tip, h, extension=not imex)
            # external_forces reads only the rim and body coordinates, which to_soa leaves in place
            total = f.Q + to_soa(p, external_forces(p, rig_, q, qd, q0s))
            return free * total / M, f

        x_tip0 = window_tips(p, q0[RIM_THETA], strains(p, road, q0).x_tip)
        a0, f0 = accel(q0s, qd0s, x_tip0)

        def drift(s: FlexState):
            """(q_{n+1}, the explicit dampers' velocity, the velocity before the last kick); the module docstring."""
            qd_h = s.qd + 0.5 * h * s.a
            if not imex:
                return s.q + h * qd_h, qd_h, qd_h
            pad = lambda a: jnp.concatenate([a, nodes_only])  # noqa: E731  (on the nodes only)
            m = p.m_node
            a0 = extension_forces(p, s.q, qd_h)[0] / m
            # a^I_1 linearised about the explicit guess a^I_1 = a^I_0 (B from the segments there)
            e1, t = extension_forces(p, s.q + h * qd_h + 0.5 * h * h * pad(a0), qd_h + h * pad(a0))
            a1 = a0 + extension_solve(p, t, e1 / m - a0, G)
            a0, a1 = pad(a0), pad(a1)
            return s.q + h * qd_h + 0.25 * h * h * (a0 + a1), qd_h + 0.5 * h * a0, qd_h + 0.5 * h * (a0 + a1)

        def step(s: FlexState, _):
            q1, qd_h, qd_m = drift(s)
            a1, f = accel(q1, qd_h, s.x_tip)
            qd1 = qd_m + 0.5 * h * a1
            # the axle's work on the tyre: the prescribed coordinates move against -Q (trapezoid rule)
            work = s.work - 0.5 * h * jnp.sum((1.0 - free) * qd_h * (s.Q + f.Q))
            return FlexState(q1, qd1, a1, f.x_tip, f.Q, jnp.sum(f.f_n), work), None

        def sample(s: FlexState, _):
            s, _ = jax.lax.scan(step, s, None, length=k)
            q = from_soa(p, s.q)
            out = FlexOutput(
                Fx=s.Q[RIM_X], Fz=s.Q[RIM_Z], Fz_road=s.f_road,
                z_rim=s.q[RIM_Z], az_rim=s.a[RIM_Z], z_body=s.q[BODY_Z], az_body=s.a[BODY_Z],
                x_rim=s.q[RIM_X],
                energy=energy(p, rig_, road, q, from_soa(p, s.qd), q0) - s.work if with_energy else jnp.full((), jnp.nan, q.dtype),
            )
            return s, (out, q) if return_states else (out, None)

        s0 = FlexState(q0s, qd0s, a0, f0.x_tip, f0.Q, jnp.sum(f0.f_n), jnp.zeros(()))
        out0 = FlexOutput(f0.Q[RIM_X], f0.Q[RIM_Z], jnp.sum(f0.f_n), q0[RIM_Z], a0[RIM_Z], q0[BODY_Z], a0[BODY_Z],
                          q0[RIM_X], energy(p, rig_, road, q0, qd0, q0) if with_energy else jnp.full((), jnp.nan, q0.dtype))
        _, (outs, qs) = jax.lax.scan(sample, s0, None, length=len(ts) - 1)
        outs = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([jnp.atleast_1d(a), b]), out0, outs)
        if return_states:
            qs = jnp.concatenate([q0[None], qs])
        return outs, qs

    run.steps_per_sample = k
    run.dt = h
    run.scheme = scheme
    run.n_coords = n
    return run


def to_trace(outs: FlexOutput, ts, q0) -> Trace:
    ok = jnp.all(jnp.isfinite(outs.Fx)) & jnp.all(jnp.abs(outs.Fx) < MAX_FORCE) & jnp.all(jnp.abs(outs.Fz) < MAX_FORCE)
    return Trace(jnp.asarray(ts), outs.x_rim - outs.x_rim[0], outs.Fx, outs.Fz, outs.Fz_road,
                 outs.z_rim - q0[RIM_Z], outs.az_rim, outs.z_body - q0[BODY_Z], outs.az_body, ok)


def stable_step(limit: float, sample_rate: float) -> float:
    """Longest step (s) below STEP_SAFETY x `limit` (the linear stability limit, `longest_step`'s for the
    scheme) that divides the output interval."""
    interval = 1.0 / sample_rate
    k = max(1, math.ceil(interval / (STEP_SAFETY * limit)))
    return interval / k
