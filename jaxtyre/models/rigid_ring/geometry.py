r"""The enveloping geometry inside the solve: the effective road built from the parameters.

The rigid ring sees the road through the two-cam filter (`jaxtyre.road.envelope`), whose
shape $a_e, b_e, c_e$ and spacing $l_s$ are tyre parameters. A test built with
`geometry` bounds rebuilds its effective road inside the solve from the call's
parameters, so the cams can be fitted and differentiated like any coupling
(`jt.jacobian(b, ["a_e", "l_s"])`, `fit(free=[..., "l_s"])`).

**Cost: a window.** The cams only change the road where the profile is not flat. At
build time the window is the non-flat part of the profile widened by the distance at which
the cams the bounds allow first lift off the flat road (`cam_reach`: a fraction of
$\max a_e$ set by the obstacle's height over the cams' height and their order) plus
$\max l_s / 2$ (and 4 samples); outside it the
effective road is the profile itself (height $w = p$, slope 0). Inside the window the
envelope runs on $2K + 1$ offsets, $K = \lceil \max a_e / \Delta x \rceil$, so the cost per
member is $O((n_\mathrm{window} + 2K) (2K + 1))$, independent of the lead-in's length; where
the window is mostly flat (a cleat, a step, a plank: $C$ runs of equal height and single
samples with $2C < 2K + 1$) the same max is taken over the runs (`road.envelope.CamRuns`),
$O((n_\mathrm{window} + 2K)\,C)$: for the cleat with $a_e \le 0.99$ m, 3 runs instead of 1985
offsets, and 128 members' windows in 0.02 s instead of 1.7 s (measured on 2 cores).
The integration may skip the lead-in only until the widest cams reach the window.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ...road import EffectiveRoad, Profile, envelope
from ...road.envelope import CamRuns, envelope_runs
from .params import L_S_MAX_OVER_R0, MAX_CAM_LENGTH, RATIO_NAMES, check_ratio_bounds

#: The cam parameters that may be traced (fitted, differentiated) with a geometry window.
GEOMETRY_NAMES = ("a_e", "b_e", "c_e", "l_s")


class GeometryWindow(eqx.Module):
    """Where (grid indices `i0 .. i1` of the profile) and how wide (`K` offsets) the cams are rebuilt."""

    i0: int = eqx.field(static=True)
    i1: int = eqx.field(static=True)
    K: int = eqx.field(static=True)
    bounds: tuple = eqx.field(static=True)  # ((name, lower, upper), ...)
    runs: CamRuns | None = eqx.field(static=True, default=None)  # the window's flat runs, when cheaper

    @property
    def x_first(self) -> float:
        """Index of the first sample the widest cams may change (for the quiet lead-in)."""
        return self.i0


def default_bounds(name: str, p) -> tuple[float, float]:
    """Default search bounds of a cam parameter around the tyre's value `p`:
    a_e, b_e within a factor 2 (a_e at most `MAX_CAM_LENGTH` radii), c_e in 1.1 .. 4,
    l_s within a factor 3 (at most the tyre's diameter)."""
    v, r = float(getattr(p, name)), float(p.r_free)
    if name == "a_e":
        return 0.5 * v, min(2.0 * v, MAX_CAM_LENGTH * r)
    if name == "b_e":
        return 0.5 * v, 2.0 * v
    if name == "c_e":
        return min(1.1, v), max(4.0, v)
    if name == "l_s":
        return v / 3.0, min(3.0 * v, 2.0 * r)
    raise ValueError(f"{name!r} is not a cam parameter ({', '.join(GEOMETRY_NAMES)})")


def check_bounds(bounds: dict, p) -> tuple:
    """`bounds` {name: (lower, upper)} for the cam parameters, checked against physics.

    Rules: names among `GEOMETRY_NAMES` (absolute cams) or the dimensionless ratios of
    `rigid_ring.ratios` (`RATIO_NAMES`, checked there); 0 < lower <= value <= upper, finite;
    the order `c_e` > 1 (a superellipse with $c_e \\le 1$ has corners, not a rounded cam); a cam
    half length of at most `MAX_CAM_LENGTH` unloaded radii (MF-Swift's ELLIPS_LENGTH, 1.46 for
    the TNO tyre: the cam is a filter shape, longer than the tyre, but not without bound); the
    spacing no more than the tyre's diameter.
    """
    out = []
    r = float(p.r_free)
    ratio = {n: b for n, b in bounds.items() if n in RATIO_NAMES}
    out += [(n, lo, hi) for n, (lo, hi) in check_ratio_bounds(ratio).items()]
    for n, (lo, hi) in bounds.items():
        if n in RATIO_NAMES:
            continue
        if n not in GEOMETRY_NAMES:
            raise ValueError(f"geometry bound {n!r} is not a cam parameter ({', '.join(GEOMETRY_NAMES + RATIO_NAMES)})")
        lo, hi = float(lo), float(hi)
        v = float(getattr(p, n))
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= v <= hi):
            raise ValueError(f"geometry bound {n} = [{lo:g}, {hi:g}] must satisfy 0 < lower <= {v:g} <= upper")
        if n == "c_e" and lo <= 1.0:
            raise ValueError(f"geometry bound c_e = [{lo:g}, {hi:g}]: the cam order must be > 1")
        if n == "a_e" and hi > MAX_CAM_LENGTH * r:
            raise ValueError(f"geometry bound a_e = [{lo:g}, {hi:g}] m: a cam half length must be <= "
                             f"{MAX_CAM_LENGTH:g} unloaded radii ({MAX_CAM_LENGTH * r:g} m; MF-Swift's ELLIPS_LENGTH "
                             f"is 1.46)")
        if n == "l_s" and hi > 2.0 * r:
            raise ValueError(f"geometry bound l_s = [{lo:g}, {hi:g}] m: the cam spacing must be <= the tyre's "
                             f"diameter {2 * r:g} m")
        out.append((n, lo, hi))
    names = {n for n, _, _ in out}
    if names & set(RATIO_NAMES) and names & set(GEOMETRY_NAMES):
        raise ValueError(f"free: the cams are either lengths ({', '.join(sorted(names & set(GEOMETRY_NAMES)))}) or "
                         f"ratios ({', '.join(sorted(names & set(RATIO_NAMES)))}), not both")
    return tuple(sorted(out))


