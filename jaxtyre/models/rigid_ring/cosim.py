r"""Co-simulation: the rigid ring as a tyre subroutine that a host vehicle model calls every step.

A multibody vehicle model owns the wheel: it integrates the wheel centre's motion and (if it
wants) the wheel's spin, and asks the tyre, once per coupling step, for the forces and moments
at the wheel centre. This module is that tyre, in the manner of MSC.ADAMS's `TIRSUB`
(Blundell & Harty, *Multibody Systems Approach to Vehicle Dynamics*, section 5.7):

```python
import jaxtyre as jt
from jaxtyre import cosim
p = jt.tyre("frey_ps2", 5778.0)
state = cosim.init(p, load=5778.0, speed=10 / 3.6)            # static, free-rolling start
out0 = cosim.outputs(state, road)                              # F at t = 0 (Fz = load)
stepper = cosim.make_stepper(dt=5e-4)                          # jitted, compiled once per shape
k = state.kinematics                                           # the wheel centre at t = 0
for n in range(steps):
    k = cosim.Kinematics(x=..., z=..., vx=..., vz=..., spin=...)   # the host's wheel centre at t + dt
    out, state = stepper(state, k, road)                       # forces at t + dt
```

`road` is an `jaxtyre.road.EffectiveRoad` (the two-cam filter's table: `road.envelope(profile,
p.a_e, p.b_e, p.c_e, p.l_s)`), or `None` for a flat road at height 0.

## The step

`step(state, kinematics, dt, road)` advances the tyre's internal state (ring, tread mass,
bristle; the rim's spin where the host leaves it free) from the state's time $t$ to $t + dt$.
`kinematics` is the wheel centre at $t + dt$; the state remembers the one at $t$ (the previous
call's, or `init`'s), and in between the rim moves by **linear interpolation** of each input
(position, velocity, spin, spin rate, torque) over the step. The integration is the project's
fixed-step Tsit5 (`diffrax.Tsit5`'s step in a `fori_loop`) in $n = \lceil dt / h_{max} \rceil$
equal substeps, $h_{max}$ = `max_substep` (default 1e-4 s, the project's step; `stable_substep`
gives the tyre's own limit). The outputs are those at $t + dt$. `dt` may be a JAX value (a leaf:
one compilation serves every coupling step; $n$ is then computed in the graph, a while loop that
forward mode and `vmap` take but reverse mode does not); `substeps=` (an int) fixes $n$ instead,
a static loop that reverse mode differentiates.

So a host that integrates first (explicit, force held over its step) calls `step` with its new
wheel-centre state and receives the force it holds over its next step: the coupling error is
first order in `dt` (measured in `tests/test_cosim.py`: the outside quarter car against the
built-in one). `start=` replaces the remembered kinematics at $t$ (a host that extrapolates, or
one that jumps).

**Spin.** With `kinematics.spin` given (rad/s), the rim's spin is the host's (its wheel is a
body of the host); the host integrates it with the moment `My` and the rim's inertia `i_rim`
(RRT8/RRT7, whose ring turns with the rim: `My` already holds the ring's inertia torque
$-I_{ring}\,\dot\omega$, from `spin_rate`). With `spin=None` the rim spins freely inside the
tyre (its own state, driven by `torque`, N m), as on the project's rigs; `init(...,
prescribed_spin=True)` starts the remembered kinematics with a spin so both calls keep one
pytree structure (no second compilation).

**What the host owns.** The wheel-centre forces are the tyre's forces on the rim (the sidewall
springs and dampers); the ring and the tread mass are inside the tyre model, so the host's
wheel carries the rim's mass only: the unsprung mass less `m_ring + m_tread` (as
`rigs.QuarterCar.rim_mass`), and its own weight (`Fz` holds none of it).

## The outputs and the TIRSUB contract (Blundell & Harty 5.7), in ISO 8855

TIRSUB returns three forces and three torques, `FSAE(3)` and `TSAE(3)`, in the SAE tyre axes
(x forward, y right, z down), at the contact patch, and is passed the contact's slip ratio,
slip angle, camber, normal deflection and its rate, and the longitudinal sliding velocity;
ADAMS moves the forces to the wheel centre itself. This tyre returns them **at the wheel centre,
in ISO 8855** (x forward, y left, z up: the SAE axes turned by 180 degrees about x), so

$$F_x = F_{SAE,1},\; F_y = -F_{SAE,2},\; F_z = -F_{SAE,3},\qquad
  M_x = T_{SAE,1},\; M_y = -T_{SAE,2},\; M_z = -T_{SAE,3}$$

(`Outputs.fsae()` and `Outputs.tsae()` give the SAE vectors back).

| TIRSUB | `Outputs` field | ISO 8855 meaning here |
|---|---|---|
| `FSAE(1)` longitudinal force | `Fx` | N, tyre on rim, + forward (a cleat: - then +) |
| `FSAE(2)` lateral force | `Fy` | N, 0 (an in-plane model) |
| `FSAE(3)` normal force | `Fz` | N, tyre on rim, + up: the wheel load (= `load` at rest; `FSAE(3)` = -`Fz` < 0) |
| `TSAE(1)` overturning moment | `Mx` | N m, 0 |
| `TSAE(2)` rolling resistance moment | `My` | N m, on the rim about +y (+ turns a forward-rolling wheel faster) |
| `TSAE(3)` aligning moment | `Mz` | N m, 0 |
| (i) longitudinal slip ratio | `slip_ratio` | $\kappa = (r_{eff}\,\omega - V_x)/V_x$, + driving (SAE J670 has the same sign); 0 at $V_x = 0$ |
| (ii) lateral slip angle | `slip_angle` | rad, 0 |
| (iii) camber angle | `camber` | rad, 0 |
| (iv) normal deflection into the road | `deflection` | m, $r_{free} - (z - w(x_c))$: the unloaded tyre's overlap with the effective road under the contact point; < 0 clear of the road |
| (v) normal velocity of penetration | `deflection_rate` | m/s, its rate, $w'(x_c)\,\dot x_c - \dot z$ |
| (vi) longitudinal sliding velocity | `sliding_velocity` | m/s, $V_x - r_{eff}\,\omega$: the rolling wheel's contact point relative to the road ($\kappa = -V_{sx}/V_x$) |

Besides: `Fz_road` and `Fx_road` (N), the road's normal and friction force on the tread (at the
patch, along the effective road), `spin` (rad/s, the rim's spin: the host's, or the tyre's own
when free), `t` (s).

## Pure, jit-able, vmappable

`init`, `step` and `outputs` are pure functions of pytrees: the parameters, the tyre state and
the kinematics are leaves (`eqx.Module`s), the couplings and `max_substep` static fields. So
`make_stepper(dt)` (a `jax.jit` of `step`) compiles once per shape and structure, and
`make_stepper(dt, wheels=True)` maps it over a leading wheel axis of the state and the
kinematics (one road shared): many wheels in one call.

**Hosts outside JAX** (NumPy, an FMU) call [`HostTyre`][]: the same `step` behind one
float64 vector of state, Python numbers in and NumPy numbers out, which crosses the JIT
boundary with a few arrays instead of some hundred leaves (a tenth of the dispatch time).
`jaxtyre.fmu` wraps it as an FMI 2.0 co-simulation FMU.

**Measured** (`tests/test_cosim.py`; frey_ps2, quarter car at 20 km/h over the 9.5 x 19 mm
cleat, 0.4 s): a NumPy quarter car (semi-implicit Euler, force held over its step) against
the built-in one, largest differences over the run 2.35 N in Fz and 0.104 m/s^2 in the axle's
acceleration at a coupling step of 1e-4 s, 11.9 N and 0.53 m/s^2 at 5e-4 s (ranges 2.8 kN and
48 m/s^2): first order in the step. With the wheel centre held (a fixed axle) there is no
coupling error: the FMU reproduces `jaxtyre simulate` to 2e-10 N.
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from .equations import MODELS, ROTATION, Couplings, RimMotion, TyreState, slip_ratio, static_state, tyre_rhs
from .params import TyreParams
from .simulate import DEFAULT_DT
from .step import STABLE_LAMBDA_DT, fastest_rate

__all__ = ["CosimState", "HostTyre", "Kinematics", "Outputs", "init", "make_stepper", "outputs", "stable_substep",
           "step"]


def _real(v):
    """A float64 array for a number (JAX values, tracers and None pass through)."""
    if v is None or isinstance(v, jax.Array):
        return v
    return np.asarray(v, dtype=np.float64)


class Kinematics(eqx.Module):
    """The wheel centre as the host sees it at one instant (ISO 8855; SI units).

    `x` (m) forward position along the road, `z` (m) height (road datum), `vx`, `vz` (m/s)
    their rates; `spin` (rad/s, about +y: > 0 rolling forward) the rim's spin or None (the rim
    spins freely inside the tyre), `spin_rate` (rad/s^2) its rate; `torque` (N m, + driving)
    a torque on the rim, used only when the spin is free.
    """

    x: jax.Array = eqx.field(converter=_real)
    z: jax.Array = eqx.field(converter=_real)
    vx: jax.Array = eqx.field(converter=_real)
    vz: jax.Array = eqx.field(converter=_real)
    spin: jax.Array | None = eqx.field(converter=_real, default=None)
    spin_rate: jax.Array = eqx.field(converter=_real, default=0.0)
    torque: jax.Array = eqx.field(converter=_real, default=0.0)


class CosimState(eqx.Module):
    """The tyre between two calls: parameters (couplings applied), its state, the wheel centre
    it last saw and the time (s). `couplings` and `max_substep` (s) are static."""

    params: TyreParams
    tyre: TyreState
    kinematics: Kinematics
    t: jax.Array
    couplings: Couplings = eqx.field(static=True)
    max_substep: float = eqx.field(static=True, default=DEFAULT_DT)


class Outputs(eqx.Module):
    """Forces and moments at the wheel centre (ISO 8855) and the TIRSUB contact variables
    (see the module docstring for names, units and signs)."""

    Fx: jax.Array
    Fy: jax.Array
    Fz: jax.Array
    Mx: jax.Array
    My: jax.Array
    Mz: jax.Array
    slip_ratio: jax.Array
    slip_angle: jax.Array
    camber: jax.Array
    deflection: jax.Array
    deflection_rate: jax.Array
    sliding_velocity: jax.Array
    Fz_road: jax.Array
    Fx_road: jax.Array
    spin: jax.Array
    t: jax.Array

    def fsae(self) -> jax.Array:
        """TIRSUB's `FSAE`: the forces in SAE axes (x forward, y right, z down), N, last axis 3."""
        return jnp.stack([self.Fx, -self.Fy, -self.Fz], axis=-1)

    def tsae(self) -> jax.Array:
        """TIRSUB's `TSAE`: the moments in SAE axes, N m, last axis 3."""
        return jnp.stack([self.Mx, -self.My, -self.Mz], axis=-1)

    def as_dict(self) -> dict:
        """The fields by name (NumPy arrays)."""
        return {k: np.asarray(getattr(self, k)) for k in self.__dataclass_fields__}


