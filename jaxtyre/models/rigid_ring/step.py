"""The rigid ring's integration step: the spectrum of the linearised tyre and RKC2's cheapest stable step."""

from __future__ import annotations

import math

import jax
import numpy as np

from ...scenario import MAX_STEPS, Scenario, _positive, check_samples
from .equations import TAU_SLIDE, Couplings
from .params import TyreParams
from .rigs import FixedAxle
from .rkc import MAX_STAGES, stages_for
from .rkc import holds as rkc_holds
from .simulate import Solver

#: Largest |lambda| dt a fixed Tsit5 step may take for the fastest eigenvalue lambda of the
#: linearised tyre (`cosim`'s substeps, `Solver(method="tsit5")`). Tsit5's stability region
#: reaches about 3.5 on the negative real axis and 2.7 to 3.0 at 80 to 85 degrees from it
#: (the fastest tyre modes, the tread's, are heavily damped); 2.5 keeps a margin.
STABLE_LAMBDA_DT = 2.5


#: RKC2 (the default fixed step, `jaxtyre.models.rigid_ring.rkc`) takes the fewest stages whose stability
#: polynomial holds every eigenvalue of the linearised tyre scaled by this factor: the members
#: of a population (a fit moves the dampers and springs) up to 2x faster than the nominal survive.
STABILITY_MARGIN = 2.0


def _flat_road(x):
    z = jax.numpy.zeros_like(x)
    return z, z, z


@jax.jit
def _state_matrix(p: TyreParams, cfg: Couplings, load):
    """Jacobian of the fixed-axle right-hand side at the static state on a flat road (dampers in)."""
    from jax.flatten_util import ravel_pytree


    p = cfg.apply(p)
    rig = FixedAxle(0.0, load, 0.0)
    y0, setup = rig.initial(p)
    flat, unravel = ravel_pytree(y0)

    def f(v):
        return ravel_pytree(rig.rhs(0.0, unravel(v), p, cfg, _flat_road, setup)[0])[0]

    return jax.jacfwd(f)(flat)


def spectrum(p: TyreParams, cfg: Couplings, load: float) -> np.ndarray:
    r"""Eigenvalues $\lambda$ (1/s) of the tyre linearised on the fixed axle at `load` (N), and $-1/\tau_s$.

    The state matrix is the Jacobian of the right-hand side at the static equilibrium on a
    flat road, dampers included (the tyre's springs are linear, so this holds wherever the
    tread touches the road); the sliding bristle's relaxation rate $1/\tau_s$ is added (at
    rest it sticks). Non-finite entries give an array holding inf.
    """
    a = np.asarray(_state_matrix(p, cfg, float(load)))
    if not np.all(np.isfinite(a)):
        return np.array([np.inf])
    with np.errstate(all="ignore"):  # absurd parameters: an overflow is an infinite rate, not a warning
        try:
            ev = np.linalg.eigvals(a)
        except np.linalg.LinAlgError:
            return np.array([np.inf])
    return np.concatenate([ev, [-1.0 / TAU_SLIDE]])


def fastest_rate(p: TyreParams, cfg: Couplings, load: float) -> float:
    r"""Largest eigenvalue modulus $|\lambda|$ (1/s) of [`spectrum`][]: what limits an explicit step."""
    with np.errstate(all="ignore"):
        rate = float(np.max(np.abs(spectrum(p, cfg, load))))
    return rate if math.isfinite(rate) else math.inf


def rkc_stages(p: TyreParams, cfg: Couplings, load: float, dt: float):
    """RKC2's stages at step `dt` (s): the fewest that hold the [`spectrum`][] times `STABILITY_MARGIN`
    (`rkc.stages_for`), or None when `rkc.MAX_STAGES` cannot."""
    return stages_for(spectrum(p, cfg, load), dt, STABILITY_MARGIN)


