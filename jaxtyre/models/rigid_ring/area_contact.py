r"""The area (in-plane volume) contact of the rigid ring: Vesimaki's method as in seed 001.

Blundell & Harty describe Vesimaki's volume contact: the tyre's profile penetrates the road;
the penetrated volume (in the wheel plane: an area) gives an effective penetration through a
look-up table made once per tyre on a flat road, the area-weighted road normal gives the force
direction and the area-weighted friction the effective $\mu$. Here it is a second way, beside the
two cams (`jaxtyre.road.envelope`), to turn the road profile into the rigid ring's effective road
$(w, \tan\beta, \mathrm{d}w/\mathrm{d}X)$ on the road grid: `--contact area`. The tables have the
grid and type of the cams' (`EffectiveRoad`), so the dynamics code is unchanged.

**Profile.** A circle of radius $R$ = `r_free` whose lowest point lies $X$ (the contact's
position on the road) and $d_\mathrm{ref}$ below the effective road height $w(X)$: a sample at
horizontal offset $u = k\,\Delta x$ lies $\mathrm{sag}(u) = u^2 / (R + \sqrt{R^2 - u^2})$ above
the lowest point. $d_\mathrm{ref} = a^2 / (R + \sqrt{R^2 - a^2})$, $a$ = `a_half`: on a flat road
the circle's chord is the tyre's contact length $2a$ (the circle is the tyre's undeflected outer
profile; the carcass deflection that makes the real footprint shorter than the circle's chord at
the wheel's static deflection is the rigid ring's, not the profile's).

**Smooth overlap.** The overlap depth at each road sample under the circle is

$$\delta_k(w) = \varepsilon\,\mathrm{softplus}\!\left(\frac{z_{j+k} - w + d_\mathrm{ref} - \mathrm{sag}(k\Delta x)}{\varepsilon}\right),
\qquad A_j(w) = \sum_k \delta_k\,\Delta x$$

($\varepsilon$ = `SMOOTHING` = 0.1 mm, a fifth of the 0.5 mm road grid: $\delta = \max(0, \cdot)$
to within $\varepsilon \ln 2 = 0.07$ mm at a contact edge and to $\varepsilon e^{-g/\varepsilon}$ a gap
$g$ away, so $A$ is $C^\infty$ in the heights, $R$, $a$ and $\varepsilon$, and `jax.grad` works
through it). Samples whose sag exceeds $d_\mathrm{ref}$ + the profile's height range +
$30\varepsilon$ are left out (their term is below $10^{-13}\varepsilon$).

**Flat-road table.** $A_\mathrm{flat}(d) = \sum_k \varepsilon\,\mathrm{softplus}((d - \mathrm{sag}_k)/\varepsilon)\,\Delta x$
on `TABLE_POINTS` penetrations, computed once per tyre with the same quadrature as the road's
overlap (so that a flat road gives $w = 0$ exactly; it equals the circle segment
$R^2\arccos((R-d)/R) - (R-d)\sqrt{2Rd - d^2}$ to the quadrature's error,
`tests/test_area_contact.py`). Its inverse $d(A)$ (piecewise linear) is the effective penetration.

**Effective height.** The profile rides over the road at its reference penetration: $w$ solves
$A_j(w) = A_\mathrm{flat}(d_\mathrm{ref})$, by `ITERATIONS` (6) steps of

$$ w \leftarrow w + d(A_j(w)) - d(A_\mathrm{flat}(d_\mathrm{ref})) $$

from $w_0$ = the profile's mean over $|u| \le a$: the table maps the area in excess of the flat
road's into the flat-road penetration it stands for (exact in one step on any flat road, where
it is the Newton step; on an obstacle the error falls by $1 - L_\mathrm{wet}/L_\mathrm{flat}$ per
step, $L$ the wetted lengths). One step from $w_0 = 0$ is the circle held at the flat road's
height (the fixed axle's profile): `iterations=1`.

**Normal and contact point.** The road pushes on the profile with a pressure proportional to the
local depth along each surface element's area vector $(-z', 1)\,\Delta x$ (a Winkler bed), so the
force direction is the depth-weighted normal, $\tan\beta = \sum_k \delta_k z'_{j+k} / \sum_k \delta_k$
($z'$ central differences: a vertical face of height $h$ counts $h$ times the mean depth beside
it, whatever the grid). The contact point is the overlap's centroid, $X + \sum_k \delta_k u_k /
\sum_k \delta_k$; the rigid ring's normal force passes through the ring centre (its contact has no
moment arm), so the centroid is reported (`AreaTables.x_centroid`), not used. The effective
friction $\sum_k \delta_k \mu_k / \sum_k \delta_k$ is `AreaTables.mu_eff` for a friction map
(`mu=`); on a road of one $\mu$ it is that $\mu$, which the rigid ring already uses.

`dwdx` is a central difference of $w$ at every grid point (computed one sample beyond each end),
as the cams'. Not modelled: the .tir's [SHAPE] (the profile is the circle), a drum (`--rig drum`
takes the cams), fitting the geometry (the cams' a_e, b_e, c_e, l_s have no role here).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ...road.drum import sag as drum_sag
from ...road.envelope import EffectiveRoad
from ...road.grid import concrete_float, is_concrete
from ...road.profiles import Profile

__all__ = ["CONTACT_NAMES", "SMOOTHING", "ITERATIONS", "TABLE_POINTS", "AreaTables", "FlatTable", "area_contact",
           "area_road", "flat_table", "reference_depth", "sag", "half_window"]

#: The rigid ring's contact methods (`Scenario.contact`, `--contact`).
CONTACT_NAMES = ("cams", "area")
#: m, the softplus scale of the overlap depth.
SMOOTHING = 1.0e-4
#: Fixed-point steps of the effective height.
ITERATIONS = 6
#: Penetrations in the flat-road table.
TABLE_POINTS = 512
#: The window reaches samples this many smoothing scales beyond the deepest possible overlap.
MARGIN_EPS = 30.0
_OUT_OF_REACH = 1.0  # m, the sag given to offsets beyond the circle (softplus(-1 m / eps) = 0)
_BUCKET = 2048  # samples: profiles are edge-padded to a multiple (one compilation per length class)


def check_contact(scn) -> None:
    """`scn.contact` is one of `CONTACT_NAMES`, and the area contact is off the drum."""
    if scn.contact not in CONTACT_NAMES:
        raise ValueError(f"contact = {scn.contact!r} is unknown: choose one of {', '.join(CONTACT_NAMES)}")
    if scn.contact != "cams" and scn.rig == "drum":
        raise ValueError(f"contact = {scn.contact!r} applies to the rigid ring models off the drum, not on "
                         f"rig = {scn.rig!r}")


def sag(u, radius):
    r"""Height (m) of the circle of `radius` above its lowest point at horizontal offset `u` (m):
    $u^2 / (R + \sqrt{R^2 - u^2})$ (no cancellation); `_OUT_OF_REACH` for $|u| \ge R$."""
    inside = jnp.abs(u) < radius
    us = jnp.where(inside, u, 0.0)
    return jnp.where(inside, drum_sag(us, radius), _OUT_OF_REACH)


def reference_depth(radius, a_half):
    r"""$d_\mathrm{ref} = a^2/(R + \sqrt{R^2 - a^2})$ (m): the circle's penetration whose chord is $2a$."""
    return a_half**2 / (radius + jnp.sqrt(radius**2 - a_half**2))


