r"""The one model interface: `AbstractTyreModel`, the `Built` test it makes, and the registry.

Every tyre model (the rigid ring RRT10/RRT8/RRT7, the flexible ring, any later one)
implements [`AbstractTyreModel`][], an abstract `equinox.Module`, and is reached only
through it: fit, sensitivity, modes, the command line and the experiments never ask which
model they hold. A model supplies

| method | what it gives |
|---|---|
| `default_params(scn)` | its parameter pytree for the scenario's tyre at its load (and the quarter car's, if any) |
| `road_for(scn, profile, params)` | the road representation it needs (the cams' effective road, or the profile itself) |
| `start(b, params, rig)` | the static (or steady-rolling) state on the rig |
| `stable_step(scn, params, rig, road)` | the integration step it survives |
| `solve(b, params, rig, mode)` | the solve to a [`Trace`][jaxtyre.trace.Trace] |
| `build(scn)` | all of the above, validated, as a [`Built`][] |
| `modes(b)` | natural frequencies, damping and labels of the linearised model |

**Runtime data are leaves.** A `Built` holds the parameters, the rig (speed $V$ m/s,
load N, start position) and the road as pytree leaves, never as closed-over constants, so
`jax.vmap` maps over any of them: `jax.vmap(lambda v: b(speed_kmh=v).Fz.max())(speeds)`
is one compiled, vectorised solve. Everything static (the step, the output grid, the
couplings) sits in static fields: one compilation per shape.

**Speeds.** `b(speed_kmh=v)` re-derives the rig at speed `v` inside the trace: the start
position ($x_0 = -V t_\mathrm{obstacle}$ for a built-in obstacle) and the rolling start.
The road is built long enough for `Scenario.max_speed_kmh` (default four times
`speed_kmh`), and the integration may skip the flat lead-in only where that holds for
the slowest speed, `speed_kmh`: a call outside `[speed_kmh, max_speed_kmh]` returns a
trace with `ok = False`.

**Differentiation.** `b(params)` is differentiable in reverse mode (`jax.grad`,
`jax.jacrev`); `b(params, mode="forward")` in forward mode (`jax.jvp`, `jax.jacfwd`).
The rigid ring solves with diffrax, whose checkpointed adjoint is reverse-only and whose
`ForwardMode` forward-only; the flexible ring's `lax.scan` takes either (`mode` is then
ignored).

Adding a model = one module under `models/` and one entry in `MODELS` below.
"""

from __future__ import annotations

import abc
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .batching import same_leaf
from .constants import kmh_to_ms_by_factor
from .trace import Trace

__all__ = ["AbstractTyreModel", "Built", "Trace", "modes", "solve_stacked", "solve_stacked_flat", "stack_groups",
           "stacked_solve"]

DIFF_MODES = ("reverse", "forward")