def _couplings(model) -> Couplings:
    if isinstance(model, Couplings):
        return model
    if model not in MODELS:
        raise ValueError(f"model = {model!r} is unknown to the co-simulation interface: choose one of "
                         f"{', '.join(MODELS)} (the rigid ring)")
    return MODELS[model]


def init(params: TyreParams, load, speed, *, model="rrt10", x=0.0, z_road=0.0,
         prescribed_spin: bool = False, max_substep: float = DEFAULT_DT) -> CosimState:
    r"""The tyre at rest in its static, free-rolling equilibrium on a flat road at `z_road` (m).

    `load` (N): the wheel load $F_z$ the rim carries (on a quarter car: body and rim weight,
    $(m_{body} + m_{rim}) g$ with the rim's mass as `rigs.QuarterCar.rim_mass`); `speed` (m/s):
    forward speed, the spin $V / r_{eff}$; `x` (m): the wheel centre's position on the road;
    `model`: "rrt10", "rrt8", "rrt7" or a `Couplings`. The wheel centre's static height is
    `state.kinematics.z` (m). `prescribed_spin`: the remembered kinematics carry a spin (the
    host will prescribe it), else None (free). `max_substep` (s): the longest internal step.
    Pure: vmap it over loads, speeds or parameter sets.
    """
    cfg = _couplings(model)
    if not (isinstance(max_substep, (int, float)) and max_substep > 0 and math.isfinite(max_substep)):
        raise ValueError(f"max_substep = {max_substep!r} must be a finite number of seconds > 0")
    # every leaf a float64 array (no weak-typed Python floats): the stepper's first call and
    # the later ones (which see the arrays it returned) then share one compilation
    p = jax.tree.map(lambda v: jnp.asarray(v, dtype=jnp.float64), cfg.apply(params))
    y, z_r = static_state(p, load, speed, z_road)
    y = jax.tree.map(lambda v: jnp.asarray(v, dtype=jnp.float64), y)
    zero = jnp.zeros_like(z_r)
    v = jnp.asarray(speed, dtype=float) + zero
    spin = v / p.r_eff if prescribed_spin else None
    kin = Kinematics(jnp.asarray(x, dtype=float) + zero, z_r, v, zero, spin, zero, zero)
    return CosimState(p, y, kin, zero, cfg, float(max_substep))


