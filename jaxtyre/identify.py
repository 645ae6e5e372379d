r"""Identification: population search (evosax) over log-parameters, then a local refinement
(Levenberg-Marquardt, optimistix; or Adam, optax).

**Search space.** The free parameters $\theta_j$ are searched in normalised log
coordinates $u_j \in [0, 1]$, $\ln\theta_j = \ln l_j + u_j(\ln h_j - \ln l_j)$, with bounds
$[l_j, h_j]$ (default as the seed paper: stiffnesses $1 \dots 10^8$, dampers
$1 \dots 10^4$, SI). The other parameters stay at the tyre's values. A contact-length
coefficient whose lower bound is 0 (`q_ra1`, `q_ra2`, `LINEAR_FROM_ZERO`) is searched in
the linear coordinate $\theta_j = l_j + u_j (h_j - l_j)$. The enveloping geometry may be free
in its dimensionless form (`models.rigid_ring_ratios`): each member's cams and contact
half length are then rebuilt at each test's load.

**Series pairs** (`series`, e.g. `(("k_z", "k_vr"), ("k_x", "k_cr"))`): two springs in series
are searched as their series stiffness and their ratio, $K = (1/k_a + 1/k_b)^{-1}$ and
$r = k_a / k_b$, both in normalised log coordinates, so that the well-determined combination
(the static stiffness the load fixes) is one coordinate and the poorly determined split the
other; back, $k_a = K(1 + r)$, $k_b = K(1 + 1/r)$. The pair's box is the image of the two
springs' bounds: $K \in [K(l_a, l_b), K(h_a, h_b)]$, $r \in [l_a/h_b,\ h_a/l_b]$.

**Population search.** CMA-ES (default) or a simple genetic algorithm (the seed's
method), from `evosax`, started at the tyre's values with step `std0` in $u$. The whole
population is evaluated by one jitted, `vmap`-ed call of every test's simulation,
sharded over `jax.devices()` along the population axis (a `Mesh` with axis `"pop"`).
A member whose simulation fails or gives a non-finite loss scores `PENALTY`
(large and finite, so the search statistics stay finite).

**Refinement.** Levenberg-Marquardt (`lm_solve`, `refine_lm`: optimistix, the default) on
the smooth loss written as a residual vector (`make_residuals`), from the search's best, in
$z = \operatorname{logit} u$; or Adam (`refine`: optax) on the smooth loss from the
`n_starts` best members, all starts in one `vmap`-ed value-and-gradient call per step. Either
result is kept only if its *exact* loss beats the search's best.

**Reproducibility.** Every random draw comes from `jax.random.fold_in(key, generation)`;
after each generation the search state is written atomically to a checkpoint, and
`resume` continues from it to exactly the result of an uninterrupted run.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import os
import tempfile
import time
from typing import Callable, Optional

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .batching import same_leaf, varies
from .distributed import on_main
from .sharding import devices_for, mesh_shardings
from .io.results import OutputError
from .loss import LOSS_KINDS, Target, force_residuals, loss, make_target
from .loss import residuals as loss_residuals
from .model import solve_stacked, solve_stacked_flat, stack_groups


PENALTY = 1.0e6
ALGORITHMS = ("cma-es", "ga")


# ----------------------------------------------------------------------------- bounds

def default_bounds(name: str, value: float) -> tuple[float, float]:
    """Bounds of a parameter no model names: a factor 3 either side (`AbstractTyreModel.default_bounds`)."""
    return value / 3.0, value * 3.0


#: Names that may have a lower bound of 0, searched in a linear coordinate then (the
#: contact-length coefficients: MF-Swift's law with one of its two terms absent).
LINEAR_FROM_ZERO = ("q_ra1", "q_ra2")

@dataclasses.dataclass(frozen=True)
class Space:
    """Normalised log coordinates for the free parameters (see the module docstring).

    With `ratios` (the six dimensionless geometry values of `models.rigid_ring_ratios`, as
    `((name, default), ...)`), every member's cams and contact half length are rebuilt from
    them at each test's load (`to_params(u, base, load)`); free ratio names take their value
    from `u`, the others keep their default.
    """

    names: tuple
    lo: np.ndarray  # ln lower bounds
    hi: np.ndarray  # ln upper bounds
    ratios: tuple = ()  # ((name, value), ...): the geometry ratios, when the cams follow them
    linear: tuple = ()  # per name: True where the coordinate is linear (a lower bound of 0)
    pairs: tuple = ()  # ((i, j), ...): coordinates i, j are ln(series stiffness), ln(k_i / k_j)

    @staticmethod
    def make(base, names, bounds: Optional[dict] = None, check: Optional[Callable] = None,
             ratios: Optional[dict] = None, series: tuple = (), bounds_of: Optional[Callable] = None) -> "Space":
        """The space of `names` around `base` (any parameter pytree with `.replace`);
        `check(names)` validates the names (default: none); `bounds_of(name, value)` the default
        bounds (the model's `default_bounds`; default a factor 3 either side);
        `ratios` {name: value}: the geometry ratios (all six) when any may be free;
        `series` ((a, b), ...): free spring pairs searched as series stiffness and ratio."""
        from .models.rigid_ring.ratios import RATIO_NAMES, check_ratio_bounds
        from .models.rigid_ring.ratios import default_bounds as ratio_bounds

        names = tuple(names) if check is None else check(names)
        bounds_of = default_bounds if bounds_of is None else bounds_of
        bounds = dict(bounds or {})
        for n in bounds:
            if n not in names:
                raise ValueError(f"--bounds: {n!r} is not a free parameter (free: {', '.join(names)})")
        ratios = dict(ratios or {})
        if any(n in RATIO_NAMES for n in names) and set(ratios) != set(RATIO_NAMES):
            raise ValueError(f"free = {', '.join(n for n in names if n in RATIO_NAMES)}: a geometry ratio needs "
                             f"the tyre's six ratios ({', '.join(RATIO_NAMES)})")
        check_ratio_bounds({n: b for n, b in bounds.items() if n in RATIO_NAMES})
        lo, hi, linear = [], [], []
        for n in names:
            v = float(ratios[n]) if n in RATIO_NAMES else float(getattr(base, n))
            a, b = bounds.get(n) or (ratio_bounds(n, v) if n in RATIO_NAMES else bounds_of(n, v))
            lin = n in LINEAR_FROM_ZERO and a == 0
            if not (np.isfinite(a) and np.isfinite(b) and (0 <= a < b if lin else 0 < a < b)):
                raise ValueError(f"--bounds: {n} = [{a:g}, {b:g}] must satisfy 0 < lower < upper")
            lo.append(a if lin else np.log(a))
            hi.append(b if lin else np.log(b))
            linear.append(lin)
        order = tuple((n, float(ratios[n])) for n in RATIO_NAMES) if ratios else ()
        pairs = check_series(series, names, linear)
        lo, hi = np.array(lo), np.array(hi)
        for i, j in pairs:  # (ln k_i, ln k_j) boxes -> (ln K, ln r) boxes
            (li, hi_i), (lj, hj) = (lo[i], hi[i]), (lo[j], hi[j])
            lo[i], hi[i] = _ln_series(li, lj), _ln_series(hi_i, hj)
            lo[j], hi[j] = li - hj, hi_i - lj
        return Space(names, lo, hi, order, tuple(linear), pairs)

    @property
    def dim(self) -> int:
        return len(self.names)

    def _is_linear(self):
        return np.array(self.linear if self.linear else (False,) * self.dim)

    def values(self, u) -> dict:
        """{name: value} of the free parameters at `u`."""
        u = jnp.clip(u, 0.0, 1.0)
        x = self.lo + u * (self.hi - self.lo)
        for i, j in self.pairs:  # ln k_i = ln K + ln(1 + r), ln k_j = ln K + ln(1 + 1/r)
            ln_k, ln_r = x[i], x[j]
            x = x.at[i].set(ln_k + jnp.logaddexp(0.0, ln_r)).at[j].set(ln_k + jnp.logaddexp(0.0, -ln_r))
        vals = jnp.where(self._is_linear(), x, jnp.exp(x))
        return {n: vals[i] for i, n in enumerate(self.names)}

    def geometry(self, u) -> dict:
        """The six geometry ratios at `u` (free ones from `u`, the others their defaults); {} without."""
        if not self.ratios:
            return {}
        out = dict(self.ratios)
        out.update({n: v for n, v in self.values(u).items() if n in out})
        return out

    def to_params(self, u, base, load=None):
        """`base` with the free parameters at `u`; with `ratios`, the cams and contact half length
        rebuilt at `load` (N, the test's static load; needed then)."""
        vals = self.values(u)
        plain = {n: v for n, v in vals.items() if n not in dict(self.ratios)}
        p = base.replace(**plain) if plain else base
        if self.ratios:
            from .models.rigid_ring.ratios import apply_ratios

            if load is None:
                raise ValueError("Space.to_params: the geometry ratios need the test's load")
            p = apply_ratios(p, load, self.geometry(u))
        return p

    def from_params(self, p, ratios: Optional[dict] = None) -> np.ndarray:
        """The coordinates of `p` (geometry ratios from `ratios`, default the space's own)."""
        r = dict(self.ratios)
        r.update(ratios or {})
        v = np.array([float(r[n]) if n in r else float(getattr(p, n)) for n in self.names])
        lin = self._is_linear()
        x = np.where(lin, v, np.log(np.where(lin, 1.0, v)))
        for i, j in self.pairs:
            x[i], x[j] = _ln_series(x[i], x[j]), x[i] - x[j]
        return np.clip((x - self.lo) / (self.hi - self.lo), 0.0, 1.0)


def _ln_series(ln_a, ln_b):
    """ln of the series stiffness of exp(ln_a) and exp(ln_b): -ln(e^-ln_a + e^-ln_b)."""
    return -np.logaddexp(-ln_a, -ln_b)


#: The rigid ring's springs in series under a static load: vertical k_z - k_vr, longitudinal k_x - k_cr.
SERIES_PAIRS = (("k_z", "k_vr"), ("k_x", "k_cr"))


def check_series(series, names, linear=None) -> tuple:
    """Index pairs of `series` ((a, b), ...) into `names`; both free, log coordinates, each once."""
    out, used = [], set()
    for pair in series:
        if len(pair) != 2:
            raise ValueError(f"--series {pair!r}: a pair names two springs, a:b")
        a, b = pair
        for n in (a, b):
            if n not in names:
                raise ValueError(f"--series {a}:{b}: {n} is not free (free: {', '.join(names)})")
            if n in used or a == b:
                raise ValueError(f"--series {a}:{b}: {n} is in more than one pair")
            if linear is not None and linear[names.index(n)]:
                raise ValueError(f"--series {a}:{b}: {n} is searched linearly from 0; a pair needs log coordinates")
        used |= {a, b}
        out.append((names.index(a), names.index(b)))
    return tuple(out)


def load_bounds(path: str) -> dict:
    """A TOML file of `name = [lower, upper]` (SI)."""
    import tomllib

    try:
        with open(path, "rb") as fh:
            d = tomllib.load(fh)
    except FileNotFoundError:
        raise ValueError(f"--bounds {path!r}: no such file") from None
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"--bounds {path}: not valid TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise ValueError(f"--bounds {path}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    out = {}
    for n, v in d.items():
        if not (isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
            raise ValueError(f"--bounds {path}: {n} = {v!r} must be [lower, upper]")
        try:
            a, b = float(v[0]), float(v[1])
        except OverflowError:
            raise ValueError(f"--bounds {path}: {n}: an integer beyond the float range; the bounds must be finite") from None
        if not (np.isfinite(a) and np.isfinite(b) and (0 <= a < b if n in LINEAR_FROM_ZERO else 0 < a < b)):
            rule = "0 <= lower < upper" if n in LINEAR_FROM_ZERO else "0 < lower < upper"
            raise ValueError(f"--bounds {path}: {n} = [{a:g}, {b:g}] must satisfy {rule}")
        out[n] = (a, b)
    return out


# ----------------------------------------------------------------------------- objective

@dataclasses.dataclass
class Test:
    """One measured test: its built scenario (simulator, road, rig) and its target."""

    name: str
    built: object  # model.Built
    target: Target
    offset: tuple = (0.0, 0.0)  # (dFx, dFz) N added to the measurement (`measurement.steady_offsets`)

    def forces(self, p, forward_mode: bool = False, built=None):
        """Simulated (Fx, Fz) at the measured sample times, and the solver's ok flag (`built`: this
        test's build in another precision, `identify.in_precision`)."""
        tr = (self.built if built is None else built)(p, mode="forward" if forward_mode else "reverse")
        return self.at_samples(tr)

    def at_samples(self, tr):
        """`(Fx, Fz, ok)` of the trace `tr` at the measured sample times."""
        return jnp.interp(self.target.t, tr.t, tr.Fx), jnp.interp(self.target.t, tr.t, tr.Fz), tr.ok


PRECISIONS = ("float64", "float32")


def in_precision(tree, precision: str):
    """`tree` with every floating leaf (arrays and Python floats) in `precision` ("float64": unchanged);
    static fields, integers and booleans stay."""
    if precision == "float64":
        return tree
    if precision not in PRECISIONS:
        raise ValueError(f"precision {precision!r} must be one of {', '.join(PRECISIONS)}")
    dtype = jnp.dtype(precision)

    def cast(x):
        if isinstance(x, float):
            return jnp.asarray(x, dtype=dtype)
        return x.astype(dtype) if hasattr(x, "dtype") and jnp.issubdtype(x.dtype, jnp.floating) else x

    return jax.tree_util.tree_map(cast, tree)


def simulate_tests(tests, space: Space, forward_mode: bool = False, precision: str = "float64", runs=None,
                   groups=None) -> Callable:
    """`simulated(u)`: every test's `(Fx, Fz, ok)` at its samples, in the tests' order, the free
    parameters at `u` on each test's own tyre (the load-dependent ones: contact half length, cam
    spacing, tread mass, ... stay those of the test's load); the tests built alike solved as one
    vmapped solve (`model.solve_stacked`). `runs`, `groups`: the tests' builds in `precision` and
    their `stack_groups` (default: made here)."""
    runs = [in_precision(t.built, precision) for t in tests] if runs is None else runs
    groups = stack_groups(runs) if groups is None else groups
    mode = "forward" if forward_mode else "reverse"

    def simulated(u):
        ps = [in_precision(space.to_params(u, t.built.params, t.built.scenario.load), precision) for t in tests]
        out = [None] * len(tests)
        for g in groups:
            if len(g) == 1:
                out[g[0]] = tests[g[0]].forces(ps[g[0]], forward_mode, runs[g[0]])
                continue
            stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[ps[i] for i in g])
            trs = solve_stacked([runs[i] for i in g], stacked, mode)
            for k, i in enumerate(g):
                out[i] = tests[i].at_samples(jax.tree_util.tree_map(lambda x: x[k], trs))
        return out

    return simulated


def make_objective(tests, space: Space, base, kind: str = "both",
                   smooth_tau: Optional[float] = None, forward_mode: bool = False,
                   with_forces: bool = False, with_exact: bool = False, precision: str = "float64") -> Callable:
    """`f(u) -> loss` summed over the tests (exact peaks if `smooth_tau` is None).

    The free parameters `u` replace those of each test's own built tyre (so tests at
    different loads keep their load-dependent parameters); `base` is not used for that.

    `forward_mode`: differentiate it with `jax.jvp` / `jax.jacfwd` (the refinement does).
    `with_exact` (with `smooth_tau`): `f(u) -> (smooth loss, exact loss)`, both from the
    same simulation (the refinement gets the exact loss of every iterate for free).
    `with_forces`: `f(u) -> (loss, forces)`, `forces` a tuple over the tests of
    `(Fx, Fz, ok)` at the measured samples (the loss is the same, bitwise; `fit` reports
    from these instead of compiling single simulations). With both: `(smooth, (exact, forces))`.
    `precision="float32"`: every test's road, rig and parameters in float32, so the whole solve
    runs in float32 (SIMD lanes twice as wide); the loss against the float64 measurement is
    still summed in float64. For ranking a population (`fit --search-precision float32`), not for
    reporting or gradients.
    """
    if kind not in LOSS_KINDS:
        raise ValueError(f"--loss {kind!r} is unknown: choose one of {', '.join(LOSS_KINDS)}")
    runs = [in_precision(t.built, precision) for t in tests]  # the solves' data in the search's precision
    # tests built alike (`fit.build_tests`: one solver for several speeds and loads) run as one
    # vmapped solve: n_tests x population members in one loop instead of n_tests loops in turn
    groups = stack_groups(runs)
    mode = "forward" if forward_mode else "reverse"

    def clean(total, ok):
        return jnp.where(ok & jnp.isfinite(total), jnp.minimum(total, PENALTY), PENALTY)

    simulated = simulate_tests(tests, space, forward_mode, precision, runs, groups)

    def params_of(t, u):
        return in_precision(space.to_params(u, t.built.params, t.built.scenario.load), precision)

    # which parameters the members' coordinates reach (the free ones, and what the geometry ratios
    # rebuild): the others are each test's own constants, passed once instead of once per member;
    # only the flat batches of tests built alike need to know (`flat_params`)
    if any(len(g) > 1 for g in groups):
        n_u = len(space.names)
        varying = [varies(lambda u, t=t: params_of(t, u), jnp.zeros(n_u)) for t in tests]
        with jax.ensure_compile_time_eval():
            fixed = [params_of(t, jnp.zeros(n_u)) for t in tests]  # only the leaves that do not vary are used

    def flat_params(g, n, U):
        """Group `g`'s parameters as one flat batch of `n x len(g)` members (member-major) and its
        `in_axes`: a leaf that varies in any test is batched; a constant one is passed once when the
        tests hold it alike, and tiled over the members when they do not (a load-dependent one)."""
        G = len(g)
        ps = [jax.vmap(lambda u, t=tests[i]: params_of(t, u))(U) for i in g]
        treedef = jax.tree_util.tree_structure(ps[0])
        columns = zip(*(jax.tree_util.tree_leaves(p) for p in ps))
        consts = zip(*(jax.tree_util.tree_leaves(fixed[i]) for i in g))
        flags = zip(*(jax.tree_util.tree_leaves(varying[i]) for i in g))
        leaves, axes = [], []
        for col, const, flag in zip(columns, consts, flags):
            if any(flag):
                leaf, axis = jnp.stack(col, axis=1).reshape((n * G,) + col[0].shape[1:]), 0
            elif all(same_leaf(c, const[0]) for c in const[1:]):
                leaf, axis = const[0], None
            else:
                leaf, axis = jnp.tile(jnp.stack(const), (n,) + (1,) * jnp.ndim(const[0])), 0
            leaves.append(leaf)
            axes.append(axis)
        return jax.tree_util.tree_unflatten(treedef, leaves), jax.tree_util.tree_unflatten(treedef, axes)

    def simulated_population(U):
        """`jax.vmap(simulated)(U)`, with each group of tests built alike as one flat batch of
        `members x tests` solves (`model.solve_stacked_flat`) instead of a `vmap` over the tests
        inside the `vmap` over the members: XLA's CPU code for two batch axes transposes between
        them (71 transposes against 4 for the demo's solve) and ran 1.5x slower. The parameters
        that no member's coordinates reach go in once (`flat_params`, `jaxtyre.batching`)."""
        n = U.shape[0]
        out = [None] * len(tests)
        for g in groups:
            if len(g) == 1:  # under vmap, what does not depend on u stays unbatched by itself
                i = g[0]
                out[i] = jax.vmap(lambda u, i=i: tests[i].forces(params_of(tests[i], u), forward_mode, runs[i]))(U)
                continue
            G = len(g)
            flat, axes = flat_params(g, n, U)
            trs = solve_stacked_flat([runs[i] for i in g], flat, n, mode, param_axes=axes)
            for k, i in enumerate(g):
                tr = jax.tree_util.tree_map(lambda x: x.reshape((n, G) + x.shape[1:])[:, k], trs)
                out[i] = jax.vmap(tests[i].at_samples)(tr)
        return out

    def combine(sims):
        total, total_exact, ok, forces = 0.0, 0.0, True, []
        for t, (fx, fz, ok_t) in zip(tests, sims):
            total = total + loss(t.target, fx, fz, kind, smooth_tau)
            if with_exact:  # no tangents needed through the exact loss
                total_exact = total_exact + loss(t.target, jax.lax.stop_gradient(fx), jax.lax.stop_gradient(fz), kind)
            ok = ok & ok_t
            forces.append((jax.lax.stop_gradient(fx), jax.lax.stop_gradient(fz), ok_t))
        out = clean(total, ok)
        aux = (clean(total_exact, ok),) if with_exact else ()
        if with_forces:
            aux = aux + (tuple(forces),)
        if not aux:
            return out
        return out, (aux[0] if len(aux) == 1 else aux)

    def f(u):
        return combine(simulated(u))

    if any(len(g) > 1 for g in groups):
        # `population_evaluator` calls this instead of `jax.vmap(f)`: the same values
        f.population = lambda U: jax.vmap(combine)(simulated_population(U))
    return f


def make_residuals(tests, space: Space, kind: str = "both", smooth_tau: Optional[float] = None,
                   forward_mode: bool = True) -> Callable:
    """`r(u) -> (residuals, ok)`: the loss of `make_objective(tests, space, ..., kind, smooth_tau)`
    as one residual vector over the tests (`loss.residuals`: `sum(r**2)` is that loss, before its
    failure penalty), for a least-squares solver (`refine_lm`). The tests built alike are solved
    as one vmapped solve, as in the objective; `ok` says whether every test's solve succeeded."""
    if kind not in LOSS_KINDS:
        raise ValueError(f"--loss {kind!r} is unknown: choose one of {', '.join(LOSS_KINDS)}")
    simulated = simulate_tests(tests, space, forward_mode)

    def r(u):
        sims = simulated(u)
        parts = [loss_residuals(t.target, fx, fz, kind, smooth_tau) for t, (fx, fz, _) in zip(tests, sims)]
        ok = jnp.all(jnp.stack([jnp.asarray(s[2]) for s in sims]))
        return jnp.concatenate(parts), ok

    return r


def make_force_residuals(tests, space: Space, forward_mode: bool = True) -> Callable:
    """`r(u) -> (residuals, ok)`: simulated minus measured Fx and Fz (N) at every sample of each
    test's window, test after test, Fx's then Fz's (`loss.force_residuals`): what
    `jaxtyre.uncertainty` estimates the noise and the covariance from. `r.groups`: per residual,
    its (test, channel) group, an index into `r.group_names` (`(test name, "Fx" | "Fz")`)."""
    simulated = simulate_tests(tests, space, forward_mode)
    groups, names = [], []
    for t in tests:
        n = int(np.count_nonzero(np.asarray(t.target.windows.test)))
        for ch in ("Fx", "Fz"):
            groups.append(np.full(n, len(names)))
            names.append((t.name, ch))

    def r(u):
        sims = simulated(u)
        parts = [x for t, (fx, fz, _) in zip(tests, sims) for x in force_residuals(t.target, fx, fz)]
        ok = jnp.all(jnp.stack([jnp.asarray(s[2]) for s in sims]))
        return jnp.concatenate(parts), ok

    r.groups = np.concatenate(groups)
    r.group_names = tuple(names)
    return r


def residual_jacobian(residuals: Callable) -> Callable:
    """Jitted `u -> (r, J, ok)`: the residuals (`make_residuals`, `make_force_residuals`, built
    with `forward_mode=True`) and their Jacobian `J[i, j] = d r_i / d u_j` by forward mode (one
    pass carries the `d` tangents, as `value_and_grad_forward`)."""
    def rj(u):
        basis = jnp.eye(u.shape[0], dtype=u.dtype)
        r, tangents, ok = jax.vmap(lambda v: jax.jvp(residuals, (u,), (v,), has_aux=True))(basis)
        return r[0], tangents.T, ok[0]

    return jax.jit(rj)


def population_evaluator(objective: Callable, population: int):
    """Jitted `F(U[N, d]) -> losses[N]`, vmapped and sharded over every JAX device.

    If `objective` returns `(loss, aux)` (`make_objective(..., with_forces=True)`), so
    does `F`, every leaf with the population axis first; `member(F, aux, i)` is member
    `i`'s aux on this process.
    The population is split over the most devices that divide it evenly (all of them
    when the population is a multiple of their number); `F.devices` says how many.

    Over several processes (`jaxtyre.distributed`) the Mesh spans every process's
    devices (the same number on each, so the population must be a multiple of the
    number of processes): every process feeds its own members from process 0's `U`
    (broadcast, so all evaluate the one population), and the losses come back
    replicated to every process (an all-gather inside the jitted call), as NumPy; the
    aux stays sharded and `member` fetches one member's.
    """
    devices = jax.devices()
    procs = jax.process_count()
    if procs == 1:
        used = devices_for(population, devices)
        n_dev = len(used)
    else:
        if population % procs:
            raise ValueError(f"--population {population} must be a multiple of the number of processes ({procs})")
        per = [[d for d in devices if d.process_index == p] for p in range(procs)]
        m = max(k for k in range(1, min(len(x) for x in per) + 1) if population % (k * procs) == 0)
        used = [d for x in per for d in x[:m]]
        n_dev = m * procs
    sharded, replicated = mesh_shardings(used, "pop")

    batched = getattr(objective, "population", None) or jax.vmap(objective)  # make_objective's flat batches
    if procs == 1:
        f = jax.jit(batched, in_shardings=sharded, out_shardings=sharded)

        def evaluate(u):
            return f(jax.device_put(jnp.asarray(u), sharded))

        evaluate.devices = n_dev
        return evaluate

    from . import distributed

    compiled = {}

    def evaluate(u):
        u = np.asarray(distributed.broadcast(np.asarray(u)))  # process 0's population on every process
        if "f" not in compiled:
            probe = jax.eval_shape(objective, jax.ShapeDtypeStruct(u.shape[1:], u.dtype))
            outs = (replicated, sharded) if isinstance(probe, tuple) else replicated
            compiled["f"] = jax.jit(batched, in_shardings=sharded, out_shardings=outs)
        out = compiled["f"](jax.make_array_from_callback(u.shape, sharded, lambda idx: u[idx]))
        if isinstance(out, tuple):
            return np.asarray(out[0].addressable_data(0)), out[1]
        return np.asarray(out.addressable_data(0))

    take = jax.jit(lambda tree, i: jax.tree_util.tree_map(lambda x: x[i], tree), out_shardings=replicated)

    def member_aux(aux, i):
        return jax.tree_util.tree_map(lambda x: np.asarray(x.addressable_data(0)), take(aux, np.int32(i)))

    evaluate.devices = n_dev
    evaluate.take = member_aux
    return evaluate


def member(evaluate, aux, i: int):
    """Member `i`'s aux output of `evaluate` (`population_evaluator`) as NumPy arrays."""
    take = getattr(evaluate, "take", None)
    if take is not None:
        return take(aux, i)
    return jax.tree_util.tree_map(lambda x: np.asarray(x)[i], aux)


# ----------------------------------------------------------------------------- search

def _make_es(algo: str, population: int, dim: int, std0: float):
    from evosax.algorithms import CMA_ES, SimpleGA

    if algo == "cma-es":
        es = CMA_ES(population_size=population, solution=jnp.zeros(dim))
        params = es.default_params.replace(std_init=std0)
        return es, params
    if algo == "ga":
        es = SimpleGA(population_size=population, solution=jnp.zeros(dim),
                      std_schedule=optax.constant_schedule(std0))
        return es, es.default_params.replace(crossover_rate=0.5)
    raise ValueError(f"--algorithm {algo!r} is unknown: choose one of {', '.join(ALGORITHMS)}")


def _init_state(es, params, algo, key, u0, evaluate, population, std0):
    """Initial search state, and how many evaluations it took."""
    if algo == "cma-es":
        return es.init(key, jnp.asarray(u0), params), 0
    pop = jnp.clip(u0 + std0 * jax.random.normal(key, (population, len(u0))), 0.0, 1.0)
    return es.init(key, pop, np.asarray(evaluate(pop)), params), population  # NumPy: see `search`


@dataclasses.dataclass
class SearchResult:
    best_u: np.ndarray
    best_loss: float
    history: list  # rows: generation, best_loss, mean_loss, diverged, wall_s
    evaluations: int
    best_aux: object = None  # the best member's aux output (forces), if `evaluate` returns one


def _strong(tree):
    """The same arrays without weak types: the state after `tell` has none, so `ask` and
    `tell` (jitted) compile once instead of once for `init`'s state and again after."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=jnp.asarray(x).dtype)
                                  if isinstance(x, (jax.Array, np.ndarray, float, int)) else x, tree)


def _ask_in_bounds(es):
    """`es.ask` and the clip of its members to the bounds [0, 1] as one jitted function (an
    eager clip outside it compiled twice in every fit)."""
    def ask(key, state, params):
        u, state = es.ask(key, state, params)
        return jnp.clip(u, 0.0, 1.0), state

    return jax.jit(ask)


def _split_aux(out):
    return out if isinstance(out, tuple) else (out, None)


def _save_checkpoint(path: str, meta: dict, state, best_u, best_loss, history, evaluations, since: int = 0) -> None:
    """Write the search state to `path` atomically (a unique temporary beside it, then
    `os.replace`); on any error the temporary is removed and `OutputError` raised."""
    leaves = jax.tree_util.tree_leaves(state)
    arrays = {f"leaf_{i}": np.asarray(x) for i, x in enumerate(leaves)}
    arrays["best_u"] = np.asarray(best_u)
    arrays["best_loss"] = np.asarray(best_loss)
    arrays["history"] = np.asarray(history, dtype=float).reshape(-1, 5)
    arrays["evaluations"] = np.asarray(evaluations)
    arrays["since"] = np.asarray(since)  # generations without progress (the restart trigger)
    arrays["meta"] = np.asarray(json.dumps(meta, sort_keys=True))
    folder = os.path.dirname(os.path.abspath(path))
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".checkpoint.", suffix=".npz")
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)
        os.replace(tmp, path)
    except OSError as e:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise OutputError(e.errno, e.strerror or str(e), path) from None
    except BaseException:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise


def _load_checkpoint(source, meta: dict, template, name: Optional[str] = None):
    """The search state from `source` (a path or a file-like object; `name` for messages)."""
    name = source if name is None else name
    with np.load(source, allow_pickle=False) as z:
        saved = json.loads(str(z["meta"]))
        if saved != meta:
            diff = sorted(k for k in set(saved) | set(meta) if saved.get(k) != meta.get(k))
            raise ValueError(f"--resume: the checkpoint {name} was made with other settings ({', '.join(diff)})")
        leaves, treedef = jax.tree_util.tree_flatten(template)
        new = [jnp.asarray(z[f"leaf_{i}"], dtype=jnp.asarray(x).dtype) for i, x in enumerate(leaves)]
        state = jax.tree_util.tree_unflatten(treedef, new)
        history = [list(r) for r in z["history"]]
        since = int(z["since"]) if "since" in z.files else 0
        return state, np.asarray(z["best_u"]), float(z["best_loss"]), history, int(z["evaluations"]), since


def _read_checkpoint(path: str) -> Optional[bytes]:
    """The checkpoint's bytes as process 0 reads them, on every process (None: no checkpoint)."""
    from . import distributed

    data = None
    if distributed.is_main() and os.path.exists(path):
        with open(path, "rb") as fh:
            data = fh.read()
    return distributed.share_bytes(data)


def search(evaluate, u0, population: int, generations: int, seed: int, algo: str = "cma-es",
           std0: float = 0.05, checkpoint: Optional[str] = None, resume: bool = False,
           meta: Optional[dict] = None, progress: bool = True, design: int = 0,
           design_dims: Optional[tuple] = None, stall: int = 0, stall_tol: float = 1e-3) -> SearchResult:
    """Population search in u-space; see the module docstring.

    `evaluate(U) -> losses` or `-> (losses, aux)`; with aux, the best member's aux is kept
    (`SearchResult.best_aux`). `ask` and `tell` are jitted (bitwise as evosax eagerly).

    **Design.** The first `design` generations (of the `generations`) are a space-filling
    start: the coordinates `design_dims` (indices; default all) drawn uniformly over their
    whole bounds [0, 1] (a Latin hypercube per generation), the others at `u0`; the search
    then starts from the best member found (multi-start, in one compiled population).

    **Restarts.** With `stall` > 0, the evolution strategy is started again from the best
    member so far, at the initial step `std0`, whenever the best loss has not fallen by a
    relative `stall_tol` for `stall` generations (IPOP's trigger; the population stays the
    same, so nothing is compiled again).
    """
    from tqdm import tqdm

    dim = len(u0)
    es, params = _make_es(algo, population, dim, std0)
    ask, tell = _ask_in_bounds(es), jax.jit(es.tell)
    key = jax.random.PRNGKey(seed)
    state, evaluations = _init_state(es, params, algo, jax.random.fold_in(key, 10**6), jnp.asarray(u0),
                                     lambda u: _split_aux(evaluate(u))[0], population, std0)
    state = _strong(state)
    best_u, best_loss, best_aux, history, start, since = np.asarray(u0), np.inf, None, [], 0, 0
    meta = dict(meta or {}, algo=algo, population=population, seed=seed, std0=std0, dim=dim)
    if design or stall:  # older checkpoints (without them) stay readable
        meta.update(design=design, design_dims=None if design_dims is None else [int(d) for d in design_dims],
                    stall=stall, stall_tol=stall_tol)
    if resume and checkpoint:
        data = _read_checkpoint(checkpoint)
        if data is not None:
            state, best_u, best_loss, history, evaluations, since = _load_checkpoint(io.BytesIO(data), meta,
                                                                                     state, checkpoint)
            start = len(history)
    wall0 = time.perf_counter() - (history[-1][4] if history else 0.0)
    bar = tqdm(range(start, generations), initial=start, total=generations, desc="search",
               disable=None if progress else True, leave=False)
    dims = np.arange(dim) if design_dims is None else np.asarray(design_dims, dtype=int)

    def restart(g):
        return _strong(es.init(jax.random.fold_in(key, 2 * 10**6 + g), jnp.asarray(best_u), params)) \
            if algo == "cma-es" else state

    for g in bar:
        k_ask, k_tell = jax.random.split(jax.random.fold_in(key, g))
        designed = g < design
        if designed:  # a Latin hypercube over the design coordinates, the others at u0
            k = jax.random.split(k_ask, len(dims) + 1)
            u = np.tile(np.asarray(u0, dtype=float), (population, 1))
            for c, d in enumerate(dims):
                perm = np.asarray(jax.random.permutation(k[c], population))
                u[:, d] = (perm + np.asarray(jax.random.uniform(k[-1], (population,)))) / population
            u = jnp.asarray(u)
        else:
            u, state = ask(k_ask, state, params)
        fit, aux = _split_aux(evaluate(u))
        # the losses as NumPy: `tell` of the device-sharded losses would hand back a state
        # replicated over the devices, and `ask` and `tell` would compile a second time for it
        fit_np = np.asarray(fit)
        if not designed:
            state, _ = tell(k_tell, u, fit_np, state, params)
        evaluations += population
        i = int(np.argmin(fit_np))
        improved = fit_np[i] < best_loss * (1.0 - stall_tol)
        if fit_np[i] < best_loss:  # (NumPy indexing: an indexed JAX array would compile a gather)
            best_loss, best_u = float(fit_np[i]), np.asarray(u)[i]
            best_aux = None if aux is None else member(evaluate, aux, i)
        since = 0 if improved or designed else since + 1
        if designed and g == design - 1:  # the design is over: the strategy starts at its best
            state, since = restart(g), 0
        elif stall and since >= stall:
            state, since = restart(g), 0
        ok = fit_np < PENALTY
        mean = float(fit_np[ok].mean()) if ok.any() else PENALTY
        history.append([g, best_loss, mean, float((~ok).sum()), time.perf_counter() - wall0])
        bar.set_postfix(best=f"{best_loss:.3g}")
        if checkpoint:  # process 0 writes it; the others learn whether that worked
            on_main(lambda: _save_checkpoint(checkpoint, meta, state, best_u, best_loss, history, evaluations, since))
    bar.close()
    return SearchResult(np.asarray(best_u), float(best_loss), history, evaluations, best_aux)


# ----------------------------------------------------------------------------- refinement

@dataclasses.dataclass
class RefineResult:
    u: np.ndarray
    loss: float  # exact loss of the result
    history: list  # rows: step, best smooth loss over the starts
    evaluations: int
    aux: object = None  # the result's forces, if the objective returns them
    stopped_at: Optional[int] = None  # the step that stopped it early (None: ran every step)


def value_and_grad_forward(f, has_aux: bool = False):
    """`u -> (f(u), grad f(u))` by forward mode: one pass carries all `d` tangents.

    With ~10 parameters and a simulation of ~10^4 steps, forward mode needs no
    checkpointing of the trajectory and measured faster than reverse mode (README).
    `has_aux`: `f(u) -> (value, aux)` gives `u -> (value, grad, aux)`.
    """
    def vg(u):
        basis = jnp.eye(u.shape[0], dtype=u.dtype)
        if has_aux:
            vals, tangents, aux = jax.vmap(lambda v: jax.jvp(f, (u,), (v,), has_aux=True))(basis)
            return vals[0], tangents, jax.tree_util.tree_map(lambda x: x[0], aux)
        vals, tangents = jax.vmap(lambda v: jax.jvp(f, (u,), (v,)))(basis)
        return vals[0], tangents

    return vg


def refine_step(smooth_objective):
    """The refinement's jitted step over the starts: `U[n, d] -> (smooth, grad, aux)` by forward
    mode, for `make_objective(..., forward_mode=True, with_exact=True)` (`refine` calls it)."""
    return jax.jit(jax.vmap(value_and_grad_forward(smooth_objective, has_aux=True)))


class Background:
    """`fn()` in a background thread, started now; `result()` waits and returns its value, or
    raises what it raised. The fit compiles the refinement's step (`CompileAhead`) and warms the
    held-out tests' solves while the search runs: tracing and XLA's compile take seconds that
    the search's solves overlap. A daemon thread: an interrupted fit does not wait for it."""

    def __init__(self, fn):
        import threading

        self._out, self._err = None, None

        def work():
            try:
                self._out = fn()
            except BaseException as e:  # re-raised by result(), in the caller's thread
                self._err = e

        self._thread = threading.Thread(target=work, name="jaxtyre-background", daemon=True)
        self._thread.start()

    def result(self):
        self._thread.join()
        if self._err is not None:
            raise self._err
        return self._out


def CompileAhead(fn, *shapes) -> Background:
    """`fn.lower(*shapes).compile()` (a jitted `fn`, abstract `shapes`) in the background."""
    return Background(lambda: fn.lower(*shapes).compile())


def refine(smooth_objective, exact_objective, starts, steps: int, lr: float = 3e-3,
           progress: bool = True, patience: int = 0, tol: float = 1e-3, step=None) -> RefineResult:
    """Adam on the smooth loss from several starts at once (one vmapped grad per step).

    `smooth_objective` must be forward-mode differentiable (`make_objective(...,
    forward_mode=True)`). If it returns `(smooth, exact)` or `(smooth, (exact, aux))`
    (`make_objective(..., with_exact=True[, with_forces=True])`) the exact loss of every
    iterate comes from the same simulation, the result is the best iterate of all steps
    and starts (including the starts themselves and the last update), and
    `exact_objective` is not used (may be None); otherwise the result is the best start
    after the last update by `exact_objective`, as before.

    `patience` > 0 (with the exact loss from the same simulation): stop early once the
    best smooth loss over the starts has not improved by a relative `tol` for `patience`
    steps.

    `step`: the compiled `refine_step(smooth_objective)` for these starts' shape (e.g. from
    `CompileAhead`), used instead of compiling it here.
    """
    from tqdm import tqdm

    u = jnp.asarray(starts)
    n = int(u.shape[0])
    opt = optax.chain(optax.clip_by_global_norm(10.0), optax.adam(lr))
    state = jax.vmap(opt.init)(u)

    @jax.jit
    def update(u, state, grad):
        grad = jnp.where(jnp.isfinite(grad), grad, 0.0)
        upd, state = jax.vmap(opt.update)(grad, state, u)
        return jnp.clip(u + upd, 0.0, 1.0), state

    probe = () if step is not None else jax.eval_shape(smooth_objective, jax.ShapeDtypeStruct(u.shape[1:], u.dtype))
    if not isinstance(probe, tuple):  # the original path: the exact loss compiled apart at the end
        vg = jax.jit(jax.vmap(value_and_grad_forward(smooth_objective)))
        history = []
        for k in tqdm(range(steps), desc="refine", disable=None if progress else True, leave=False):
            val, grad = vg(u)
            history.append([k, float(jnp.min(val))])
            u, state = update(u, state, grad)
        exact = np.asarray(jax.jit(jax.vmap(exact_objective))(u))
        i = int(np.argmin(exact))
        return RefineResult(np.asarray(u[i]), float(exact[i]), history, n * (steps + 1))

    vg = refine_step(smooth_objective) if step is None else step
    history, best_u, best_exact, best_aux, stopped = [], None, np.inf, None, None
    best_smooth, since = np.inf, 0
    evaluations = 0
    bar = tqdm(total=steps, desc="refine", disable=None if progress else True, leave=False)
    for k in range(steps + 1):  # step `steps` only evaluates the last update
        val, grad, aux = vg(u)
        evaluations += n
        exact, forces = aux if isinstance(aux, tuple) else (aux, None)
        exact = np.asarray(exact)
        i = int(np.argmin(exact))
        if exact[i] < best_exact:  # NumPy indexing: no gather to compile
            best_exact, best_u = float(exact[i]), np.asarray(u)[i]
            best_aux = None if forces is None else jax.tree_util.tree_map(lambda x: np.asarray(x)[i], forces)
        if k == steps:
            break
        smooth = float(np.min(np.asarray(val)))
        history.append([k, smooth])
        if smooth < best_smooth * (1.0 - tol):
            best_smooth, since = smooth, 0
        else:
            since += 1
            if patience and since >= patience:
                stopped = k
                break
        u, state = update(u, state, grad)
        bar.update(1)
    bar.close()
    return RefineResult(best_u, best_exact, history, evaluations, best_aux, stopped)


#: the refinements `fit` offers: Levenberg-Marquardt on the residuals, Adam on the loss, none
REFINERS = ("lm", "adam", "none")
LM_RTOL, LM_ATOL = 1e-4, 1e-5  # optimistix's Cauchy termination, on z and on the scaled residuals
LM_EDGE = 1e-6  # the start's u is kept this far inside [0, 1] (z = logit(u) finite)
LM_FAILED = 1e3  # a residual of a failed solve (the step is rejected: its loss is huge)


def lm_solve(residuals: Callable, steps: int, rtol: float = LM_RTOL, atol: float = LM_ATOL) -> Callable:
    r"""Jitted `u0 -> (u, smooth0, smooth, steps_taken, converged)`: Levenberg-Marquardt
    (`optimistix.least_squares` with `optimistix.LevenbergMarquardt`, at most `steps` steps)
    on `residuals(u) -> (r, ok)` (`make_residuals(..., forward_mode=True)`), the Jacobian by
    forward mode (`jax.linearize`, every test's solve in one batch).

    **Bounds.** The solver works in $z = \operatorname{logit} u$, $u = \sigma(z) = 1/(1 + e^{-z})$:
    every iterate lies inside $[0, 1]$, and a coordinate near a bound moves ever less
    ($du/dz = u (1 - u)$). The start is kept `LM_EDGE` inside the bounds. A failed solve's
    residuals are `LM_FAILED` each (the trust region rejects the step and shrinks).

    **Scale.** The residuals are divided by their norm at the start, so that the sum of squares
    starts at 1: optimistix's damping starts at $\lambda = 1$ against $J^T J$, and the loss's
    own scale (1e-4 for a test fitted to its noise) would make the first steps gradient-descent
    steps a hundred times too short. The tolerances `rtol`, `atol` apply to $z$ and to these
    scaled residuals.
    `smooth0`, `smooth`: the sum of squared residuals (the smooth loss) at the start and at
    the result; `converged`: optimistix stopped on its tolerances (`rtol`, `atol`), not on
    `steps`. No host callback reports the steps as they run (optimistix's `verbose` could): a
    program with one is never held by the persistent compilation cache.
    """
    import optimistix as optx

    solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol)

    def fn(z, scale):
        r, ok = residuals(jax.nn.sigmoid(z))
        return jnp.where(ok & jnp.isfinite(r), r, LM_FAILED) * scale

    def run(u0):
        z0 = jax.scipy.special.logit(jnp.clip(u0, LM_EDGE, 1.0 - LM_EDGE))
        smooth0 = jnp.sum(fn(z0, 1.0) ** 2)
        scale = 1.0 / jnp.sqrt(jnp.maximum(smooth0, 1e-300))
        sol = optx.least_squares(fn, solver, z0, args=scale, max_steps=steps, throw=False, options={"jac": "fwd"})
        smooth = jnp.sum(fn(sol.value, 1.0) ** 2)
        return (jax.nn.sigmoid(sol.value), smooth0, smooth, sol.stats["num_steps"],
                sol.result == optx.RESULTS.successful)

    return jax.jit(run)


def refine_lm(solve: Callable, exact_one: Callable, u0) -> RefineResult:
    """Levenberg-Marquardt from `u0` (`solve`: `lm_solve(...)`, compiled or not); the result's
    exact loss and forces from `exact_one(u) -> (loss, forces)` (the fit's float64 evaluator).
    History: the smooth loss at step 0 and at the last step."""
    u, smooth0, smooth, n, converged = solve(jnp.asarray(u0, dtype=float))
    u = np.asarray(u)
    n = int(n)
    exact, forces = exact_one(u)
    history = [[0, float(smooth0)], [n, float(smooth)]] if n > 0 else [[0, float(smooth0)]]
    return RefineResult(u, float(exact), history, n + 3, forces, n if bool(converged) else None)


def build_test(name: str, built, t, fx, fz, steady: Optional[float] = None) -> Test:
    """A `Test` from a built scenario and the measured samples; `steady` (s): compare from the
    settled lead-in before it (`measurement.steady_offsets`)."""
    from .features import windows
    from .measurement import steady_offsets

    offset = (0.0, 0.0)
    if steady is not None:
        offset = steady_offsets(t, fx, fz, float(steady), float(built.scenario.load), f"test {name}")
        fx, fz = np.asarray(fx, float) + offset[0], np.asarray(fz, float) + offset[1]
    win = windows(t, built.feature_road, built.x_start, built.speed)
    return Test(name, built, make_target(t, fx, fz, win), offset)
