r"""Many flexible ring runs of one build at once: parameter sets, speeds, loads, belt phases.

`build_batch(b, ...)` takes a flexible ring build (`jaxtyre.build`) and the members'
variations (any of: parameter sets, speeds in km/h, loads in N, rim angles $\theta$ in rad;
each a sequence of length $B$ or one value for every member) and returns a `FlexBatch`:
calling it runs all $B$ simulations in one compiled, vmapped call split over the JAX devices
(`split_run`) and returns one `Trace` whose arrays carry a leading member axis.

Per member, at build time (not the hot path):

- **rig**: the build's rig at the member's speed $V_i$ (m/s; on a built-in road the wheel
  starts at $x_i = -V_i\,t_\mathrm{obstacle}$, so every member meets the obstacle at the same
  time) carrying the member's load $F_i$ (N; fixed axle and drum only: the quarter car's load
  is its masses' weight);
- **start**: the steady-rolling static shape (`flexring_static.static_solve`, the build's
  compiled Newton solve, once per member) at spin $\Omega_i = V_i / R$ with the rim at $\theta_i$,
  refined as a single run's traced start refines it (`flexring_model.settled_start`: the
  same iterations with the same compiled Newton loop, so no start is compiled for the batch),
  and its velocities (`rolling_start`);
- **step**: the stable step $\Delta t_i$ at that state (`longest_step`, its
  stiffness from the Newton Jacobian, `STEP_SAFETY`, dividing the output interval); the batch integrates every member with the
  common $\Delta t = \min_i \Delta t_i$ (or the scenario's `dt`, checked against every
  member's limit), one static step count for the whole batch. A member whose own step is
  the common one gets the single run's result (to rounding: batched arithmetic may differ in
  the last bit, `tests/test_flexring_batch.py`).

Leaves that are the same in every member (a shared parameter, the road) enter the vmapped
solve once (`in_axes = None`, `stack_members`); the rest are stacked on a leading axis.
The simulations are split over the most JAX devices that divide $B$ evenly (`devices_for`;
on a CPU, `jax.config.update("jax_num_cpu_devices", n)` before JAX starts gives n of them,
as the CLI's `--cpu-devices` does).

The starts are computed at build time, not traced: a batch is a fixed set of runs (to
differentiate a flexible ring run, use the build's own solve, whose start is traced). The
traced starts, vmapped (a `while_loop` around LAPACK's LU), took 8 s to compile for 100
segments and hung in their first call when split over 2 XLA CPU devices (every thread
waiting on a futex, 2026-12-18, jax 0.10.2); the simulations alone split, and run 1.8x
faster on 2 devices than on one (`docs/flexring_batch.md`).
"""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import ThreadPoolExecutor, wait
from typing import Any, Optional, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ...trace import Trace


def stack_members(trees: Sequence[Any]):
    """`(stacked, axes)` for vmapping over `trees` (pytrees of one structure).

    A leaf equal in every member stays as it is (its axis None: it enters the vmapped
    function once); any other is stacked on a new leading axis (axis 0).
    """
    flat = [jax.tree_util.tree_flatten(t) for t in trees]
    treedef = flat[0][1]
    for i, (_, td) in enumerate(flat[1:], 1):
        if td != treedef:
            raise ValueError(f"member {i}: its structure differs from member 0's ({td} != {treedef})")
    out, axes = [], []
    for leaves in zip(*(f[0] for f in flat)):
        first = np.asarray(leaves[0])
        if all(np.shape(x) == first.shape and np.array_equal(np.asarray(x), first) for x in leaves[1:]):
            out.append(leaves[0])
            axes.append(None)
        else:
            out.append(jnp.stack([jnp.asarray(x, dtype=first.dtype) for x in leaves]))
            axes.append(0)
    return treedef.unflatten(out), treedef.unflatten(axes)


def devices_for(n: int) -> list:
    """The most JAX devices (of this process) that split `n` members evenly."""
    devices = jax.devices()
    k = max(d for d in range(1, len(devices) + 1) if n % d == 0)
    return devices[:k]