def stable_substep(params: TyreParams, load: float, model="rrt10") -> float:
    r"""The longest internal step (s) Tsit5 survives for this tyre at `load` (N), with the
    project's margin: $2.5 / |\lambda|_{max}$ of the linearised tyre (`scenario.fastest_rate`).
    Concrete parameters only (not under jit)."""
    return STABLE_LAMBDA_DT / fastest_rate(params, _couplings(model), float(load))


def _flat(x):
    z = jnp.zeros_like(x)
    return z, z, z


def _road_fn(road):
    return _flat if road is None else road


def _check_dt(dt) -> None:
    """A concrete `dt` must be a finite number > 0 (a traced one is the caller's business)."""
    try:
        d = float(np.asarray(dt))
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return
    if not (d > 0 and math.isfinite(d)):
        raise ValueError(f"dt = {d!r} must be a finite number of seconds > 0")


def _rim(k: Kinematics, spin) -> RimMotion:
    return RimMotion(k.x, k.vx, k.z, k.vz, torque=k.torque, spin=spin)


def _settle(state: CosimState, y: TyreState, spin) -> TyreState:
    """With the spin prescribed, the state's rim (and, rotation rigid, ring) spin is the host's."""
    if spin is None:
        return y
    spin = spin + jnp.zeros_like(y.w_r)
    y = y._replace(w_r=spin)
    return y._replace(w_b=spin) if ROTATION in state.couplings.rigid else y