def half_window(radius: float, depth: float, dx: float, eps: float = SMOOTHING) -> int:
    r"""Offsets each side (static int) reaching every sample that a circle of `radius` pressed
    `depth` (m: $d_\mathrm{ref}$ + the profile's height range) into the road can touch, plus
    `MARGIN_EPS` smoothing scales."""
    reach = min(depth + MARGIN_EPS * eps, radius)
    u = math.sqrt(max(2.0 * radius * reach - reach**2, 0.0))
    return max(1, min(int(math.ceil(u / dx)) + 1, int(math.floor(radius / dx))))


class FlatTable(NamedTuple):
    """The flat-road table: penetrations `d` (m, increasing) and the overlap areas `area` (m^2)."""

    d: jnp.ndarray
    area: jnp.ndarray

    def penetration(self, area):
        """The effective penetration (m) of an overlap `area` (m^2): the table inverted (linear)."""
        return jnp.interp(area, self.area, self.d)


def flat_table(radius, dx: float, K: int, d_max, eps=SMOOTHING, points: int = TABLE_POINTS) -> FlatTable:
    r"""$A_\mathrm{flat}(d)$ for $d$ from $-30\varepsilon$ to `d_max` (m): the smooth overlap of the circle
    centred on a grid point pressed $d$ into a flat road, summed over the offsets $|k| \le K$."""
    s = sag(jnp.arange(-K, K + 1) * dx, radius)
    d = jnp.linspace(-MARGIN_EPS * eps, d_max, points)
    area = jnp.sum(eps * jax.nn.softplus((d[:, None] - s[None, :]) / eps), axis=1) * dx
    return FlatTable(d, area)