def split_run(sim, ts, road, axes, n: int):
    """`(run, devices)`: `run(params, rig, q0, qd0) -> Trace`, the batch's simulations (`sim`,
    `make_flex_simulator`'s run, on the samples `ts`), vmapped over `axes` = (params, rig) and
    split over `devices_for(n)` (a `Mesh` along the members; the leaves shared by every member
    replicated)."""
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    from .model import make_run

    p_ax, r_ax = axes
    one = make_run(sim, ts)
    devs = devices_for(n)
    f = jax.vmap(lambda p, r, q0, qd0: one(p, r, road, q0, qd0)[0], in_axes=(p_ax, r_ax, 0, 0))
    if len(devs) == 1:
        return jax.jit(f), devs
    mesh = Mesh(np.array(devs), ("member",))
    split, same = NamedSharding(mesh, PartitionSpec("member")), NamedSharding(mesh, PartitionSpec())
    # None (a leaf shared by every member) is a leaf here, not an empty subtree: it is replicated
    shard = lambda ax: jax.tree_util.tree_map(lambda a: split if a == 0 else same, ax, is_leaf=lambda a: a is None)  # noqa: E731
    run = jax.jit(f, in_shardings=(shard(p_ax), shard(r_ax), split, split), out_shardings=split)
    return run, devs


@dataclasses.dataclass(frozen=True, eq=False)
class FlexBatch:
    """B runs of one flexible ring build, ready to go: call it for the `Trace` (leading axis B).

    | field | meaning |
    |---|---|
    | `built` | the `Built` it came from (road, scenario, model) |
    | `params`, `rig` | the members' parameters and rigs (`FlexRig`), stacked where they differ |
    | `start` | the members' settled starts (`FlexStart`, stacked) |
    | `converged` | per member: its start's refinement converged (`settled_start`; else its trace is not ok) |
    | `axes` | `(params, rig)` axes: 0 on stacked leaves, None on shared ones |
    | `members` | per member: `speed_kmh`, `load_N`, `theta_rad`, `deflection_m`, `dt_limit_s`, `dt_own_s` (its own stable step) |
    | `dt`, `steps` | s, the common step; steps per run |
    | `devices` | how many JAX devices the simulations are split over |
    | `run` | the compiled, vmapped simulations (`split_run`) |
    """

    built: Any
    params: Any
    rig: Any
    start: Any
    converged: np.ndarray
    axes: tuple
    members: tuple
    dt: float
    steps: int
    devices: int
    run: Any  # jitted vmapped (params, rig, q0, qd0) -> Trace, split over `devices`

    def __len__(self) -> int:
        return len(self.members)

    def __call__(self) -> Trace:
        tr = self.run(self.params, self.rig, self.start.q0, self.start.qd0)
        return tr._replace(ok=tr.ok & self.converged)

    def member(self, tr: Trace, i: int) -> Trace:
        """Member `i`'s trace (NumPy arrays) of a batch trace `tr`."""
        return jax.tree_util.tree_map(lambda x: np.asarray(x)[i], tr)


def _broadcast(name: str, v, n: int) -> list:
    if v is None:
        return [None] * n
    if isinstance(v, (list, tuple)) or (hasattr(v, "ndim") and getattr(v, "ndim", 0) > 0):
        v = list(v)
        if len(v) not in (1, n):
            raise ValueError(f"{name}: {len(v)} values for a batch of {n} members (give {n}, or one for all)")
        return v * n if len(v) == 1 else v
    return [v] * n


def _count(*seqs) -> int:
    n = 1
    for s in seqs:
        if s is not None and (isinstance(s, (list, tuple)) or getattr(s, "ndim", 0) > 0):
            n = max(n, len(s))
    return n


