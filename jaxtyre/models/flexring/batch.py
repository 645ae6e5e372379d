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

**Members beyond the build's variations** (a study of its own quarter cars, roads and starts):
`rigs` (each member's `FlexRig`), `roads` (each member's road, on one grid), `shapes` (each
member's static shape, solved at rim position 0 on a flat road, moved to its start and given
the steady-rolling velocities instead of the member's own static solve and refinement; one
solve may serve many members), `pad` (the members padded to a multiple of the device count,
so that every device runs, the pad dropped from the trace) and `shared_params=False` (every
parameter leaf stacked, even one all members share: a member's trace is then bitwise the same
whichever other members share it, as a shared leaf's products take other XLA kernels, which
round differently: 1e-12 relative after 0.25 s).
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

from ...constants import kmh_to_ms, ms_to_kmh
from ...sharding import devices_for, mesh_shardings, padded_size
from ...trace import Trace


def stack_members(trees: Sequence[Any], share: bool = True):
    """`(stacked, axes)` for vmapping over `trees` (pytrees of one structure).

    A leaf equal in every member stays as it is (its axis None: it enters the vmapped
    function once); any other is stacked on a new leading axis (axis 0). `share=False`:
    every leaf is stacked.
    """
    flat = [jax.tree_util.tree_flatten(t) for t in trees]
    treedef = flat[0][1]
    for i, (_, td) in enumerate(flat[1:], 1):
        if td != treedef:
            raise ValueError(f"member {i}: its structure differs from member 0's ({td} != {treedef})")
    out, axes = [], []
    for leaves in zip(*(f[0] for f in flat)):
        first = np.asarray(leaves[0])
        if share and all(np.shape(x) == first.shape and np.array_equal(np.asarray(x), first) for x in leaves[1:]):
            out.append(leaves[0])
            axes.append(None)
        else:
            out.append(jnp.stack([jnp.asarray(x, dtype=first.dtype) for x in leaves]))
            axes.append(0)
    return treedef.unflatten(out), treedef.unflatten(axes)


def varying_leaves(tree, axes) -> list:
    """The leaves of `tree` (`stack_members`'s) whose axis in `axes` is 0: those that differ between members."""
    flags = jax.tree_util.tree_leaves(axes, is_leaf=lambda a: a is None)
    return [x for x, a in zip(jax.tree_util.tree_leaves(tree), flags) if a == 0]