class AreaTables(NamedTuple):
    """The area contact on the road grid (each `(n,)`): the effective road and what else it gives."""

    w: jnp.ndarray  # m, effective height
    tan_beta: jnp.ndarray  # -, the depth-weighted road normal's slope
    dwdx: jnp.ndarray  # -, central difference of w
    x_centroid: jnp.ndarray  # m, the overlap's centroid ahead of the contact point X
    area: jnp.ndarray  # m^2, the overlap at the solution (= the flat road's at d_ref, to `residual`)
    residual: jnp.ndarray  # m, the last step's change of w (the fixed point's error, about)
    mu_eff: jnp.ndarray | None  # -, the depth-weighted friction (None without a friction map)


def _moments(zp, slope, mu, w, d_ref, s, eps, dx, N: int):
    """Sums over the offsets for each of the N contact points: (A, sum delta z', sum delta u, sum delta mu)."""
    K = (s.shape[0] - 1) // 2

    def body(i, carry):
        a, m1, mu_, mm = carry
        delta = eps * jax.nn.softplus((lax.dynamic_slice_in_dim(zp, i, N) - w + d_ref - s[i]) / eps)
        a = a + delta
        m1 = m1 + delta * lax.dynamic_slice_in_dim(slope, i, N)
        mu_ = mu_ + delta * ((i - K) * dx)
        if mu is not None:
            mm = mm + delta * lax.dynamic_slice_in_dim(mu, i, N)
        return a, m1, mu_, mm

    zero = jnp.zeros((N,), dtype=zp.dtype)
    a, m1, mu_, mm = lax.fori_loop(0, s.shape[0], body, (zero, zero, zero, zero))
    return a * dx, m1, mu_, mm


def _area_only(zp, w, d_ref, s, eps, dx, N: int):
    def body(i, a):
        return a + eps * jax.nn.softplus((lax.dynamic_slice_in_dim(zp, i, N) - w + d_ref - s[i]) / eps)

    return lax.fori_loop(0, s.shape[0], body, jnp.zeros((N,), dtype=zp.dtype)) * dx


def _window_range(zp, K: int, N: int):
    """The lowest and highest sample in each contact point's window of 2K + 1 offsets."""
    zs = lax.stop_gradient(zp)

    def body(i, carry):
        lo, hi = carry
        zi = lax.dynamic_slice_in_dim(zs, i, N)
        return jnp.minimum(lo, zi), jnp.maximum(hi, zi)

    return lax.fori_loop(0, 2 * K + 1, body, (jnp.full((N,), jnp.inf), jnp.full((N,), -jnp.inf)))


def _tables(z, mu, dx: float, radius, a_half, eps, K: int, iterations: int, d_max):
    """The area contact's tables on the grid of `z` (see the module docstring)."""
    n = z.shape[0]
    N = n + 2  # one point beyond each end (for dwdx)
    idx = jnp.arange(N + 2 * K + 2) - (K + 2)
    zq = z[jnp.clip(idx, 0, n - 1)]  # edge-extended, one more sample each side for the slope
    zp = zq[1:-1]  # zp[j + i] is the sample at offset i - K from grid point j - 1
    slope = (zq[2:] - zq[:-2]) / (2.0 * dx)
    mup = None if mu is None else mu[jnp.clip(idx[1:-1], 0, n - 1)]
    s = sag(jnp.arange(-K, K + 1) * dx, radius)
    d_ref = reference_depth(radius, a_half)
    table = flat_table(radius, dx, K, d_max, eps)
    # the flat road's area, by the same kernel on the same shape: a flat window gives it bit for bit
    a_ref = _area_only(jnp.zeros_like(zp), jnp.zeros((N,), dtype=zp.dtype), d_ref, s, eps, dx, N)
    d_target = table.penetration(a_ref)
    # start: the profile's mean over the flat road's chord |u| <= a_half
    box = (jnp.abs(jnp.arange(-K, K + 1) * dx) <= lax.stop_gradient(a_half)).astype(zp.dtype)
    w = jnp.convolve(zp, box / jnp.sum(box), mode="valid")
    step = jnp.zeros_like(w)
    for _ in range(iterations):
        step = table.penetration(_area_only(zp, w, d_ref, s, eps, dx, N)) - d_target
        w = w + step
    # a window of one height c (a flat road) is w = c exactly, as the cams give it (rounding in the
    # iterates otherwise leaves 1e-18 m; the value is snapped, the derivative stays the iterates')
    lo, hi = _window_range(zp, K, N)
    centre = zp[K:K + N]
    w = w + lax.stop_gradient(jnp.where(lo == hi, centre - w, 0.0))
    area, m1, mu_, mm = _moments(zp, slope, mup, w, d_ref, s, eps, dx, N)
    weight = area / dx
    tan_beta = m1 / weight
    x_c = mu_ / weight
    dwdx = (w[2:] - w[:-2]) / (2.0 * dx)
    mu_eff = None if mu is None else (mm / weight)[1:-1]
    return AreaTables(w[1:-1], tan_beta[1:-1], dwdx, x_c[1:-1], area[1:-1], jnp.abs(step)[1:-1], mu_eff)


