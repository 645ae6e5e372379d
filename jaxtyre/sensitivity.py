r"""Sensitivity of the identification features to the tyre parameters, and model reduction.

The seed paper raised each of RRT10's ten couplings by 50 %, watched $F_x$ and $F_z$,
and deleted the least influential ones (RRT10 $\to$ RRT8, RRT7). This module does that
study and the exact local one, ranks the parameters, maps the least influential to a
reduced [`Couplings`][jaxtyre.models.rigid_ring.equations.Couplings] and checks the reduced model.

## The features

$f_j$, $j$ over `features.FEATURE_NAMES`: the exact peaks `Fx_max, Fx_min, Fz_max, Fz_min`
over the test window and over the impact window (the identification loss's terms,
windows from the road: `features.windows`).

## Two measures, per free parameter $\theta_i$ (all SI, $\theta_i > 0$)

1. **Local (autodiff):** $J_{ji} = \partial f_j / \partial \ln\theta_i = \theta_i\,\partial f_j/\partial\theta_i$
   (N per unit of $\ln\theta$; a 1 % rise of $\theta_i$ changes $f_j$ by $\approx J_{ji}/100$).
   An exact peak is $f_j = F(t_{k^*})$ with $k^* = \arg\max_k \pm F(t_k)$ over the window;
   $k^*$ is locally constant (a tie of two samples has measure zero), so
   $\partial f_j/\partial\theta = \partial F(t_{k^*})/\partial\theta$ is well defined and is
   what JAX differentiates through `argmax` indexing. Where a parameter moves the peak
   across output samples, $f_j$ has a kink (continuous, slope jumps): $J$ is the slope
   between kinks, and the +50 % secant can differ from it by more than curvature alone
   (frey_ps2: $c_z$ on `Fz_min`, secant about 3x the local slope).
2. **+50 % study (the seed's):** $f_j^{(i)} = f_j(\theta \text{ with } \theta_i \leftarrow 1.5\,\theta_i)$,
   reported as the relative change $(f^{(i)}_j - f_j)/|f_j|$. All ten runs are one `jax.vmap` batch.

For a feature linear in $\ln\theta_i$ the two agree: $f^{(i)}_j - f_j = \ln(1.5)\,J_{ji}$.

## Jacobian method

`jax.jacfwd` over $\ln\theta$ (`mode="forward"`, the default) with `diffrax.ForwardMode()`:
one integration carries the primal and $n_\theta$ tangents (10) together, memory is
that of one solve times $(1 + n_\theta)$ copies of the state and outputs, no checkpoints.
`jax.jacrev` (`mode="reverse"`) with `diffrax.RecursiveCheckpointAdjoint()` needs one
backward sweep per output (8 features, vmapped) and re-integrates between
$O(\sqrt{n_\text{steps}})$ checkpoints. With about as many outputs (8) as inputs (10) the
two run about equally fast, and forward mode is chosen because it compiles in half the
time and memory, needs no checkpoint tuning, and its cost does not grow with the number
of features. Measured (frey_ps2 cleat, 0.5 s = 10 000 Tsit5 steps, 10 parameters, 8
features, 2-core CPU; both Jacobians agree to 1e-14 relative):

| | primal solve | jacfwd (ForwardMode) | jacrev (RecursiveCheckpointAdjoint, 141 checkpoints) |
|---|---|---|---|
| run | 0.4-0.6 s | 1.8-2.1 s | 2.0-2.2 s |
| compile | 4 s | 10.5-12.5 s | 19-20 s |
| XLA temp buffers | | 1.4 MiB | 1.2 MiB |
| process peak (VmHWM) rise, compile + run | | +105 MiB | +256 MiB |

(For 2 s: run 4.2 s vs 5.4 s, XLA temp 5.6 vs 4.8 MiB.) The executed memory is tiny
either way (16 states); the peak is the compiler's. `summary.json` of the `sensitivity`
command records the compile and run time and XLA memory of the method it used
(`--jacobian forward|reverse`).

## Scores and ranking

Each feature gets a force scale, its excursion from the static value, floored:

$$s_j = \max\left(|f_j - F^{\text{static}}_j|,\; 0.05\,L\right)$$

with $F^{\text{static}}$ the force at $t = 0$ (the tyre at rest on the flat lead-in:
$F_x = 0$, $F_z = L$ on the fixed axle) and $L$ the static load (N). Normalising by the
excursion, not by $|f_j|$, makes $F_x$ and $F_z$ weigh alike: $F_z$'s magnitude is
mostly the static load, which no coupling changes. Then

$$S^J_i = \frac{1}{n_f}\sum_j \frac{|J_{ji}|}{s_j},\qquad
  S^P_i = \frac{1}{n_f}\sum_j \frac{|f^{(i)}_j - f_j|}{s_j},\qquad
  C_i = \sqrt{\frac{S^J_i}{\max_k S^J_k}\cdot\frac{S^P_i}{\max_k S^P_k}}$$

and rank 1 is the largest combined score $C_i$ (ties broken by the order of the names).
The geometric mean makes the ranking independent of how each measure is normalised
(it orders parameters by $S^J_i S^P_i$); a parameter one measure finds negligible ranks
low even if the other does not, and the check of the reduced model then decides.

## Reduction (`suggest_reduction`)

The `n_least` (default 3, as in the seed) least influential parameters, least first, map to
deletion units: `k_theta` and `c_theta` both among them $\to$ the rotation becomes
rigid (`rigid={"theta"}`, the RRT8 form); a damper $\to$ `absent`; `k_theta` alone
$\to$ skipped (rigid would also delete the still-influential `c_theta`); any other
stiffness $\to$ skipped, it cannot be removed: the ring or tread would lose its support
in that direction (zero stiffness: no static equilibrium) and a rigid x, z or residual
coupling is not a configuration of the model; masses and contact data $\to$ skipped,
they are not couplings. The units make nested models, one more deletion each (like
RRT10 $\to$ RRT8 $\to$ RRT7).

## Acceptance of a reduced model (`compare`)

Stated before any result was seen: a reduced model is acceptable on a test if every
feature is within 5 % of the full model's on its scale, $\max_j |f^{red}_j - f_j|/s_j \le 0.05$,
and the RMS difference of each force over the impact window is within 5 % of the full
model's peak-to-peak there ($\mathrm{NRMSE}_{F_x}, \mathrm{NRMSE}_{F_z} \le 0.05$).

## Modal sensitivity (`modal_sensitivity`)

$\partial f_m / \partial\ln\theta_i$ (Hz per unit $\ln\theta$) of the natural frequencies of
`jaxtyre.models.rigid_ring.modes.modes` (unloaded and loaded), by central differences in $\ln\theta$
(step $10^{-3}$) on the eigen-analysis; a mode is matched by name (the motion carrying
most of its kinetic energy), the closest frequency among modes of that name.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from typing import NamedTuple, Sequence

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

from .features import FEATURE_NAMES, Windows, exact_features
from .features import windows as feature_windows_of
from .models.rigid_ring.equations import ROTATION, Couplings
from .models.rigid_ring.model import RigidRingModel
from .models.rigid_ring.modes import modes
from .models.rigid_ring.params import CAM_NAMES, COUPLING_NAMES, GEOMETRY_NAMES, PARAM_NAMES, TyreParams
from .models.rigid_ring.rkc import stages_for
from .models.rigid_ring.simulate import Solver, make_simulator
from .models.rigid_ring.step import STABILITY_MARGIN, cheapest_step, spectrum
from .trace import sample_times

#: The seed's perturbation: each parameter multiplied by 1.5.
PERTURB_FACTOR = 1.5
#: Floor of a feature's force scale, as a fraction of the static load.
FORCE_FLOOR = 0.05
#: Acceptance tolerance of a reduced model (features on their scale, and trace NRMSE).
ACCEPT_TOL = 0.05
#: Default number of least-influential parameters the reduction considers (the seed's 3).
N_LEAST = 3
#: Parameters that cannot be free: the cam shape sets the effective road, built once
#: before the simulation from the parameters; the radii and contact half length fix the
#: test's geometry (the start position and the road reach are derived from them).
NOT_FREE = GEOMETRY_NAMES + CAM_NAMES
FREE_ALLOWED = tuple(n for n in PARAM_NAMES if n not in NOT_FREE)
DAMPERS = ("c_x", "c_z", "c_theta", "c_vr", "c_cr", "c_contact")
STIFFNESSES = ("k_x", "k_z", "k_theta", "k_vr", "k_cr", "k_contact")
MODES = ("forward", "reverse")
MODAL_STEP = 1e-3  # step in ln(theta) of the modal central differences


# ----------------------------------------------------------------------------- inputs

def couplings_of(b) -> Couplings:
    """The rigid ring's couplings of the built test `b` (the study varies and removes them); a
    ValueError for a model without them."""
    if not isinstance(b.model, RigidRingModel):
        raise ValueError(f"model = {b.model.name!r} has no rim-ring couplings: the coupling sensitivity and reduction "
                         f"study applies to the rigid ring models (rrt10, rrt8, rrt7)")
    return b.model.couplings


def default_free(cfg: Couplings) -> tuple[str, ...]:
    """The ten couplings less those the model removes (RRT8: no k_theta, c_theta)."""
    return tuple(n for n in COUPLING_NAMES if n not in cfg.removed)


def check_free(names: Sequence[str], p: TyreParams, cfg: Couplings) -> tuple[str, ...]:
    """Validate the free parameter names; raise ValueError (one line) on bad input.

    Allowed: any `TyreParams` name except geometry and cam names (`NOT_FREE`), not removed
    by the model, with a value > 0 (the sensitivity is taken with respect to ln(value)).
    """
    names = tuple(names)
    if not names:
        raise ValueError("--free is empty: give at least one parameter name")
    seen = set()
    for n in names:
        if n not in PARAM_NAMES:
            raise ValueError(f"--free {n!r} is not a tyre parameter (free ones: {', '.join(FREE_ALLOWED)})")
        if n in NOT_FREE:
            raise ValueError(f"--free {n}: geometry and cam parameters ({', '.join(NOT_FREE)}) cannot be free "
                             "(they set the effective road and the test geometry, built once before the simulation)")
        if n in seen:
            raise ValueError(f"--free {n} is given twice")
        seen.add(n)
        if n in cfg.removed:
            raise ValueError(f"--free {n}: model {cfg.name} removes it (its sensitivity is zero by construction)")
        v = float(getattr(p, n))
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"--free {n} = {v:g} must be > 0: sensitivities are taken with respect to ln({n})")
    return names


def parse_free(text: str | None, p: TyreParams, cfg: Couplings) -> tuple[str, ...]:
    """`--free` comma list (None: `default_free`), validated by `check_free`."""
    if text is None:
        return default_free(cfg)
    return check_free([s.strip() for s in text.split(",") if s.strip()], p, cfg)


# ----------------------------------------------------------------------------- building blocks

def log_values(p: TyreParams, names: Sequence[str]) -> jnp.ndarray:
    """$\\ln\\theta_i$ of the named parameters (float64 vector)."""
    return jnp.log(jnp.array([float(getattr(p, n)) for n in names], dtype=float))


def with_log_params(p: TyreParams, names: Sequence[str], logv) -> TyreParams:
    """`p` with the named parameters set to `exp(logv)`."""
    return p.replace(**{n: jnp.exp(logv[i]) for i, n in enumerate(names)})


def simulator(b, cfg: Couplings | None = None, mode: str = "reverse", params=None):
    """`run(p, qc, road) -> Trace` for a built scenario (`scenario.Built`), not jitted.

    `mode="forward"` integrates with `diffrax.ForwardMode()` (for `jax.jacfwd`),
    `"reverse"` with the default `RecursiveCheckpointAdjoint` (for `jax.grad`/`jacrev`;
    also the plain primal solve). `cfg` replaces the scenario's model configuration.
    The build's RKC2 stages hold its own parameters' spectrum (with a margin of 2); `params`,
    when given, is a parameter set far from them that the stages must hold too (a 1000x
    stiffer spring rings faster than any margin: `scenario.rkc_stages`).
    """
    if mode not in MODES:
        raise ValueError(f"Jacobian mode {mode!r} is unknown: choose forward or reverse")
    scn = b.scenario
    solver = getattr(b.solver, "spec", None) or (Solver() if scn.dt is None else Solver(dt=scn.dt))
    if params is not None and solver.kind == "fixed" and solver.method == "rkc":
        ev = spectrum(params, couplings_of(b) if cfg is None else cfg, scn.load)
        need = stages_for(ev, solver.dt, STABILITY_MARGIN)
        if need is not None:
            solver = dataclasses.replace(solver, stages=max(need, solver.stages))
        else:  # no stage count holds it at this step: the cheapest shorter step, and its stages
            fix = cheapest_step(ev, 1.0 / scn.sample_rate, solver.dt)
            if fix is not None:
                solver = dataclasses.replace(solver, dt=fix[0], stages=fix[1])
    adjoint = diffrax.ForwardMode() if mode == "forward" else diffrax.RecursiveCheckpointAdjoint()
    return make_simulator(b.rig, couplings_of(b) if cfg is None else cfg, scn.duration, scn.sample_rate, solver,
                          adjoint=adjoint)


def feature_windows(b) -> Windows:
    """Test and impact windows of a built scenario (from its road, start and speed)."""
    scn = b.scenario
    return feature_windows_of(sample_times(scn.duration, scn.sample_rate), b.road, b.rig.x_start, b.rig.speed)


def _features(run, names, logv, p, qc, road, win):
    tr = run(with_log_params(p, names, logv), qc, road)
    vals, _ = exact_features(tr.t, tr.Fx, tr.Fz, win)
    return vals, (vals, tr.ok, jnp.stack([tr.Fx[0], tr.Fz[0]]))


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _jacobian(run, names, mode, logv, p, qc, road, win):
    jac = jax.jacfwd if mode == "forward" else jax.jacrev
    return jac(functools.partial(_features, run, names), has_aux=True)(logv, p, qc, road, win)


@functools.partial(jax.jit, static_argnums=(0, 1))
def _batch(run, names, logv_batch, p, qc, road, win):
    def one(logv):
        vals, (_, ok, static) = _features(run, names, logv, p, qc, road, win)
        return vals, ok, static

    return jax.vmap(one)(logv_batch)


class Jacobian(NamedTuple):
    values: np.ndarray  # (n_features,) N, the features at p
    J: np.ndarray  # (n_features, n_params) N per unit ln(param)
    static: np.ndarray  # (2,) N, Fx and Fz at t = 0


def feature_jacobian(run, p, qc, road, names: Sequence[str], win: Windows, mode: str = "forward") -> Jacobian:
    """Features and their Jacobian $J_{ji} = \\partial f_j / \\partial\\ln\\theta_i$ (N).

    `run` must come from `simulator(b, mode="forward")` for `mode="forward"` (jacfwd
    through `diffrax.ForwardMode`) and from `mode="reverse"` for `jacrev` (checkpointed
    adjoint). Compiled once per `(run, names, mode)`. Raises ValueError if the solve fails.
    """
    if mode not in MODES:
        raise ValueError(f"Jacobian mode {mode!r} is unknown: choose forward or reverse")
    names = tuple(names)
    J, (vals, ok, static) = _jacobian(run, names, mode, log_values(p, names), p, qc, road, win)
    if not bool(ok) or not np.all(np.isfinite(np.asarray(J))):
        raise ValueError("the simulation fails (non-finite forces or solver failure) at the given parameters: "
                         "check --params and --dt")
    return Jacobian(np.asarray(vals), np.asarray(J), np.asarray(static))


def features_at(run, p, qc, road, names: Sequence[str], win: Windows, logv_batch):
    """Features at each row of `logv_batch` (m, n_params) in ONE vmapped batch.

    Returns `(values (m, n_features), ok (m,), static (m, 2))` as numpy arrays.
    """
    vals, ok, static = _batch(run, tuple(names), jnp.asarray(logv_batch, dtype=float), p, qc, road, win)
    return np.asarray(vals), np.asarray(ok), np.asarray(static)


class Perturbation(NamedTuple):
    base: np.ndarray  # (n_features,) N
    perturbed: np.ndarray  # (n_params, n_features) N, parameter i multiplied by `factor`
    relative: np.ndarray  # (n_params, n_features) (perturbed - base) / |base|
    static: np.ndarray  # (2,) N, Fx and Fz at t = 0 of the base run
    factor: float


def perturbation_study(run, p, qc, road, names: Sequence[str], win: Windows,
                       factor: float = PERTURB_FACTOR) -> Perturbation:
    """The seed's study: each parameter alone multiplied by `factor`; base and all
    perturbed runs are one `jax.vmap` batch of `1 + n_params` members."""
    names = tuple(names)
    base_log = np.asarray(log_values(p, names))
    batch = np.tile(base_log, (len(names) + 1, 1))
    batch[1:] += math.log(factor) * np.eye(len(names))
    vals, ok, static = features_at(run, p, qc, road, names, win, batch)
    if not ok[0]:
        raise ValueError("the simulation fails (non-finite forces or solver failure) at the given parameters: "
                         "check --params and --dt")
    bad = [names[i] for i in range(len(names)) if not ok[i + 1]]
    if bad:
        raise ValueError(f"the simulation fails with {', '.join(bad)} x {factor:g}: the time step is too long "
                         "for the stiffer model; give a smaller --dt")
    base = vals[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = (vals[1:] - base) / np.abs(base)
    return Perturbation(base, vals[1:], rel, static[0], factor)


def feature_scales(values, static, load: float) -> np.ndarray:
    """$s_j = \\max(|f_j - F^{static}_j|, 0.05 L)$ (N), see the module docstring.

    `static` = (Fx, Fz) at t = 0; features named `Fx...` use the first, `Fz...` the second.
    """
    values = np.asarray(values, dtype=float)
    ref = np.array([static[0] if n.startswith("Fx") else static[1] for n in FEATURE_NAMES])
    return np.maximum(np.abs(values - ref), FORCE_FLOOR * float(load))


# ----------------------------------------------------------------------------- ranking

@dataclasses.dataclass(frozen=True)
class Ranking:
    """Scores per parameter (see the module docstring); `rank` 1 = most influential."""

    names: tuple
    score_dlog: np.ndarray
    score_perturb: np.ndarray
    combined: np.ndarray
    rank: np.ndarray

    def ordered(self) -> tuple[str, ...]:
        """Names, most influential first."""
        return tuple(self.names[i] for i in np.argsort(self.rank))

    def least(self, k: int) -> tuple[str, ...]:
        """The `k` least influential names, least first."""
        return tuple(reversed(self.ordered()))[:k]

    def least_by(self, measure: str, k: int = 3) -> tuple[str, ...]:
        """The `k` least influential by one measure alone (`dlog` or `perturb`), least first."""
        s = self.score_dlog if measure == "dlog" else self.score_perturb
        order = np.lexsort((np.arange(len(s)), s))  # ascending score, ties by name order
        return tuple(self.names[i] for i in order[:k])

    def to_dict(self) -> dict:
        return {
            "score": "geometric mean of S_dlog/max and S_perturb50/max; S = mean over features of |change| / s_j, "
                     "s_j = max(|f_j - F_static|, 0.05 load)",
            "order": list(self.ordered()),
            "table": [{"param": n, "rank": int(self.rank[i]), "score_dlog": float(self.score_dlog[i]),
                       "score_perturb50": float(self.score_perturb[i]), "score_combined": float(self.combined[i])}
                      for i, n in sorted(enumerate(self.names), key=lambda t: self.rank[t[0]])],
            "least3_dlog": list(self.least_by("dlog")),
            "least3_perturb50": list(self.least_by("perturb")),
            "least3_combined": list(self.least(3)),
        }


def rank(names: Sequence[str], J, delta, scales) -> Ranking:
    """Rank parameters by the combined score.

    `J` (n_features, n_params): $\\partial f/\\partial\\ln\\theta$; `delta` (n_params, n_features):
    $f^{(i)} - f$ of the perturbation study; `scales` (n_features,) N. Deterministic: ties
    (e.g. parameters with no influence at all) keep the order of `names`.
    """
    names = tuple(names)
    J, delta, scales = np.asarray(J, float), np.asarray(delta, float), np.asarray(scales, float)
    s_j = np.mean(np.abs(J) / scales[:, None], axis=0)
    s_p = np.mean(np.abs(delta) / scales[None, :], axis=1)
    norm = lambda s: s / s.max() if s.max() > 0 else s  # noqa: E731
    comb = np.sqrt(norm(s_j) * norm(s_p))
    order = np.lexsort((np.arange(len(names)), -comb))
    r = np.empty(len(names), int)
    r[order] = np.arange(1, len(names) + 1)
    return Ranking(names, s_j, s_p, comb, r)


# ----------------------------------------------------------------------------- reduction

class Reduction(NamedTuple):
    """Deletions suggested by a ranking: nested models, one more deletion unit each."""

    considered: tuple  # the n_least least influential names, least first
    units: tuple  # per step: (label, names it removes)
    steps: tuple  # Couplings per step (nested)
    skipped: dict  # name -> why it cannot be deleted

    @property
    def final(self) -> Couplings | None:
        return self.steps[-1] if self.steps else None


def _couplings(base: Couplings, rigid, absent) -> Couplings:
    rigid, absent = frozenset(base.rigid) | frozenset(rigid), frozenset(base.absent) | frozenset(absent)
    parts = (["rigid_theta"] if ROTATION in rigid - base.rigid else []) + sorted(absent - base.absent)
    return Couplings(f"{base.name}-" + "-".join(parts) if parts else base.name, rigid=rigid, absent=absent)


def suggest_reduction(ranking: Ranking, base: Couplings, n_least: int = N_LEAST) -> Reduction:
    """Map the `n_least` least influential parameters to deletions (module docstring)."""
    considered = ranking.least(n_least)
    units, skipped = [], {}
    for n in considered:
        if n in ("k_theta", "c_theta"):
            partner = "c_theta" if n == "k_theta" else "k_theta"
            if partner in considered:
                # one unit, placed where the more influential of the two comes
                if considered.index(partner) < considered.index(n):
                    units.append(("rigid theta", ("k_theta", "c_theta")))
                continue
            if n == "c_theta":
                units.append(("absent c_theta", ("c_theta",)))
            else:
                skipped[n] = ("k_theta alone cannot go: a rigid rotation would also delete c_theta, "
                              "which is more influential")
        elif n in DAMPERS:
            units.append((f"absent {n}", (n,)))
        elif n in STIFFNESSES:
            skipped[n] = (f"{n} is a stiffness other than k_theta: removing it would leave a body without "
                          "support in that direction (no static equilibrium), and that coupling cannot be made rigid")
        else:
            skipped[n] = f"{n} is not a coupling: only rim-ring and ring-tread couplings can be deleted"
    steps, rigid, absent = [], set(), set()
    for label, gone in units:
        if label == "rigid theta":
            rigid.add(ROTATION)
        else:
            absent.update(gone)
        steps.append(_couplings(base, rigid, absent))
    return Reduction(considered, tuple(units), tuple(steps), skipped)


def run_model(b, cfg: Couplings | None = None, run=None):
    """Simulate a built scenario with `cfg` (default its own); `(trace, features)` as numpy."""
    if run is None:
        run = jax.jit(simulator(b, cfg, mode="reverse"))
    tr = jax.block_until_ready(run(b.params, b.extra, b.road))
    if not bool(tr.ok):
        raise ValueError(f"the simulation of model {(cfg or couplings_of(b)).name} fails (non-finite forces or solver failure)")
    win = feature_windows(b)
    vals, times = exact_features(tr.t, tr.Fx, tr.Fz, win)
    tr = jax.tree_util.tree_map(np.asarray, tr)
    return tr, np.asarray(vals), np.asarray(times)


def compare(full_trace, full_values, red_trace, red_values, scales, impact_mask, tol: float = ACCEPT_TOL) -> dict:
    """Feature differences and impact-window NRMSE of a reduced model against the full one.

    Acceptable (`accepted`) iff max_j |df_j|/s_j <= tol and both NRMSE <= tol (module docstring).
    """
    d = np.asarray(red_values) - np.asarray(full_values)
    rel = d / np.asarray(scales)
    m = np.asarray(impact_mask, bool)
    nrmse = {}
    for k in ("Fx", "Fz"):
        a, b = np.asarray(getattr(full_trace, k))[m], np.asarray(getattr(red_trace, k))[m]
        nrmse[k] = float(np.sqrt(np.mean((b - a) ** 2)) / max(np.ptp(a), 1e-12))
    worst = int(np.argmax(np.abs(rel)))
    ok = bool(np.max(np.abs(rel)) <= tol and max(nrmse.values()) <= tol)
    return {
        "features_N": {n: float(v) for n, v in zip(FEATURE_NAMES, red_values)},
        "diff_N": {n: float(v) for n, v in zip(FEATURE_NAMES, d)},
        "diff_over_scale": {n: float(v) for n, v in zip(FEATURE_NAMES, rel)},
        "max_abs_diff_over_scale": float(np.max(np.abs(rel))), "worst_feature": FEATURE_NAMES[worst],
        "nrmse_impact": nrmse, "tolerance": tol, "accepted": ok,
        "criterion": f"max_j |f_red - f_full| / s_j <= {tol:g} and impact-window RMS(F_red - F_full) / ptp(F_full) "
                     f"<= {tol:g} for Fx and Fz",
    }


def check_reduction(b, reduction: Reduction, full_trace, full_values, scales, nested: bool = True) -> dict:
    """Simulate the suggested model(s) on the same test and compare with the full one.

    `nested=False` checks only the final suggestion; `nested=True` every step, and the
    suggested model is the last step that passes together with all before it.
    """
    steps = reduction.steps if nested else reduction.steps[-1:]
    win = feature_windows(b)
    out, accepted, traces = [], None, {}
    still_ok = True
    for cfg in steps:
        tr, vals, _ = run_model(b, cfg)
        c = compare(full_trace, full_values, tr, vals, scales, win.impact)
        c.update(model=cfg.name, rigid=sorted(cfg.rigid), absent=sorted(cfg.absent), removed=list(cfg.removed))
        out.append(c)
        traces[cfg.name] = tr
        still_ok = still_ok and c["accepted"]
        if still_ok:
            accepted = cfg.name
    return {"checked": out, "accepted_model": accepted, "traces": traces}


# ----------------------------------------------------------------------------- modes

def modal_sensitivity(p: TyreParams, cfg: Couplings, load: float, names: Sequence[str],
                      step: float = MODAL_STEP) -> list[dict]:
    """$\\partial f_m/\\partial\\ln\\theta_i$ (Hz) and $\\partial\\zeta_m/\\partial\\ln\\theta_i$ of every mode.

    Both conditions of `modes.modes`. Central differences in $\\ln\\theta$ with `step`,
    modes matched by name (the closest frequency among modes of that name; NaN if the
    perturbed model has none). The natural frequencies are those of the undamped model,
    so a damper changes only the damping ratio. Rows: `{"condition", "mode",
    "frequency_hz", "damping_ratio", "dlog": {name: Hz}, "dlog_zeta": {name: -}}`.
    """
    rows = []
    for cond in ("unloaded", "loaded"):
        base = modes(p, cfg, cond, load)
        pert = {}
        for n in names:
            v = float(getattr(p, n))
            pert[n] = [modes(p.replace(**{n: v * math.exp(s * step)}), cfg, cond, load) for s in (1, -1)]
        seen = {}
        for m in base:
            label = m["name"] if m["name"] not in seen else f"{m['name']} #{seen[m['name']] + 1}"
            seen[m["name"]] = seen.get(m["name"], 0) + 1
            f0 = m["frequency_hz"]

            def match(lst):
                same = [x for x in lst if x["name"] == m["name"]]
                if not same:
                    return float("nan"), float("nan")
                x = min(same, key=lambda x: abs(x["frequency_hz"] - f0))
                return x["frequency_hz"], x["damping_ratio"]

            d = {n: [match(pert[n][0]), match(pert[n][1])] for n in names}
            rows.append({"condition": cond, "mode": label, "frequency_hz": f0, "damping_ratio": m["damping_ratio"],
                         "dlog": {n: (d[n][0][0] - d[n][1][0]) / (2 * step) for n in names},
                         "dlog_zeta": {n: (d[n][0][1] - d[n][1][1]) / (2 * step) for n in names}})
    return rows


# ----------------------------------------------------------------------------- the whole study

@dataclasses.dataclass
class Study:
    """Everything `analyse` computes (numpy arrays, plain dicts)."""

    names: tuple
    values: np.ndarray  # (n_params,) parameter values
    jac: Jacobian
    pert: Perturbation
    scales: np.ndarray
    ranking: Ranking
    reduction: Reduction
    check: dict
    modal: list
    full_trace: object
    timing: dict


def _memory(compiled) -> dict | None:
    try:
        m = compiled.memory_analysis()
        return {"temp_bytes": int(m.temp_size_in_bytes), "argument_bytes": int(m.argument_size_in_bytes),
                "output_bytes": int(m.output_size_in_bytes)}
    except Exception:  # noqa: BLE001 (not every backend reports it)
        return None


def analyse(b, names: Sequence[str], mode: str = "forward", n_least: int = N_LEAST,
            nested: bool = False, with_modes: bool = True) -> Study:
    """The whole study on a built scenario: Jacobian, +50 % batch, ranking, reduction
    and its check (`nested`: every nested step), modal sensitivity."""
    names = tuple(names)
    timing = {}
    win = feature_windows(b)
    run_j = simulator(b, mode=mode)
    logv = log_values(b.params, names)
    t0 = time.perf_counter()
    compiled = _jacobian.lower(run_j, names, mode, logv, b.params, b.extra, b.road, win).compile()
    t1 = time.perf_counter()
    jac = feature_jacobian(run_j, b.params, b.extra, b.road, names, win, mode)
    t2 = time.perf_counter()
    timing.update(jacobian_mode=mode, jacobian_compile_s=t1 - t0, jacobian_run_s=t2 - t1,
                  jacobian_xla_memory=_memory(compiled))
    run_p = simulator(b, mode="reverse")
    pert = perturbation_study(run_p, b.params, b.extra, b.road, names, win)
    t3 = time.perf_counter()
    timing["perturbation_batch_s"] = t3 - t2
    scales = feature_scales(jac.values, jac.static, b.scenario.load)
    ranking = rank(names, jac.J, pert.perturbed - pert.base, scales)
    reduction = suggest_reduction(ranking, couplings_of(b), n_least)
    full_trace, full_values, _ = run_model(b, run=jax.jit(run_p))
    check = check_reduction(b, reduction, full_trace, full_values, scales, nested) if reduction.steps else \
        {"checked": [], "accepted_model": None, "traces": {}}
    t4 = time.perf_counter()
    timing["reduction_check_s"] = t4 - t3
    modal = modal_sensitivity(b.params, couplings_of(b), b.scenario.load, names) if with_modes else []
    timing["modal_s"] = time.perf_counter() - t4
    values = np.array([float(getattr(b.params, n)) for n in names])
    return Study(names, values, jac, pert, scales, ranking, reduction, check, modal, full_trace, timing)


# ----------------------------------------------------------------------------- tables

def sensitivity_table(st: Study) -> tuple[list[str], list[list]]:
    """`sensitivity.csv`: one row per free parameter, most influential first."""
    header = (["param", "value"] + [f"dlog_{f}" for f in FEATURE_NAMES] + [f"perturb50_{f}" for f in FEATURE_NAMES]
              + ["score_dlog", "score_perturb50", "score_combined", "rank"])
    rows = []
    r = st.ranking
    for i in np.argsort(r.rank):
        rows.append([st.names[i], float(st.values[i])] + [float(x) for x in st.jac.J[:, i]]
                    + [float(x) for x in st.pert.relative[i]]
                    + [float(r.score_dlog[i]), float(r.score_perturb[i]), float(r.combined[i]), int(r.rank[i])])
    return header, rows


def modal_table(rows: list[dict], names: Sequence[str]) -> tuple[list[str], list[list]]:
    """`modal_sensitivity.csv`: one row per mode and condition; `dlog_f_<p>` = d f / d ln p (Hz),
    `dlog_zeta_<p>` = d zeta / d ln p."""
    header = (["condition", "mode", "frequency_hz", "damping_ratio"] + [f"dlog_f_{n}" for n in names]
              + [f"dlog_zeta_{n}" for n in names])
    return header, [[m["condition"], m["mode"], m["frequency_hz"], m["damping_ratio"]]
                    + [m["dlog"][n] for n in names] + [m["dlog_zeta"][n] for n in names] for m in rows]


def summary(st: Study) -> dict:
    """The JSON-ready report of a study (no traces)."""
    red = st.reduction
    return {
        "free": list(st.names),
        "features": {n: float(v) for n, v in zip(FEATURE_NAMES, st.jac.values)},
        "feature_scales_N": {n: float(v) for n, v in zip(FEATURE_NAMES, st.scales)},
        "perturbation_factor": st.pert.factor,
        "jacobian": {"method": ("jax.jacfwd over ln(params) through diffrax.ForwardMode (one solve, "
                                f"{len(st.names)} tangents)") if st.timing["jacobian_mode"] == "forward" else
                     "jax.jacrev over ln(params) through diffrax.RecursiveCheckpointAdjoint",
                     **{k: v for k, v in st.timing.items() if k.startswith("jacobian")}},
        "ranking": st.ranking.to_dict(),
        "reduction": {
            "considered": list(red.considered),
            "suggested_deletions": [{"unit": lbl, "removes": list(g)} for lbl, g in red.units],
            "skipped": red.skipped,
            "suggested_model": ({"name": red.final.name, "rigid": sorted(red.final.rigid),
                                 "absent": sorted(red.final.absent), "removed": list(red.final.removed)}
                                if red.final is not None else None),
            "check": st.check["checked"],
            "accepted_model": st.check["accepted_model"],
        },
        "modal_sensitivity": st.modal,
        "timing_s": {k: v for k, v in st.timing.items() if k.endswith("_s")},
    }


def tornado_data(st: Study, features: Sequence[str] = ("Fx_max", "Fx_min", "Fz_max", "Fz_min")):
    """Bars of the tornado chart: `(names in rank order, features, perturb %, linear %)`.

    perturb = (f^(i) - f) / s_j, linear = ln(1.5) J_ji / s_j, both in % of the scale.
    """
    idx = [FEATURE_NAMES.index(f) for f in features]
    order = np.argsort(st.ranking.rank)
    s = st.scales[idx]
    pert = 100 * (st.pert.perturbed[order][:, idx] - st.pert.base[idx]) / s
    lin = 100 * math.log(st.pert.factor) * st.jac.J[idx][:, order].T / s
    return [st.names[i] for i in order], list(features), pert, lin