def _outputs(state: CosimState, y: TyreState, k: Kinematics, road, t) -> Outputs:
    p, cfg = state.params, state.couplings
    rim = _rim(k, k.spin)
    dy, f = tyre_rhs(p, cfg, y, rim, road)
    if ROTATION in cfg.rigid:
        # the ring turns with the rim: the rim body gets the contact's moment less the ring's
        # inertia torque (i_rim dw/dt = My + T); the spin's rate is the host's, or the tyre's
        ring_moment = -f.m_rim - f.r_l * f.f_cr
        w_dot = dy.w_r if k.spin is None else k.spin_rate
        my = ring_moment - p.i_ring * w_dot
    else:
        my = f.m_rim
    w, _, dwdx = road(k.x + y.dx)
    zero = jnp.zeros_like(f.fx_rim)
    return Outputs(
        Fx=f.fx_rim, Fy=zero, Fz=f.fz_rim, Mx=zero, My=my, Mz=zero,
        slip_ratio=slip_ratio(p.r_eff, f.w_rim, k.vx), slip_angle=zero, camber=zero,
        deflection=p.r_free - (k.z - w), deflection_rate=dwdx * (k.vx + y.vdx) - k.vz,
        sliding_velocity=k.vx - p.r_eff * f.w_rim, Fz_road=f.f_n, Fx_road=f.f_t,
        spin=f.w_rim, t=t + zero,
    )


def outputs(state: CosimState, road=None) -> Outputs:
    """The outputs at the state's own time (e.g. at `init`: `Fz` = the load), nothing advanced."""
    k = state.kinematics
    y = _settle(state, state.tyre, k.spin)
    return _outputs(state, y, k, _road_fn(road), state.t)