def cheapest_step(eigenvalues, interval: float, dt_max: float, max_per_interval: int = 4096):
    """`(dt, stages)` of the cheapest RKC2 step that divides `interval` (s) into at most
    `max_per_interval` steps, is at most `dt_max` (s) and holds `eigenvalues` times
    `STABILITY_MARGIN`: the fewest evaluations (stages x steps) per interval, or None.

    More stages lengthen the stable real interval as $s^2$, but a lightly damped fast
    oscillation needs a shorter step (RKC's region is narrow along the imaginary axis). For
    each stage count the fewest steps per interval are found by bisection (the region holds
    a spectrum scaled down from one it holds, up to the small lobes at its edge: every
    answer is checked).
    """
    ev = np.asarray(eigenvalues, dtype=complex).ravel()
    if not np.all(np.isfinite(ev)):
        return None
    k0 = max(1, math.ceil(interval / dt_max - 1e-9))

    def holds(s, k):
        return rkc_holds(s, STABILITY_MARGIN * (interval / k) * ev)

    best = None
    for s in range(2, MAX_STAGES + 1):
        if best is not None and s * k0 >= best[0] * best[1]:
            break
        if not holds(s, max_per_interval):
            continue
        lo, hi = k0 - 1, max_per_interval  # holds(s, hi); find the fewest steps that hold
        if holds(s, k0):
            hi = k0
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (lo, mid) if holds(s, mid) else (mid, hi)
        if best is None or s * hi < best[0] * best[1]:
            best = (s, hi)
    if best is None:
        return None
    s, k = best
    return interval / k, stages_for(ev, interval / k, STABILITY_MARGIN) or s


def check_step(scn: "Scenario", p: TyreParams, cfg: Couplings) -> float:
    """The scenario's integration step (s), checked against the output sampling and the tyre's fastest mode.

    Accuracy bounds the step (`Solver().dt`, 1e-4 s, unless `--dt`); without `--dt` it is the
    cheapest RKC2 step of at most that and at most one output interval which divides the output
    interval and holds the tyre's spectrum (`cheapest_step`), its stages from the same rule
    (`step_stages`).
    """
    return step_stages(scn, p, cfg)[0]


def step_stages(scn: "Scenario", p: TyreParams, cfg: Couplings) -> tuple[float, int]:
    """`(dt, stages)`: the checked step (s), rounded down to divide the output interval, and RKC2's
    stages for it (`rkc_stages`)."""
    explicit = scn.dt is not None
    dt = _positive("dt", scn.dt) if explicit else None
    check_samples(scn)
    interval = 1.0 / scn.sample_rate
    if not explicit:  # the accuracy bound (`Solver().dt`, 1e-4 s), or one output interval where that is shorter:
        dt = min(Solver().dt, interval)  # a default is never an error (at 2000 Hz: 1e-4 s, as it always was)
    what = f"dt = {dt:g} s" + ("" if explicit else " (the default)")
    if dt > (1.0 + 1e-9) * interval:
        raise ValueError(f"{what} must be <= 1 / --sample-rate = {interval:g} s "
                         f"(at least one step per output sample)")
    if scn.duration / dt > MAX_STEPS:
        raise ValueError(f"{what} over --duration {scn.duration:g} s is {scn.duration / dt:.3g} steps; "
                         f"at most {MAX_STEPS} are allowed")
    rate = fastest_rate(p, cfg, scn.load)
    at_load = f"load = {scn.load:g} N: the tyre's fastest mode at this load"
    if not math.isfinite(rate):
        raise ValueError(f"{at_load} is not finite (the linearised tyre has infinite or NaN entries): no step "
                         f"can integrate it (a very light load or extreme parameters)")
    ev = spectrum(p, cfg, scn.load)
    dt = interval / math.ceil(interval / dt - 1e-9)  # whole steps per output sample (simulate._fixed_steps)
    if explicit:
        stages = stages_for(ev, dt, STABILITY_MARGIN)
        if stages is None:
            fix = cheapest_step(ev, interval, dt)
            advice = f"use --dt <= {fix[0]:.3g} s" if fix else "no step can integrate it"
            raise ValueError(
                f"{what} is more than the model can survive: the fastest mode of the linearised tyre has "
                f"|lambda| = {rate:.4g} 1/s, which no RKC2 stage count holds at this step with the stability "
                f"margin {STABILITY_MARGIN:g}; {advice}")
        return dt, stages
    # the default: the step accuracy sets (1e-4 s), or the cheapest shorter one a fast tyre needs
    # (a light load shrinks the tread mass; RKC2 holds a lightly damped fast mode at short steps only)
    k_max = max(1, min(int(MAX_STEPS * interval / scn.duration), 1 << 20))  # steps per interval allowed
    fix = cheapest_step(ev, interval, dt, max_per_interval=k_max)
    if fix is None:
        raise ValueError(f"{at_load} (|lambda| = {rate:.4g} 1/s) needs a step shorter than {interval / k_max:.3g} s: "
                         f"more than {MAX_STEPS} steps over --duration {scn.duration:g} s (a light load or stiff "
                         f"parameters make the tyre fast)")
    return fix