def cam_reach(a_max: float, b_min: float, c_max: float, rise: float) -> float:
    r"""Farthest distance (m) at which a cam lifts off a flat road next to an obstacle `rise` (m) higher.

    A cam whose lowest point is a distance $d$ from a sample $h$ above the flat level rests on
    that sample rather than on the flat road when $h + b_e(\sigma(d) - 1) > 0$, i.e.
    $\sigma(d) > 1 - h/b_e$: $d < a_e\,t^*$, $t^* = (1 - (1 - h/b_e)^{c_e})^{1/c_e}$ ($t^* = 1$
    for $h \ge b_e$). $t^*$ grows with $h/b_e$ and with $c_e$, so the largest cam length, the
    smallest height and the largest order of the bounds give the bound's reach.
    """
    r = min(max(rise, 0.0) / b_min, 1.0)
    return a_max * (1.0 - (1.0 - r) ** c_max) ** (1.0 / c_max)


def make_window(profile: Profile, p, bounds: tuple) -> GeometryWindow:
    """The window of `profile` the cams can change, for the largest cams `bounds` allow.

    Beyond the window's ends no cam the bounds allow lifts off the flat road (`cam_reach`,
    with the profile's whole height range as the rise), widened by half the largest spacing.
    With ratio bounds the cam spacing follows the member's deflection, so the window allows
    the largest spacing there is (the tyre's radius, `rigid_ring_ratios.apply_ratios`' cap)."""
    lo = {n: v for n, v, _ in bounds}
    b = {n: hi for n, _, hi in bounds}
    r0 = float(p.r_free)
    a_max = max(b.get("a_e", float(p.a_e)), b.get("ellips_length", 0.0) * r0, float(p.a_e))
    l_max = L_S_MAX_OVER_R0 * r0 if set(b) & set(RATIO_NAMES) else max(b.get("l_s", float(p.l_s)), float(p.l_s))
    b_min = min(lo.get("b_e", float(p.b_e)), lo.get("ellips_height", math.inf) * r0, float(p.b_e))
    c_max = max(b.get("c_e", float(p.c_e)), b.get("ellips_order", 0.0), float(p.c_e))
    dx = profile.dx
    z = np.asarray(profile.z)
    n = z.size
    K = max(1, int(math.ceil(a_max / dx)), int(math.ceil(0.5 * l_max / dx)))
    busy = np.nonzero(np.diff(z) != 0)[0]
    if busy.size == 0:  # a flat road: nothing to rebuild (an empty window would not compile; keep 2 samples)
        return GeometryWindow(0, min(2, n), K, bounds)
    lift = cam_reach(a_max, b_min, c_max, float(z.max() - z.min()))
    reach = int(math.ceil((lift + 0.5 * l_max) / dx)) + 4
    i0, i1 = max(0, int(busy.min()) - reach), min(n, int(busy.max()) + 2 + reach)
    runs = CamRuns.of(z[i0:i1])
    return GeometryWindow(i0, i1, K, bounds, runs if 2 * runs.count < 2 * K + 1 else None)


def union_window(profile: Profile, windows) -> GeometryWindow:
    """One window of `profile` that holds every one of `windows` (same bounds): the cams are
    rebuilt over all of it, and outside each test's own window the road is flat for its
    widest cams, so the envelope there is the profile itself."""
    windows = list(windows)
    i0, i1, K = min(w.i0 for w in windows), max(w.i1 for w in windows), max(w.K for w in windows)
    runs = CamRuns.of(np.asarray(profile.z)[i0:i1])
    return GeometryWindow(i0, i1, K, windows[0].bounds, runs if 2 * runs.count < 2 * K + 1 else None)


def effective_road(profile: Profile, win: GeometryWindow, a_e, b_e, c_e, l_s) -> EffectiveRoad:
    r"""The effective road for (possibly traced) cams: the envelope in the window, the profile outside.

    Outside the window the profile is flat for at least the widest cams' reach, where the
    envelope is exactly the profile's height with zero slope. Differentiable in the cam
    parameters (`road.envelope`).
    """
    i0, i1 = win.i0, win.i1
    z = jnp.asarray(profile.z)
    sub = Profile(profile.x0 + i0 * profile.dx, profile.dx, z[i0:i1], profile.x_ref)
    if win.runs is not None:  # a mostly flat window: the max over its runs (exact, O(n C))
        e = envelope_runs(sub, win.runs, a_e, b_e, c_e, l_s, win.K)
    else:
        e = envelope(sub, a_e, b_e, c_e, l_s, max_half_window=win.K)
    w = z.at[i0:i1].set(e.w)
    tb = jnp.zeros_like(z).at[i0:i1].set(e.tan_beta)
    dw = jnp.zeros_like(z).at[i0:i1].set(e.dwdx)
    return EffectiveRoad(x0=profile.x0, dx=profile.dx, w=w, tan_beta=tb, dwdx=dw, x_ref=profile.x_ref)