def step(state: CosimState, kinematics: Kinematics, dt, road=None, *, substeps: int | None = None,
         start: Kinematics | None = None) -> tuple[Outputs, CosimState]:
    r"""Advance the tyre by `dt` (s) to the wheel centre `kinematics` at $t + dt$.

    The rim moves linearly from `start` (default: the state's remembered kinematics, at $t$)
    to `kinematics` over the step; the tyre integrates in `substeps` fixed Tsit5 steps (default
    $\lceil dt / $ `state.max_substep` $\rceil$, computed in the graph: `dt` may be traced). Returns
    the outputs at $t + dt$ and the new state. Pure: jit and vmap it (see `make_stepper`).
    """
    road = _road_fn(road)
    _check_dt(dt)
    dt = jnp.asarray(dt, dtype=float)
    if substeps is None:  # traced: one compilation serves every dt (a while loop)
        n = jnp.maximum(1, jnp.ceil(dt / state.max_substep - 1e-9)).astype(jnp.int32)
    else:  # static: a fixed loop (reverse-mode differentiable)
        n = int(substeps)
        if n < 1:
            raise ValueError(f"substeps = {substeps!r} must be an int >= 1")
    p, cfg = state.params, state.couplings
    k0 = state.kinematics if start is None else start
    k1 = kinematics
    y0 = state.tyre
    h = dt / n
    if k1.spin is not None:
        spin0 = k0.spin if k0.spin is not None else y0.w_r
        spin1 = k1.spin
    else:
        spin0 = spin1 = None

    def rim_at(tau):
        a = tau / dt

        def lerp(u, v):
            return u + a * (v - u)

        spin = None if spin1 is None else lerp(spin0, spin1)
        return RimMotion(lerp(k0.x, k1.x), lerp(k0.vx, k1.vx), lerp(k0.z, k1.z), lerp(k0.vz, k1.vz),
                         torque=lerp(k0.torque, k1.torque), spin=spin)

    y0 = _settle(state, y0, spin0)
    flat0, unravel = ravel_pytree(y0)

    def vector_field(tau, v, args):
        dy, _ = tyre_rhs(p, cfg, unravel(v), rim_at(tau), road)
        return ravel_pytree(dy)[0]

    term = diffrax.ODETerm(vector_field)
    solver = diffrax.Tsit5()
    solver_state = solver.init(term, 0.0, h, flat0, None)

    def body(i, carry):
        v, ss = carry
        t0 = i * h
        v1, _, _, ss, _ = solver.step(term, t0, t0 + h, v, None, ss, made_jump=False)
        return v1, ss

    flat1, _ = jax.lax.fori_loop(0, n, body, (flat0, solver_state))
    y1 = _settle(state, unravel(flat1), spin1)
    t1 = state.t + dt
    new = CosimState(p, y1, k1, t1, cfg, state.max_substep)
    return _outputs(new, y1, k1, road, t1), new


def make_stepper(dt: float, *, substeps: int | None = None, wheels: bool = False):
    """`stepper(state, kinematics, road) -> (outputs, state)`: `step` at a fixed `dt` (s), jitted.

    `wheels=True` maps it over a leading wheel axis of `state` and `kinematics` (the road is
    shared; a kinematics value given as one number serves every wheel):
    `jax.vmap(step, in_axes=(0, 0, None))`. Compiles once per shape and structure.
    """
    dt = float(dt)
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt = {dt!r} must be a finite number of seconds > 0")

    def one(state, kinematics, road=None):
        return step(state, kinematics, dt, road, substeps=substeps)

    if not wheels:
        return jax.jit(one)
    mapped = jax.vmap(one, in_axes=(0, 0, None))

    @jax.jit
    def many(state, kinematics, road):
        # a number shared by every wheel (a Python float, e.g. the default spin_rate) is broadcast
        n = state.t.shape[0]
        kinematics = jax.tree.map(lambda a: jnp.broadcast_to(a, (n,)), kinematics)
        return mapped(state, kinematics, road)

    def batched(state, kinematics, road=None):
        return many(state, kinematics, road)

    return batched


_PACKED: dict = {}