def build_batch(b, *, params=None, speeds_kmh=None, loads=None, thetas=None,
                dt: Optional[float] = None) -> FlexBatch:
    """A `FlexBatch` of the flexible ring build `b`: members vary `params` (parameter sets),
    `speeds_kmh` (km/h), `loads` (N) and `thetas` (rad, the rim and belt turned forward: the
    segments' phase). Each is a sequence of B values or one value (or None: the build's) for
    every member. `dt` (s): the common step (default: the shortest member's stable step).
    See the module docstring.
    """
    from .integrator import make_flex_simulator, stable_step
    from .model import FlexStart, settled_start
    from .static import longest_step, static_solve, stiffness_from

    if b.model.name != "flexring":
        raise ValueError(f"build_batch: model = {b.model.name!r}; the batch is the flexible ring's (model flexring)")
    scn = b.scenario
    n = _count(params, speeds_kmh, loads, thetas)
    if params is not None and not isinstance(params, (list, tuple)):
        params = [params]
    ps = [b.params if x is None else x for x in _broadcast("params", params, n)]
    speeds = [scn.speed_kmh if x is None else float(x) for x in _broadcast("speeds_kmh", speeds_kmh, n)]
    if loads is not None and b.rig.quarter_car:
        raise ValueError("loads: the quarter car's static load is its masses' weight; vary the load on the "
                         "fixed axle or the drum")
    lds = [float(b.rig.load) if x is None else float(x) for x in _broadcast("loads", loads, n)]
    ths = [0.0 if x is None else float(x) for x in _broadcast("thetas", thetas, n)]
    lo, hi = b.speed_range_kmh
    for i, (v, f) in enumerate(zip(speeds, lds)):
        if not (math.isfinite(v) and lo * (1 - 1e-12) <= v <= hi * (1 + 1e-12)):
            raise ValueError(f"speeds_kmh[{i}] = {v!r} must lie within {lo:g} .. {hi:g} km/h (the build's road)")
        if not (math.isfinite(f) and f > 0):
            raise ValueError(f"loads[{i}] = {f!r} must be a finite number > 0")
    # km/h -> m/s as `Scenario.speed` does (speed_kmh / 3.6), so the build's own speed is its rig's, bit for bit
    rigs = [eqx.tree_at(lambda r: r.load, b.model.rig_at(b, v / 3.6), f) for v, f in zip(speeds, lds)]
    p_st, p_ax = stack_members(ps)
    r_st, r_ax = stack_members(rigs)
    # the simulations at the build's step (the common one unless a member needs a shorter step or
    # `dt` says otherwise) compile on another thread while the members' starts are solved: XLA's
    # compiler and the Newton iterations keep two cores busy; compiling populates `run`'s cache
    guess, devs = split_run(b.solver.run, b.solver.ts, b.road, (p_ax, r_ax), n)
    compiling = None
    if dt is None or dt == b.dt:
        spec = jax.ShapeDtypeStruct((n, b.solver.run.n_coords), jnp.asarray(b.extra.q0).dtype)
        pool = ThreadPoolExecutor(1)
        compiling = pool.submit(lambda: guess.lower(p_st, r_st, spec, spec).compile())
        pool.shutdown(wait=False)
    # each member's start and stable step: the build's compiled Newton loop, once per member
    # (build time, not the hot path; vmapping it would only compile it again)
    q0, qd0, conv, info, limits = [], [], [], [], []
    try:
        for p, r, th in zip(ps, rigs, ths):
            spin = float(r.speed) / float(p.r_belt)
            q, inf = static_solve(p, b.road, float(r.load), x_r=float(r.x_start), spin=spin,
                                  z_road=float(r.z_road0), theta=th)
            q, qd, ok, (_, J) = settled_start(p, b.road, r, q)
            q0.append(q)
            qd0.append(qd)
            conv.append(ok)
            info.append(inf)
            limits.append(longest_step(p, b.road, q, stiffness_from(p, J, spin))[0])
    finally:  # the compilation ends before this returns or raises (no thread outlives the call)
        if compiling is not None:
            wait([compiling])
    q0, qd0 = jnp.stack(q0), jnp.stack(qd0)
    own = [stable_step(float(lim), scn.sample_rate) for lim in limits]
    if dt is None:
        dt = float(scn.dt) if scn.dt is not None else min(own)
    bad = [i for i, lim in enumerate(limits) if dt > lim]
    if bad:
        i = bad[0]
        raise ValueError(f"dt = {dt:g} s is more than the integrator survives for member {i} (its stability "
                         f"limit is {limits[i]:.3g} s)")
    if dt == b.dt:
        if compiling is not None:
            compiling.result()  # raises what compiling raised
        sim, run = b.solver.run, guess
    else:  # a shorter step than the build's (the compilation above is not used)
        sim = make_flex_simulator(b.params, b.rig, scn.duration, scn.sample_rate, dt, return_states=True)
        run, devs = split_run(sim, b.solver.ts, b.road, (p_ax, r_ax), n)
    start = FlexStart(q0, qd0)
    members = tuple({"speed_kmh": v, "load_N": f_, "theta_rad": th, "deflection_m": inf["deflection_m"],
                     "dt_limit_s": float(lim), "dt_own_s": o}
                    for v, f_, th, inf, lim, o in zip(speeds, lds, ths, info, limits, own))
    steps = sim.steps_per_sample * (len(b.solver.ts) - 1)
    return FlexBatch(b, p_st, r_st, start, np.array(conv), (p_ax, r_ax), members, float(sim.dt), steps, len(devs),
                     run)