def split_run(sim, ts, road, axes, n: int, road_axes=None):
    """`(run, devices)`: `run(params, rig, q0, qd0) -> Trace`, the batch's simulations (`sim`,
    `make_flex_simulator`'s run, on the samples `ts`), vmapped over `axes` = (params, rig) and
    split over `devices_for(n)` (`jaxtyre.sharding`: a `Mesh` along the members; the leaves
    shared by every member replicated). With `road_axes` (the axes of `road`, the members'
    roads stacked by `stack_members`) it is `run(params, rig, road_leaves, q0, qd0)`: each member
    on its own road, `road_leaves` the list of `road`'s stacked leaves (`varying_leaves`); the
    leaves every member's road shares (its grid) stay constants of the compiled run, as the
    build's one road does."""
    from .model import make_run

    p_ax, r_ax = axes
    one = make_run(sim, ts)
    devs = devices_for(n)
    if road_axes is None:
        f = jax.vmap(lambda p, r, q0, qd0: one(p, r, road, q0, qd0)[0], in_axes=(p_ax, r_ax, 0, 0))
        axes = (p_ax, r_ax)
    else:
        leaves, treedef = jax.tree_util.tree_flatten(road)
        flags = jax.tree_util.tree_leaves(road_axes, is_leaf=lambda a: a is None)

        def member_road(varying):
            it = iter(varying)
            return treedef.unflatten([next(it) if a == 0 else x for x, a in zip(leaves, flags)])

        f = jax.vmap(lambda p, r, rd, q0, qd0: one(p, r, member_road(rd), q0, qd0)[0], in_axes=(p_ax, r_ax, 0, 0, 0))
        axes = (p_ax, r_ax, [0] * sum(a == 0 for a in flags))
    if len(devs) == 1:
        return jax.jit(f), devs
    split, same = mesh_shardings(devs, "member")
    # None (a leaf shared by every member) is a leaf here, not an empty subtree: it is replicated
    shard = lambda ax: jax.tree_util.tree_map(lambda a: split if a == 0 else same, ax, is_leaf=lambda a: a is None)  # noqa: E731
    run = jax.jit(f, in_shardings=tuple(shard(a) for a in axes) + (split, split), out_shardings=split)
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
    | `members` | per member: `speed_kmh`, `load_N`, `theta_rad`, `deflection_m`, `dt_limit_s`, `dt_own_s` (its own stable step; None where not solved: `shapes`) |
    | `dt`, `steps` | s, the common step; steps per run |
    | `devices` | how many JAX devices the simulations are split over |
    | `run` | the compiled, vmapped simulations (`split_run`) |
    | `road` | the leaves of the members' roads that differ between them, stacked (`roads`: `varying_leaves`), or None: the build's road for every member |

    With `pad`, `params`, `rig`, `start`, `converged` and `road` hold the padded batch (the last
    member repeated) and a call returns the `len(self)` members only.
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
    run: Any  # jitted vmapped (params, rig, [road,] q0, qd0) -> Trace, split over `devices`
    road: Any = None

    def __len__(self) -> int:
        return len(self.members)

    def __call__(self) -> Trace:
        roads = () if self.road is None else (self.road,)
        tr = self.run(self.params, self.rig, *roads, self.start.q0, self.start.qd0)
        tr = tr._replace(ok=tr.ok & self.converged)
        n = len(self.members)
        if len(self.converged) > n:  # the pad (`build_batch(pad=True)`)
            tr = jax.tree_util.tree_map(lambda x: x[:n], tr)
        return tr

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
                dt: Optional[float] = None, rigs=None, roads=None, shapes=None, pad: bool = False,
                shared_params: bool = True) -> FlexBatch:
    """A `FlexBatch` of the flexible ring build `b`: members vary `params` (parameter sets),
    `speeds_kmh` (km/h), `loads` (N) and `thetas` (rad, the rim and belt turned forward: the
    segments' phase). Each is a sequence of B values or one value (or None: the build's) for
    every member. `dt` (s): the common step (default: the shortest member's stable step).

    Beyond the build's variations: `rigs` (each member's `FlexRig`, instead of the build's rig at
    `speeds_kmh` and `loads`), `roads` (each member's road, of the build's road type on one grid;
    the build's speed range then does not apply), `shapes` (each member's static shape at rim
    position 0 on a flat road, `static_solve`: moved to its rig's start with the steady-rolling
    velocities, instead of its own solve and refinement; needs `dt`, which is then not checked
    against the members' stability limits), `pad` and `shared_params`. See the module docstring.
    """
    from .equations import RIM_X
    from .integrator import make_flex_simulator, rolling_start, stable_step
    from .model import FlexStart, settled_start
    from .static import longest_step, static_solve, stiffness_from

    if b.model.name != "flexring":
        raise ValueError(f"build_batch: model = {b.model.name!r}; the batch is the flexible ring's (model flexring)")
    if rigs is not None and (speeds_kmh is not None or loads is not None):
        raise ValueError("rigs: give the members' rigs, or their speeds_kmh and loads, not both")
    if shapes is not None and (dt is None or thetas is not None):
        raise ValueError("shapes: the members' static shapes need the common step dt and take no thetas "
                         "(turn the shapes themselves)")
    scn = b.scenario
    n = _count(params, speeds_kmh, loads, thetas, rigs, roads, shapes)
    if params is not None and not isinstance(params, (list, tuple)):
        params = [params]
    ps = [b.params if x is None else x for x in _broadcast("params", params, n)]
    if rigs is None:
        speeds = [scn.speed_kmh if x is None else float(x) for x in _broadcast("speeds_kmh", speeds_kmh, n)]
        if loads is not None and b.rig.quarter_car:
            raise ValueError("loads: the quarter car's static load is its masses' weight; vary the load on the "
                             "fixed axle or the drum")
        lds = [float(b.rig.load) if x is None else float(x) for x in _broadcast("loads", loads, n)]
    else:
        rigs = _broadcast("rigs", list(rigs), n)
        speeds = [ms_to_kmh(float(r.speed)) for r in rigs]
        lds = [float(r.load) for r in rigs]
    ths = [0.0 if x is None else float(x) for x in _broadcast("thetas", thetas, n)]
    lo, hi = b.speed_range_kmh
    for i, (v, f) in enumerate(zip(speeds, lds)):
        if not (math.isfinite(v) and (roads is not None or lo * (1 - 1e-12) <= v <= hi * (1 + 1e-12))):
            raise ValueError(f"speeds_kmh[{i}] = {v!r} must lie within {lo:g} .. {hi:g} km/h (the build's road)")
        if not (math.isfinite(f) and f > 0):
            raise ValueError(f"loads[{i}] = {f!r} must be a finite number > 0")
    if rigs is None:
        # km/h -> m/s as `Scenario.speed` does (speed_kmh / 3.6), so the build's own speed is its rig's, bit for bit
        rigs = [eqx.tree_at(lambda r: r.load, b.model.rig_at(b, kmh_to_ms(v)), f) for v, f in zip(speeds, lds)]
    n_run = padded_size(n) if pad else n  # members simulated: the pad repeats the last one

    def padded(xs):
        return list(xs) + [xs[-1]] * (n_run - n)

    p_st, p_ax = stack_members(padded(ps), share=shared_params)
    r_st, r_ax = stack_members(padded(rigs))
    if roads is None:
        road, road_ax, road_args = b.road, None, ()
    else:
        road, road_ax = stack_members(padded(_broadcast("roads", list(roads), n)))
        road_args = (varying_leaves(road, road_ax),)
    # the simulations at the build's step (the common one unless a member needs a shorter step or
    # `dt` says otherwise) compile on another thread while the members' starts are solved: XLA's
    # compiler and the Newton iterations keep two cores busy; compiling populates `run`'s cache
    guess, devs = split_run(b.solver.run, b.solver.ts, road, (p_ax, r_ax), n_run, road_ax)
    compiling = None
    if shapes is None and (dt is None or dt == b.dt):
        spec = jax.ShapeDtypeStruct((n_run, b.solver.run.n_coords), jnp.asarray(b.extra.q0).dtype)
        pool = ThreadPoolExecutor(1)
        compiling = pool.submit(lambda: guess.lower(p_st, r_st, *road_args, spec, spec).compile())
        pool.shutdown(wait=False)
    q0, qd0, conv, info, limits = [], [], [], [], []
    if shapes is None:
        # each member's start and stable step: the build's compiled Newton loop, once per member
        # (build time, not the hot path; vmapping it would only compile it again)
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
        own = [stable_step(float(lim), scn.sample_rate) for lim in limits]
    else:
        # each member's shape moved to its start (exact on a flat lead-in) with the rolling velocities
        for p, r, q in zip(ps, rigs, _broadcast("shapes", list(shapes), n)):
            speed, x = float(r.speed), float(r.x_start)
            qd0.append(rolling_start(p, q, speed, speed / float(p.r_belt)))
            q0.append(jnp.asarray(q).at[: 2 * p.n_seg: 2].add(x).at[RIM_X].add(x))
            conv.append(True)
            info.append({"deflection_m": None})
        limits = own = [None] * n
    q0, qd0 = jnp.stack(padded(q0)), jnp.stack(padded(qd0))
    if dt is None:
        dt = float(scn.dt) if scn.dt is not None else min(own)
    bad = [i for i, lim in enumerate(limits) if lim is not None and dt > lim]
    if bad:
        i = bad[0]
        raise ValueError(f"dt = {dt:g} s is more than the integrator survives for member {i} (its stability "
                         f"limit is {limits[i]:.3g} s)")
    if dt == b.dt:
        if compiling is not None:
            compiling.result()  # raises what compiling raised
        sim, run = b.solver.run, guess
    else:  # another step than the build's (the compilation above is not used); the batch's own simulator
        # returns no states (`split_run` drops them; sampling them took a tenth of the run)
        sim = make_flex_simulator(b.params, b.rig, scn.duration, scn.sample_rate, dt)
        run, devs = split_run(sim, b.solver.ts, road, (p_ax, r_ax), n_run, road_ax)
    start = FlexStart(q0, qd0)
    members = tuple({"speed_kmh": v, "load_N": f_, "theta_rad": th, "deflection_m": inf["deflection_m"],
                     "dt_limit_s": None if lim is None else float(lim), "dt_own_s": o}
                    for v, f_, th, inf, lim, o in zip(speeds, lds, ths, info, limits, own))
    steps = sim.steps_per_sample * (len(b.solver.ts) - 1)
    return FlexBatch(b, p_st, r_st, start, np.array(padded(conv)), (p_ax, r_ax), members, float(sim.dt), steps,
                     len(devs), run, None if roads is None else road_args[0])