def _packed_step(state: CosimState, substeps: int | None):
    """`f(state_vector, kinematics_vector, dt, road) -> (outputs_vector, state_vector)`, jitted,
    cached by the state's structure: one compilation per kind of tyre (and road shape)."""
    flat_s, unravel_s = ravel_pytree(state)
    flat_k, unravel_k = ravel_pytree(state.kinematics)
    key = (jax.tree.structure(state), flat_s.shape, flat_k.shape, substeps)
    f = _PACKED.get(key)
    if f is None:
        def packed(vs, vk, dt, road, vstart=None):
            start = None if vstart is None else unravel_k(vstart)
            out, new = step(unravel_s(vs), unravel_k(vk), dt, road, substeps=substeps, start=start)
            return ravel_pytree(out)[0], ravel_pytree(new)[0]

        f = _PACKED[key] = jax.jit(packed)
    return f, flat_s, unravel_s


class HostTyre:
    """The step interface for a host outside JAX (NumPy, an FMU): numbers in, NumPy numbers out.

    It holds the `CosimState` as one float64 vector, so a call crosses the JIT boundary with
    three arrays instead of some hundred leaves (a tenth of the dispatch time); the physics is
    `step`'s. `dt` (s) is the coupling step (a runtime value: one compilation per kind of tyre,
    shared between instances and steps).

    ```python
    tyre = HostTyre(cosim.init(p, load, V, x=x0, prescribed_spin=True), dt=5e-4, road=road)
    out = tyre.outputs()                             # at t = 0
    out = tyre.step(x, z, vx, vz, spin=w, spin_rate=w_dot)   # the wheel centre at t + dt
    out.Fz, out.My, tyre.state                       # NumPy scalars; the CosimState
    ```
    """

    def __init__(self, state: CosimState, dt: float, road=None, *, substeps: int | None = None):
        dt = float(dt)
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt = {dt!r} must be a finite number of seconds > 0")
        if np.ndim(state.t) != 0:
            raise ValueError(f"state: HostTyre drives one wheel, not a batch of {np.shape(state.t)} "
                             f"(make_stepper(dt, wheels=True) steps many)")
        self.dt = dt
        self.road = road
        self.prescribed_spin = state.kinematics.spin is not None
        self._dt = np.float64(dt)
        self._f, self._vs, self._unravel = _packed_step(state, substeps)
        self._out = self._numpy(outputs(state, road))

    @staticmethod
    def _numpy(out: Outputs) -> Outputs:
        return jax.tree.map(lambda v: np.float64(v), out)

    @property
    def state(self) -> CosimState:
        """The tyre's `CosimState` now (JAX arrays)."""
        return self._unravel(self._vs)

    def outputs(self) -> Outputs:
        """The outputs of the last step (at `init`: the static ones)."""
        return self._out

    def _vector(self, x, z, vx, vz, spin=None, spin_rate=0.0, torque=0.0):
        if (spin is not None) != self.prescribed_spin:
            raise ValueError("spin: this tyre was set up with " + (
                "a prescribed spin (init(..., prescribed_spin=True)): pass spin" if self.prescribed_spin else
                "a free spin (init(..., prescribed_spin=False)): pass spin=None"))
        k = (x, z, vx, vz, spin, spin_rate, torque) if self.prescribed_spin else (x, z, vx, vz, spin_rate, torque)
        return np.asarray(k, dtype=np.float64)

    def step(self, x, z, vx, vz, spin=None, spin_rate=0.0, torque=0.0, *, dt=None, start=None) -> Outputs:
        """Advance by `dt` (default the instance's) to the wheel centre (x, z m; vx, vz m/s; spin
        rad/s, spin_rate rad/s^2, torque N m, as `Kinematics`) at t + dt; returns the outputs there.
        `start`: a dict of the same names, the wheel centre at t (default: the last call's)."""
        vk = self._vector(x, z, vx, vz, spin, spin_rate, torque)
        d = self._dt if dt is None else np.float64(dt)
        if start is None:
            vo, self._vs = self._f(self._vs, vk, d, self.road)
        else:
            vo, self._vs = self._f(self._vs, vk, d, self.road, self._vector(**start))
        self._out = Outputs(*np.asarray(vo))
        return self._out