class Built(eqx.Module):
    r"""A test ready to run: model, scenario, parameters, rig and road, and the compiled solve.

    Call it: `b()` runs the scenario as built; `b(params)` another parameter set (same
    compiled function); `b(speed_kmh=v)` another speed (a JAX value: vmap it);
    `b(params, mode="forward")` the forward-mode differentiable solve. Returns a `Trace`
    (SI: t s, x m, Fx N, Fz N, ...; `ok` False where the solve failed).

    | field | meaning |
    |---|---|
    | `model` | the `AbstractTyreModel` (static) |
    | `scenario` | the validated `Scenario` (static) |
    | `params` | the model's parameter pytree (`TyreParams`, `FlexRingParams`, ...) |
    | `rig` | the rig data: speed (m/s), load (N), start position (m): pytree leaves |
    | `road` | the road representation the model needs (pytree) |
    | `profile` | the road profile itself (m) |
    | `feature_road` | the cams' effective road: where the road is not flat (feature windows) |
    | `extra` | what else the model needs at run time (quarter car, start shape ...) |
    | `dt` | s, integration step; `t_start` s, integration starts here |
    | `solver` | the model's compiled solve functions (static) |
    | `info` | static facts of the build (tuple of (name, value)) |
    """

    model: "AbstractTyreModel" = eqx.field(static=True)
    scenario: Any = eqx.field(static=True)
    params: Any
    rig: Any
    road: Any
    profile: Any
    feature_road: Any
    extra: Any
    dt: float = eqx.field(static=True)
    t_start: float = eqx.field(static=True)
    solver: Any = eqx.field(static=True)
    info: tuple = eqx.field(static=True, default=())

    def __call__(self, params=None, *, speed_kmh=None, mode: str = "reverse") -> Trace:
        if mode not in DIFF_MODES:
            raise ValueError(f"mode = {mode!r} must be one of {', '.join(DIFF_MODES)}")
        p = self.params if params is None else params
        rig = self.rig if speed_kmh is None else self.rig_at(speed_kmh)
        tr = self.model.solve(self, p, rig, mode)
        if speed_kmh is not None:
            v = jnp.asarray(speed_kmh, dtype=float)
            lo, hi = self.speed_range_kmh
            inside = (v >= lo * (1 - 1e-12)) & (v <= hi * (1 + 1e-12))
            tr = tr._replace(ok=tr.ok & inside)
        return tr

    def rig_at(self, speed_kmh):
        """The rig at another speed (km/h; may be a JAX value)."""
        return self.model.rig_at(self, kmh_to_ms_by_factor(jnp.asarray(speed_kmh, dtype=float)))

    @property
    def speed_range_kmh(self) -> tuple[float, float]:
        """Speeds `b(speed_kmh=...)` may take (km/h); see the module docstring."""
        return dict(self.info)["speed_range_kmh"]

    @property
    def info_dict(self) -> dict:
        """`info` as a dict."""
        return dict(self.info)

    @property
    def x_start(self) -> float:
        """m, the wheel centre's position at t = 0 (as built)."""
        return float(self.rig.x_start)

    @property
    def speed(self) -> float:
        """m/s, the forward speed as built."""
        return float(self.rig.speed)


def check_distinct(names: tuple, label: str) -> tuple:
    """`names` if at least one and none twice, else ValueError starting with `label` ("free = ")."""
    if len(set(names)) != len(names):
        raise ValueError(f"{label}{','.join(names)}: a name is given twice")
    if not names:
        raise ValueError(f"{label.rstrip(' =')}: at least one parameter is needed")
    return names