_tables_jit = jax.jit(_tables, static_argnames=("dx", "K", "iterations"))


def _pad(a, nb: int):
    if is_concrete(a):
        a = np.asarray(a, dtype=float)
        return jnp.asarray(np.pad(a, (0, nb - a.shape[0]), mode="edge"))
    return jnp.pad(a, (0, nb - a.shape[0]), mode="edge")


def area_contact(profile: Profile, radius, a_half, eps=SMOOTHING, iterations: int = ITERATIONS, mu=None,
                 max_half_window: int | None = None, height_range: float | None = None) -> AreaTables:
    r"""The area contact of a circle of `radius` (m; the tyre's `r_free`) over `profile`, with the
    reference penetration of the contact half length `a_half` (m), smoothing `eps` (m) and
    `iterations` fixed-point steps; `mu` (optional, `(n,)`): a friction map, giving `mu_eff`.

    Differentiable in `radius`, `a_half`, `eps`, the profile heights and `mu`. The window of
    offsets (static) comes from the concrete values: when `radius` or `a_half` are traced pass
    `max_half_window` (samples each side) and `height_range` (m, the profile's max - min; default
    from the concrete profile) for the largest values they take. One-line ValueErrors on bad input.
    """
    where = "area_contact"
    for name, v in (("radius", radius), ("a_half", a_half), ("eps", eps)):
        f = concrete_float(v)
        if f is not None and not (math.isfinite(f) and f > 0.0):
            raise ValueError(f"{where}: {name} must be finite and > 0 m, got {f!r}")
    R, a = concrete_float(radius), concrete_float(a_half)
    if R is not None and a is not None and not a < R:
        raise ValueError(f"{where}: a_half = {a!r} m must be < radius = {R!r} m")
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
        raise ValueError(f"{where}: iterations must be an int >= 1, got {iterations!r}")
    if height_range is None:
        if not is_concrete(profile.z):
            raise ValueError(f"{where}: the profile heights are traced: pass height_range (m)")
        zc = np.asarray(profile.z)
        height_range = float(zc.max() - zc.min())
    d_ref = None if R is None or a is None else float(reference_depth(R, a))
    if max_half_window is None:
        if d_ref is None:
            raise ValueError(f"{where}: radius or a_half is traced: pass a static max_half_window (samples)")
        max_half_window = half_window(R, d_ref + height_range, profile.dx, concrete_float(eps) or SMOOTHING)
    K = int(max_half_window)
    # the table reaches the deepest overlap any iterate can see (the window's reach), with a margin
    d_max = (d_ref if d_ref is not None else reference_depth(radius, a_half)) + height_range + 0.002
    n = profile.z.shape[0]
    nb = -(-n // _BUCKET) * _BUCKET
    z = _pad(profile.z, nb)
    m = None if mu is None else _pad(jnp.broadcast_to(jnp.asarray(mu, dtype=float), (n,)), nb)
    t = _tables_jit(z, m, profile.dx, radius, a_half, eps, K=K, iterations=iterations, d_max=d_max)
    return AreaTables(*(None if v is None else v[:n] for v in t))


def area_road(profile: Profile, p, eps=SMOOTHING, iterations: int = ITERATIONS, **kw) -> EffectiveRoad:
    """The rigid ring's effective road (`EffectiveRoad`) of the area contact for the tyre `p`
    (`TyreParams`: its `r_free` and `a_half`): what `--contact area` runs on."""
    t = area_contact(profile, p.r_free, p.a_half, eps, iterations, **kw)
    return EffectiveRoad(x0=profile.x0, dx=profile.dx, w=t.w, tan_beta=t.tan_beta, dwdx=t.dwdx, x_ref=profile.x_ref)
