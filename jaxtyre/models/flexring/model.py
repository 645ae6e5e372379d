r"""The flexible ring behind the model interface.

The physics is in `jaxtyre.models.flexring.equations` (forces), `flexring.static` (static shape,
stable step), `flexring.params` / `flexring.tyres` (parameters from the tyre data) and
`jaxtyre.models.flexring.integrator` (velocity Verlet with the belt's extension by the trapezoidal rule and
the implicit friction update).

- **Road**: the actual profile, box-averaged over one tread block's footprint (no cams):
  `flexring_scenario.contact_road`.
- **Start**: the steady-rolling shape on the rig. At build time it is found by Newton's
  method in Python (`static_solve`, checked for convergence). Inside the solve it is
  solved again for the parameters and speed of the call: step-limited Newton iterations
  from the build's shape (translated to the call's start position, at its rim angle: 0 from
  a build, another from `static_solve(..., theta=)` to turn the belt) until the residual is
  below `NEWTON_TIGHT` of the load (at most `NEWTON_ITERS`), under `stop_gradient`, then one Newton step $y^\* = y - J^{-1} r(y, \theta)$ with $J$
  held constant, which gives the implicit-function derivative
  $\partial y^\*/\partial\theta = -J^{-1}\,\partial r/\partial\theta$ exactly at convergence.
  A call whose residual stays above `NEWTON_TOL` of the load returns `ok = False`.
- **Step**: the longest stable step of the scheme (its explicit part) at the build's static state
  (`longest_step`) times `STEP_SAFETY`, dividing the output interval; `--dt` is checked
  against it. A call with much stiffer parameters may need a shorter one: its trace
  then blows up and says `ok = False`.
- **Solve**: two nested `lax.scan`s, differentiable in forward and reverse mode alike.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ... import road as roads
from ...io.tir import is_tir
from ...model import AbstractTyreModel, Built
from ...trace import Trace, sample_times
from ..rigid_ring.load import load_tyre
from ..rigid_ring.roads import speed_range
from ..rigid_ring.tyres import TYRE_NAMES
from .equations import RIM_THETA, RIM_X, circle
from .integrator import SCHEME_KINDS, FlexRig, rolling_start, rolling_start_jit, stable_step, to_trace
from .params import block_pitch
from .scenario import build_flex, contact_road
from .static import (
    _damping,
    _pack,
    _stiffness,
    far_road,
    newton_jit,
    newton_loop,
    state_of,
    static_and_step,
    static_residual,
    unknowns,
)
from .tyres import flexring_tyre

NEWTON_ITERS = 12  # at most this many traced Newton iterations of the start (from the build's shape)
NEWTON_TIGHT = 1e-10  # of the load: they stop once the residual is below it
NEWTON_TOL = 1e-6  # of the load: the traced start's residual beyond it marks the trace not ok

#: Parameters of the flexible ring a fit may move (all > 0 in every built-in tyre).
FITTABLE = ("k_r", "kr_asym", "c_r", "k_t", "c_t", "k_ext", "c_ext", "k_bend", "c_bend",
            "k_block", "c_block", "kt_block", "ct_block", "m_node", "m_rim", "i_rim")
DEFAULT_FREE = ("k_r", "c_r", "k_t", "c_t", "k_bend", "k_block", "c_block")


@dataclasses.dataclass(frozen=True, eq=False)
class FlexSolver:
    """The compiled pieces of one build."""

    run: object  # make_flex_simulator's run(p, road, q0, qd0, rig) (not jitted: solve is)
    solve: object  # jitted solve_fn
    solve_fn: object  # (params, rig, road, start: FlexStart) -> (Trace, q at each sample), `make_solve`
    ts: np.ndarray  # s, output samples
    omega_max: float  # rad/s, fastest mode of what the scheme integrates explicitly, at the build's static state
    dt_limit: float  # s, the scheme's stability limit there
    static: dict  # the build's static solve: iterations, residual, deflection
    contact_length_m: float


class FlexStart(eqx.Module):
    """The build's converged start, the traced solve's initial guess."""

    q0: jnp.ndarray
    qd0: jnp.ndarray


def _guess(p, rig, guess):
    """The start's unknowns y = (X flat, z_r) from `guess` (a solved state), translated to the rig's
    start position; its rim angle (0 from a build; `static_solve(theta=)` turns the belt)."""
    n = 2 * p.n_seg
    y = unknowns(p, guess)
    y = y.at[0:n:2].add(rig.x_start - guess[RIM_X])
    return y, guess[RIM_THETA]


_guess_jit = jax.jit(_guess)


def _traced_start(p, road, rig, guess):
    """Steady-rolling start for traced parameters and rig (see the module docstring)."""
    n = 2 * p.n_seg
    spin = rig.speed / p.r_belt
    x_r = rig.x_start
    sg = jax.lax.stop_gradient
    y, theta = _guess(p, rig, guess)
    theta = sg(theta)
    # iterate until the residual is below NEWTON_TIGHT of the load (from the build's shape at
    # the build's parameters: one or two steps); never differentiated (stop_gradient)
    load_ = sg(rig.load)
    y, _, _, _, J = newton_loop(sg(p), sg(road), sg(y), sg(x_r), load_, sg(spin), theta,
                                NEWTON_TIGHT * jnp.maximum(load_, 1.0), NEWTON_ITERS)
    y = sg(y)
    # the loop's Jacobian is the one at y (held constant); the residual again, to carry dr/dtheta
    r = static_residual(p, road, y, x_r, rig.load, spin, theta)
    y = y - jnp.linalg.solve(sg(J), r)  # value unchanged at convergence; carries dy/dtheta
    converged = jnp.max(jnp.abs(sg(r))) < NEWTON_TOL * jnp.maximum(sg(rig.load), 1.0) * 10.0
    q0 = _pack(p, y[:n].reshape(p.n_seg, 2), x_r, y[n], theta)
    return q0, converged


def steady_start(p, road, rig, guess):
    """`(q0, qd0, converged)`: the steady-rolling shape and velocities for traced `p` and `rig`."""
    q0, converged = _traced_start(p, road, rig, guess)
    return q0, rolling_start(p, q0, rig.speed, rig.speed / p.r_belt), converged


def settled_start(p, road, rig, guess):
    """`(q0, qd0, converged, (r, J))`: what `steady_start` returns, computed at build time (not traced).

    The same iterations with the static solve's compiled `newton_loop` (no compilation of its
    own) and the final Newton step in NumPy; equal to `steady_start` to rounding. Also returns the
    static equations' residual and Jacobian at the last iterate (`flexring_static.stiffness_from`).
    """
    f = jnp.float64
    spin = float(rig.speed) / p.r_belt
    load = float(rig.load)
    y, theta = _guess_jit(p, rig, guess)
    y, _, _, r, J = newton_jit(p, road, y, f(rig.x_start), f(load), f(spin), theta,
                               f(NEWTON_TIGHT * max(load, 1.0)), NEWTON_ITERS)
    r, J = np.asarray(r), np.asarray(J)
    y = np.asarray(y) - np.linalg.solve(J, r)
    converged = bool(np.max(np.abs(r)) < NEWTON_TOL * max(load, 1.0) * 10.0)
    q0 = state_of(p, jnp.asarray(y), f(rig.x_start), theta)
    return q0, rolling_start_jit(p, q0, f(rig.speed), f(spin)), converged, (r, J)


def make_run(sim, ts):
    """`run(params, rig, road, q0, qd0) -> (Trace, q at each sample)`: `sim` (`make_flex_simulator`'s
    run) from the start `(q0, qd0)` on the output samples `ts` (s); the second stage of `make_solve`
    (and of `flexring_batch.split_run`)."""
    def run(params, rig_, road, q0, qd0):
        outs, qs = sim(params, road, q0, qd0, rig_)
        return to_trace(outs, ts, q0), qs

    return run


def make_solve(sim, ts):
    """`solve(params, rig, road, start) -> (Trace, q at each sample)`: the traced steady-rolling
    start (`steady_start`, from `start.q0`) and `make_run(sim, ts)` from it. Pure: jit it, vmap
    it, differentiate it."""
    run = make_run(sim, ts)

    def solve(params, rig_, road, start: FlexStart):
        q0, qd0, converged = steady_start(params, road, rig_, start.q0)
        tr, qs = run(params, rig_, road, q0, qd0)
        return tr._replace(ok=tr.ok & converged), qs

    return solve


class FlexRingModel(AbstractTyreModel):
    """The flexible ring (FTire-like): belt nodes on radial/tangential sidewalls, tread blocks."""

    name: str = eqx.field(static=True, default="flexring")

    def default_params(self, scn):
        if scn.tyre not in TYRE_NAMES and not is_tir(scn.tyre):
            raise ValueError(f"model = 'flexring' needs a built-in tyre ({', '.join(TYRE_NAMES)}) or an MF-Swift "
                             f"property file (.tir), not tyre = {scn.tyre!r}")
        if scn.params_file is not None:
            raise ValueError("params_file: only the rigid ring models take a parameter file; model flexring is built from the tyre's data")
        _, qc = load_tyre(scn.tyre, scn.load, None, rig=scn.rig)
        return flexring_tyre(scn.tyre, scn.segments, scn.blocks), qc

    def road_for(self, scn, profile, params):
        return contact_road(profile, block_pitch(params))

    def start(self, b: Built, params, rig):
        q0, qd0, _ = steady_start(params, b.road, rig, b.extra.q0)
        return q0, qd0

    def stable_step(self, scn, params, rig, road) -> float:
        """`STEP_SAFETY` of the scheme's stability limit at the static state on `rig`, dividing the
        output interval (`build` takes it from its own static solve; this repeats that solve)."""
        _, _, limit, _ = static_and_step(params, road, float(rig.load), float(rig.x_start),
                                         float(rig.speed) / params.r_belt, float(rig.z_road0))
        return stable_step(limit, scn.sample_rate) if scn.dt is None else float(scn.dt)

    def rig_at(self, b: Built, speed):
        t_obs = dict(b.info).get("t_obstacle")
        x_start = b.rig.x_start if t_obs is None else -speed * t_obs
        return eqx.tree_at(lambda r: (r.speed, r.x_start), b.rig, (speed, x_start))

    def solve(self, b: Built, params, rig, mode: str) -> Trace:
        return b.solver.solve(params, rig, b.road, b.extra)[0]

    def summary(self, b: Built) -> dict:
        p, sv = b.params, b.solver
        return {"segments": p.n_seg, "blocks_per_segment": p.n_blocks,
                "static": {"deflection_m": sv.static["deflection_m"], "contact_length_m": sv.contact_length_m,
                           "load_N": float(b.rig.load)},
                "solver": {"kind": SCHEME_KINDS[sv.run.scheme], "scheme": sv.run.scheme, "dt_s": b.dt,
                           "steps": sv.run.steps_per_sample * (len(sv.ts) - 1), "omega_max_rad_s": sv.omega_max,
                           "stability_limit_s": sv.dt_limit, "start": f"steady rolling, traced Newton to {NEWTON_TIGHT:g} of the load"},
                "params": {k: (float(v) if not isinstance(v, int) else v) for k, v in vars(p).items()}}

    def figures(self, b: Built, tr: Trace) -> dict:
        from ...plots import belt_figure

        _, qs = b.solver.solve(b.params, b.rig, b.road, b.extra)
        i = int(np.argmax(np.asarray(tr.Fz)))
        s = b.scenario
        title = (f"flexring {s.tyre} {s.road} {s.speed_kmh:g} km/h {s.load:g} N, {b.params.n_seg} segments: "
                 f"belt at the largest Fz")
        return {"belt.png": belt_figure(b.params, b.profile, np.asarray(b.extra.q0), np.asarray(qs)[i],
                                        float(np.asarray(tr.t)[i]), title)}

    def build(self, scn) -> Built:
        if scn.model != self.name:
            scn = dataclasses.replace(scn, model=self.name)
        if scn.drive() is not None:
            raise ValueError("torque / slip_ratio: the flexring model rolls freely only (no rim drive yet); "
                             "use a rigid ring model (rrt10, rrt8, rrt7)")
        fb = build_flex(scn)  # validation, static solve, stable step (ValueError on bad input)
        p, spec = fb["params"], fb["rig"]
        builtin = scn.road in roads.BUILDERS
        x_start = float(np.asarray(fb["q0"])[RIM_X])
        z_road0 = 0.0 if builtin else float(np.asarray(fb["profile"].z)[0])
        rig = FlexRig(spec.quarter_car, spec.speed, spec.m_rim, spec.m_body, spec.k_susp, spec.c_susp,
                      fb["static_load_N"], x_start, z_road0)
        t_obs = float(scn.duration / 2 if scn.t_obstacle is None else scn.t_obstacle) if builtin else None
        tp = fb["tyre_params"]
        lo_hi = speed_range(scn, tp) if builtin else speed_range(scn, tp, float(fb["profile"].x[-1]), x_start)
        sim = fb["sim"]
        ts = np.asarray(_sample_times(scn))
        solve = make_solve(sim, ts)
        solver = FlexSolver(sim, jax.jit(solve), solve, ts, fb["omega_max"], fb["dt_limit"], fb["static"],
                            fb["contact_length_m"])
        eff = roads.envelope(fb["profile"], tp.a_e, tp.b_e, tp.c_e, tp.l_s)
        info = (("speed_range_kmh", lo_hi), ("t_obstacle", t_obs),
                ("solver", SCHEME_KINDS[sim.scheme]), ("segments", p.n_seg), ("blocks", p.n_blocks))
        return Built(self, scn, p, rig, fb["road"], fb["profile"], eff, FlexStart(fb["q0"], fb["qd0"]),
                     float(sim.dt), 0.0, solver, info)

    def modes(self, b: Built) -> dict[str, list[dict]]:
        out = {}
        p = b.params
        for cond in ("unloaded", "loaded"):
            if cond == "loaded":
                road, q = b.road, b.extra.q0
            else:
                road, q = far_road(), _pack(p, circle(p, jnp.zeros(2)), 0.0, 0.0)
            out[cond] = belt_modes(p, np.asarray(_stiffness(p, road, q)), np.asarray(_damping(p, road, q)))
        return out

    def param_names(self) -> tuple[str, ...]:
        return FITTABLE

    def default_free(self) -> tuple[str, ...]:
        return DEFAULT_FREE


def _sample_times(scn):
    return sample_times(scn.duration, scn.sample_rate)


def belt_modes(p, K: np.ndarray, C: np.ndarray, n_modes: int = 12) -> list[dict]:
    r"""The lowest belt modes on a clamped rim from the nodes' stiffness `K` and damping `C`.

    Undamped modes of $m\ddot X + K X = 0$ (equal node masses $m$), first-order damping
    ratios $\zeta = \phi^T C \phi / (2\omega m)$ of the mass-normalised shapes. A mode is named
    by its dominant circumferential order $n$ (Fourier order of its radial + tangential
    displacement) and whether radial or tangential motion carries more of its energy.
    """
    m = float(p.m_node)
    w2, vec = np.linalg.eigh(0.5 * (K + K.T) / m)
    a = np.arange(p.n_seg) * p.dphi
    er = np.stack([np.cos(a), np.sin(a)], axis=1)
    et = np.stack([-np.sin(a), np.cos(a)], axis=1)
    out = []
    for k in np.argsort(w2)[:n_modes]:
        w = math.sqrt(max(float(w2[k]), 0.0))
        X = vec[:, k].reshape(p.n_seg, 2)
        rad, tan = np.sum(X * er, axis=1), np.sum(X * et, axis=1)
        spec = np.abs(np.fft.rfft(rad)) ** 2 + np.abs(np.fft.rfft(tan)) ** 2
        order = int(np.argmax(spec))
        kind = "radial" if np.sum(rad**2) >= np.sum(tan**2) else "tangential"
        zeta = float(vec[:, k] @ (0.5 * (C + C.T) / m) @ vec[:, k] / (2.0 * w)) if w > 0 else float("nan")
        out.append({"name": f"belt n={order} {kind}", "frequency_hz": w / (2 * math.pi), "damping_ratio": zeta,
                    "order": order})
    return out