class AbstractTyreModel(eqx.Module):
    r"""What every tyre model supplies (see the module docstring for the table).

    Implementations are `equinox.Module`s whose fields are static data (a model variant is
    data: RRT8 is the rigid ring with the rotation rigid, not a copied file).
    """

    name: eqx.AbstractVar[str]

    @abc.abstractmethod
    def default_params(self, scn) -> tuple[Any, Any]:
        """`(params, extra)` for the scenario's tyre at its load; `extra` e.g. the quarter car (or None)."""

    @abc.abstractmethod
    def road_for(self, scn, profile, params):
        """The road representation this model touches, built from the profile (m)."""

    @abc.abstractmethod
    def start(self, b: Built, params, rig):
        """The initial state on the rig (static equilibrium, or steady rolling)."""

    @abc.abstractmethod
    def stable_step(self, scn, params, rig, road) -> float:
        """The integration step (s) for the scenario: `scn.dt` checked, or the model's own."""

    @abc.abstractmethod
    def solve(self, b: Built, params, rig, mode: str) -> Trace:
        """Integrate the test to a `Trace` (pure; jit, vmap and differentiate it)."""

    @abc.abstractmethod
    def rig_at(self, b: Built, speed):
        """`b.rig` at another forward speed (m/s; a JAX value)."""

    @abc.abstractmethod
    def build(self, scn) -> Built:
        """Validate `scn` (ValueError naming the field and the rule) and build the test."""

    @abc.abstractmethod
    def modes(self, b: Built) -> dict[str, list[dict]]:
        """Modes of the linearised model: `{condition: [{name, frequency_hz, damping_ratio, ...}]}`."""

    @abc.abstractmethod
    def param_names(self) -> tuple[str, ...]:
        """Every parameter that shapes the response (candidates for `fit(free=...)`)."""

    @abc.abstractmethod
    def default_free(self) -> tuple[str, ...]:
        """The parameters `fit` and `jacobian` take when none are named."""

    def options(self) -> tuple[str, ...]:
        """The `Scenario` model options (`scenario.MODEL_OPTIONS`) this model reads; `build` refuses
        any other set away from its default (`scenario.check_common`). Default: none."""
        return ()

    def build_alike(self, scns, geometry: dict | None = None) -> list[Built]:
        """Builds of tests that differ only in speed and load; a model that can make them share
        one `solver` object (the same statics: step, grid, start) does, and `solve_stacked`
        then runs them as one vmapped solve. Default: `build` each (nothing shared)."""
        if geometry:
            raise ValueError(f"model {self.name} has no cam geometry to rebuild in the solve")
        return [self.build(s) for s in scns]

    def solve_inputs(self, b: Built) -> Built:
        """`b` with only what `solve(b, params, rig, mode)` reads (fields it never reads may be
        None): `solve_stacked` batches no more than that. Default: `b` whole."""
        return b

    def summary(self, b: Built) -> dict:
        """What `simulate`'s summary.json says of this model's build (parameters, solver ...)."""
        return {}

    def figures(self, b: Built, tr: Trace) -> dict:
        """Extra figures `simulate` writes for this model: `{file name: matplotlib Figure}`."""
        return {}

    def fit_names(self, names) -> tuple[str, ...]:
        """The free names as the fit takes them: a variant may drop names it removes (RRT8 has
        no k_theta). Default: `names` as given."""
        return tuple(names)

    def default_bounds(self, name: str, value: float) -> tuple[float, float]:
        """Search bounds of parameter `name` around its value: default a factor 3 either side."""
        return value / 3.0, value * 3.0

    def fit_geometry(self, scn, free, bounds: dict | None = None) -> dict | None:
        """`{name: (lower, upper)}` of the free parameters that reshape the build itself (the rigid
        ring's enveloping cams, rebuilt inside the solve: `build(scn, geometry=...)`); None
        when none of `free` does. Default: None (a model whose parameters all act at run time)."""
        return None

    def free_geometry(self) -> dict:
        """`{name: (lower, upper)}` of the build-reshaping parameters this model instance was
        built with free (`fit_geometry`); default {}."""
        return {}

    def geometry_ratios(self, scn, params, geometry: dict) -> dict | None:
        """The dimensionless geometry the free `geometry` follows at each test's load (the rigid
        ring's MF-Swift ratios: `identify.Space`), or None. Default: None."""
        return None

    def check_free(self, names) -> tuple[str, ...]:
        """`names` if all may be fitted, else ValueError naming the first that may not."""
        names = tuple(names)
        allowed = self.param_names()
        for n in names:
            if n not in allowed:
                raise ValueError(f"free = {n!r} is not a fittable parameter of model {self.name} "
                                 f"(fittable: {', '.join(allowed)})")
        return check_distinct(names, "free = ")


def _leaf_sig(b: Built):
    return [(jnp.shape(x), jnp.result_type(x)) for x in jax.tree_util.tree_leaves(b)]


def stack_groups(builts) -> list[list[int]]:
    """`builts` (indices, in order) in groups that `solve_stacked` can run as one solve: builds
    that share one `solver` object (`AbstractTyreModel.build_alike`) and whose leaves have
    the same shapes and dtypes. A build alone is a group of one."""
    groups = []
    for i, b in enumerate(builts):
        for g in groups:
            if builts[g[0]].solver is b.solver and _leaf_sig(builts[g[0]]) == _leaf_sig(b):
                g.append(i)
                break
        else:
            groups.append([i])
    return groups


def solve_stacked(builts, params, mode: str = "reverse") -> Trace:
    r"""The builds of one `stack_groups` group solved as one vmapped solve: `params` is their
    parameter pytrees stacked on a leading axis (one per build, in order), and so is every leaf
    of the returned `Trace`.

    The first build's static fields (model, step, start, output grid, solver) serve all: that
    is what sharing one `solver` object promises; each build brings its own leaves (rig:
    speed, load, start position; road; extra).
    """
    solve, leaves = stacked_solve(builts, mode)
    return solve(leaves, params)


