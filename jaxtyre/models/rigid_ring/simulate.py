"""Integration with diffrax; outputs sampled on a uniform grid like a measurement.

`make_simulator(...)` is a factory (in the manner of jax-md's `simulate.nve`): it
fixes everything static (rig, model configuration, duration, sampling, solver)
and returns a pure function `run(p, qc, road) -> Trace` that can be `jax.jit`-ed,
`jax.vmap`-ed over a population of parameter sets and differentiated.

Solver choice (measured: `scripts/step_methods.py`, docs/results/step_methods.md): a
fixed step of RKC2, the second-order Runge-Kutta-Chebyshev method (`jaxtyre.models.rigid_ring.rkc`): the
cheapest step of at most `dt = 1e-4` s that divides the output interval, with the fewest
stages whose stability polynomial holds the linearised tyre's spectrum with a margin of 2
(`scenario.step_stages`: frey_ps2 at 4 and 5.8 kN 1e-4 s with 3 stages; tno_205_60r15 and
van_225_70r15c 8.3e-5 s with 2). The tyre's stiffness is a few fast, heavily damped (real) tread modes that RKC's
long real stability interval covers in 3 evaluations a step where fixed-step Tsit5 needs 6
at the same step. The step itself is set by accuracy, not stability: where the tread
leaves the road (40 km/h over the cleat at 4000 N) a fixed step's error is that of the
contact switches, about 1 % of a peak at 1e-4 s for RKC2 and Tsit5 alike, growing with the
step. Under `vmap`, an adaptive controller advances every member with the same number of
steps as the slowest one and pays for rejected steps and the controller logic, so a fixed
step is cheaper; the tight-tolerance adaptive Tsit5 solve is kept as the accuracy reference
and `Solver(method="tsit5")` as the previous default.
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from ...trace import DEFAULT_SAMPLE_RATE, MAX_FORCE, Trace, sample_times
from .equations import Couplings, slip_ratio
from .rkc import RKC2

DEFAULT_DT = 1.0e-4  # s
DEFAULT_STAGES = 4  # RKC2 stages of `Solver()`: stable to |lambda| dt = 9.8 (a build picks its own: 2 to 4 for the built-in tyres)


class Solver(eqx.Module):
    """How to integrate: `kind` is "fixed" (step `dt`, `method` "rkc" with `stages`, or "tsit5")
    or "adaptive" (Tsit5, PID, `rtol`, `atol`)."""

    kind: str = eqx.field(static=True, default="fixed")
    dt: float = eqx.field(static=True, default=DEFAULT_DT)
    method: str = eqx.field(static=True, default="rkc")  # fixed steps: "rkc" (RKC2) or "tsit5"
    stages: int = eqx.field(static=True, default=DEFAULT_STAGES)  # RKC2's stages (scenario.check_step picks them)
    rtol: float = eqx.field(static=True, default=1e-8)
    atol: float = eqx.field(static=True, default=1e-10)
    max_steps: int = eqx.field(static=True, default=2_000_000)
    scan_kind: str | None = eqx.field(static=True, default=None)  # diffrax's RK stage loop

    def diffrax_solver(self):
        """The diffrax solver this describes."""
        if self.kind == "fixed" and self.method == "rkc":
            return RKC2(stages=self.stages)
        if self.kind == "fixed" and self.method != "tsit5":
            raise ValueError(f"Solver method = {self.method!r} must be 'rkc' or 'tsit5'")
        return diffrax.Tsit5(scan_kind=self.scan_kind)


def make_simulator(rig, cfg: Couplings, duration: float, sample_rate: float = DEFAULT_SAMPLE_RATE,
                   solver: Solver = Solver(), initial=None, return_states: bool = False,
                   adjoint=None, t_start: float = 0.0):
    """Build `run(p, qc, road, rig_data=None) -> Trace` for a rig, a model configuration and a solver.

    `p`: `TyreParams`; `qc`: `QuarterCarParams` or None (fixed axle); `road`: the
    `EffectiveRoad` tables; `rig_data`: a rig of the same kind as `rig` whose leaves (speed,
    load, start position) replace `rig`'s at call time (default: `rig` itself). Pure and
    traceable: jit, vmap and grad it over any of them.
    `initial(p, qc) -> (State, Setup)` replaces the rig's static start (tests use it);
    with `return_states` the function returns `(Trace, states)`.
    `t_start` (s): integrate from the first output sample at or after it, holding the
    initial state before. Exact when the start is a static equilibrium that nothing
    disturbs before `t_start` (the flat lead-in: `scenario.quiet_until` finds it); it
    saves the steps of the lead-in.
    `adjoint`: how diffrax differentiates the adaptive solve. The default,
    `diffrax.RecursiveCheckpointAdjoint()`, supports reverse mode (`jax.grad`,
    `jax.jacrev`) only; pass `diffrax.ForwardMode()` for `jax.jvp` / `jax.jacfwd`
    (see `jaxtyre.sensitivity`). The fixed-step solve (the default) is two `lax.scan`s that
    JAX differentiates in either mode; it ignores `adjoint`.
    """
    ts_np = np.asarray(sample_times(duration, sample_rate))  # concrete: the solves' static grid
    i0 = min(int(np.searchsorted(ts_np, t_start)), len(ts_np) - 2) if t_start > 0 else 0

    def run(p, qc, road, rig_data=None) -> Trace:
        r = rig if rig_data is None else rig_data  # the rig's speed, load, start: leaves
        p = cfg.apply(p)
        y0, setup = (r.initial if initial is None else initial)(p, qc)
        args = (p, road, setup, qc, r)
        if solver.kind == "fixed":
            ys = _fixed_steps(solver, y0, args, ts_np[i0:], cfg)
            ok = jnp.asarray(True)
        else:
            ys, ok = _adaptive(solver, y0, args, ts_np[i0:], cfg, adjoint)
        if i0:  # the quiet lead-in: the static start held
            ys = jax.tree.map(lambda a, b: jnp.concatenate([jnp.broadcast_to(a, (i0,) + a.shape), b]), y0, ys)
        trace = _outputs(r, cfg, p, qc, road, setup, jnp.asarray(ts_np, dtype=jnp.result_type(*jax.tree.leaves(y0))),
                         ys, ok)
        return (trace, ys) if return_states else trace

    return run


def _vector_field(cfg):
    def vector_field(t, y, args):
        p_, road_, setup_, qc_, r_ = args
        return r_.rhs(t, y, p_, cfg, road_, setup_, qc_)[0]

    return vector_field


def _fixed_steps(solver: Solver, y0, args, ts, cfg):
    r"""The fixed-step solve: `k` steps of $h = \Delta t_{out} / k$ between output samples (k the fewest
    with $h \le$ `solver.dt`), states at `ts` (the first is `y0`).

    Two nested `lax.scan`s over the diffrax solver's own `step` (the solver's state carries its
    first-same-as-last slope). `diffeqsolve`'s loop does the same steps with an output search, a
    controller and an event check on every one: 1.10-1.12x the time under `vmap` (`make bench`'s
    profile: 0.242 against 0.220 and 0.233 against 0.208 us per member and step, one core). JAX differentiates the scans
    in both modes (jvp and vjp); each output interval is checkpointed, so reverse mode stores one
    state per sample and recomputes the steps between.
    """
    interval = float(ts[1] - ts[0])
    k = max(1, int(math.ceil(interval / solver.dt - 1e-9)))
    h = interval / k
    method = solver.diffrax_solver()
    term = diffrax.ODETerm(_vector_field(cfg))
    dtype = jnp.result_type(*jax.tree.leaves(y0))  # time in the state's precision (a float32 search)
    t_first = jnp.asarray(ts[0], dtype=dtype)

    def step(carry, t):
        y, state = carry
        y1, _, _, state1, _ = method.step(term, t, t + h, y, args, state, False)
        return (y1, state1), None

    @jax.checkpoint
    def sample(carry, t_s):
        carry, _ = jax.lax.scan(step, carry, t_s + h * jnp.arange(k))
        return carry, carry[0]

    state0 = method.init(term, t_first, t_first + h, y0, args)
    _, ys = jax.lax.scan(sample, (y0, state0), jnp.asarray(ts[:-1], dtype=dtype))
    return jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), y0, ys)


def _adaptive(solver: Solver, y0, args, ts, cfg, adjoint):
    """The adaptive (reference) solve: diffrax's `diffeqsolve` with a PID controller, states at `ts`."""
    # one flat vector: the controller's norms and the stage arithmetic in a few vector ops
    y0_flat, unravel = ravel_pytree(y0)
    field = _vector_field(cfg)

    def vector_field(t, v, args_):
        return ravel_pytree(field(t, unravel(v), args_))[0]

    controller = diffrax.PIDController(rtol=solver.rtol, atol=solver.atol)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(vector_field), solver.diffrax_solver(), float(ts[0]), float(ts[-1]), solver.dt, y0_flat,
        args=args, saveat=diffrax.SaveAt(ts=jnp.asarray(ts)), stepsize_controller=controller,
        max_steps=solver.max_steps, throw=False,
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
    )
    return jax.vmap(unravel)(sol.ys), sol.result == diffrax.RESULTS.successful


def _outputs(rig, cfg, p, qc, road, setup, ts, ys, ok) -> Trace:
    def at(t, y):
        dy, f = rig.rhs(t, y, p, cfg, road, setup, qc)
        return dy, f, rig.rim(t, y, setup)

    dys, fs, rims = jax.vmap(at)(ts, ys)
    z_axle = ys.rig.z_r - setup.z_axle0
    az_axle = dys.rig.vz_r
    z_body = ys.rig.z_s - setup.z_body0
    az_body = dys.rig.vz_s
    fx, fz = fs.fx_rim, fs.fz_rim
    # a blown-up explicit step can stay finite for a while: forces beyond 1e8 N are never physical
    ok = ok & jnp.all(jnp.abs(fx) < MAX_FORCE) & jnp.all(jnp.abs(fz) < MAX_FORCE)
    kappa = slip_ratio(p.r_eff, fs.w_rim, rims.vx)
    return Trace(ts, rims.x - rims.x[0], fx, fz, fs.f_n, z_axle, az_axle, z_body, az_body, ok, kappa)