def stacked_solve(builts, mode: str = "reverse"):
    """`(solve, leaves)`: `solve_stacked` not yet applied, for a caller that compiles it or splits it
    over devices itself (`jaxtyre.sharding`): `solve(leaves, params) -> Trace` is pure (jit it;
    every argument has the builds along its leading axis) and `leaves` are the builds' leaves
    (what their solves read, `solve_inputs`) stacked; `solve_stacked(builts, params)` is
    `solve(leaves, params)`."""
    builts, one = _stackable(builts, mode)
    leaves = [_stack(xs) for xs in zip(*(jax.tree_util.tree_leaves(b) for b in builts))]
    return jax.vmap(one), leaves


def _stack(xs):
    """One leaf of every build stacked on a new leading axis (NumPy arrays on the host first: one copy)."""
    if all(isinstance(x, np.ndarray) for x in xs):
        return jnp.asarray(np.stack(xs))
    return jnp.stack([jnp.asarray(x) for x in xs])


def _stackable(builts, mode: str):
    """The builds as their solves read them (`solve_inputs`), checked to share one solver and
    leaf shapes, and `one(leaves, params) -> Trace`: the first build's statics with `leaves`."""
    builts = [b.model.solve_inputs(b) for b in builts]
    ref = builts[0]
    treedef = jax.tree_util.tree_structure(ref)
    for b in builts[1:]:
        if b.solver is not ref.solver or _leaf_sig(b) != _leaf_sig(ref):
            raise ValueError("solve_stacked: the builds do not share one solver and leaf shapes (stack_groups)")

    def one(ls, p):
        b = jax.tree_util.tree_unflatten(treedef, ls)
        return b.model.solve(b, p, b.rig, mode)

    return builts, one


def solve_stacked_flat(builts, params, n: int, mode: str = "reverse", param_axes=None) -> Trace:
    r"""`solve_stacked` for `n` members at once, as one flat batch: `params` has the leading axis
    `n * len(builts)`, member-major (entry `m * len(builts) + k` is member `m` on build `k`), and
    so has every leaf of the returned `Trace`.

    A leaf that every build holds alike (the same road profile, say) is passed once, unbatched;
    one that differs (speed, load, start, a per-load road) is tiled over the members. Tiling
    copies it `n` times, so when that would exceed `FLAT_TILE_BYTES` the members are mapped
    over `solve_stacked` instead (nested: the same values).

    `param_axes` (a pytree like `params` of 0 and None, `jax.vmap`'s `in_axes`): None marks a
    parameter that every member and build shares, passed once (`jaxtyre.batching`); default
    every leaf batched.
    """
    builts, one = _stackable(builts, mode)
    G = len(builts)
    columns = list(zip(*(jax.tree_util.tree_leaves(b) for b in builts)))
    same = [all(same_leaf(x, xs[0]) for x in xs[1:]) for xs in columns]
    tiled = sum(int(np.prod(jnp.shape(xs[0]))) * jnp.result_type(xs[0]).itemsize
                for xs, s in zip(columns, same) if not s) * n * G
    if tiled > FLAT_TILE_BYTES:
        if param_axes is not None:  # the nested map takes every leaf batched
            params = jax.tree_util.tree_map(lambda a, x: x if a == 0 else jnp.broadcast_to(x, (n * G,) + jnp.shape(x)),
                                            param_axes, params, is_leaf=lambda a: a is None)
        p = jax.tree_util.tree_map(lambda x: x.reshape((n, G) + x.shape[1:]), params)
        out = jax.vmap(lambda q: solve_stacked(builts, q, mode))(p)
        return jax.tree_util.tree_map(lambda x: x.reshape((n * G,) + x.shape[2:]), out)
    leaves = [jnp.asarray(xs[0]) if s else jnp.tile(jnp.stack([jnp.asarray(x) for x in xs]),
                                                    (n,) + (1,) * jnp.ndim(xs[0]))
              for xs, s in zip(columns, same)]
    return jax.vmap(one, in_axes=([None if s else 0 for s in same], 0 if param_axes is None else param_axes))(
        leaves, params)


#: bytes of per-build leaves `solve_stacked_flat` may tile over the members (beyond: nested)
FLAT_TILE_BYTES = 64 * 2**20


def modes(b: Built) -> dict[str, list[dict]]:
    """Natural frequencies (Hz), damping ratios and labels of the built test's linearised model,
    by condition (`unloaded`: clamped rim off the road; `loaded`: on the rig at its load)."""
    return b.model.modes(b)
