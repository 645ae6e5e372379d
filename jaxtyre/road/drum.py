r"""The drum rig's road (SAE J2730): a cleat fixed on a drum of radius $R_d$ under a fixed axle.

The axle stands above the drum's centre; the drum's surface moves under the wheel at the
surface speed $V$. The road coordinate $s$ is the arc length along the drum's surface (the
cleat profile $p(s)$ is laid on it as on a flat road), and the wheel's contact point travels
along it at $V$, as on the flat road. In the wheel's frame the surface sags below its tangent
plane at the drum's top by

$$ \mathrm{sag}(d) = R_d - \sqrt{R_d^2 - d^2} = \frac{d^2}{R_d + \sqrt{R_d^2 - d^2}}
   \approx \frac{d^2}{2 R_d} $$

at a distance $d$ from the top (written in the second form: no cancellation, and exactly 0
for $R_d = \infty$). A point of the profile at arc position $s'$ is taken to lie at the
horizontal distance $d = s' - X$ from the top ($X$ the contact point) and at the height
$p(s') - \mathrm{sag}(s' - X)$ (the approximations and their sizes: `docs/drum.md`).

**Static contact: two convex circles.** The undeformed tyre (radius $R_t$, the unloaded
radius) pressed a depth $\delta$ onto a flat road cuts a chord of half length
$a_\mathrm{flat}^2 = 2 R_t \delta - \delta^2$. Onto a drum, the two circles' centres are
$R_t + R_d - \delta$ apart and their common chord has (intersecting circles; to first order
in $\delta$, the effective radius $R^* = R_t R_d / (R_t + R_d)$ of Hertz contact)

$$ a_\mathrm{drum}^2 = 2 \delta \frac{R_t R_d}{R_t + R_d} + O(\delta^2), \qquad
   \frac{a_\mathrm{drum}^2}{a_\mathrm{flat}^2} = \frac{R_d}{R_t + R_d} + O(\delta / R) .$$

`contact_ratio` is $a_\mathrm{drum}/a_\mathrm{flat} = 1/\sqrt{1 + R_t/R_d}$ at the same
deflection. **What follows the shorter patch** (`on_drum`): the cam spacing
$l_s$ = ELLIPS_SHIFT $\cdot\, a$ (the tandem cams sit inside the patch), the contact half length
`a_half`, and the contact stiffness $k_\mathrm{contact}$ (seed 002 Eq. 3 over the patch
$2a \times w$: fewer tread blocks carry the load in parallel), its damper with it at the same
damping ratio ($c \propto \sqrt{k}$). The cam shape ($a_e, b_e, c_e$ from the unloaded radius),
the sidewall and residual springs (the carcass) and the masses (the tyre's, measured off the
drum) stay the tyre's: the drum's curvature enters the enveloping through the sag instead.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

#: The smallest drum, in the tyre's unloaded radii: below it the first-order patch law and the
#: sag-on-the-arc approximation are no longer small (SAE J2730 drums are 1.7 to 3 m across).
MIN_RADIUS_OVER_TYRE = 1.0


def sag(d, radius):
    r"""$R_d - \sqrt{R_d^2 - d^2}$ (m), the drop of the drum's surface a distance `d` (m) from its top.

    Written as $d^2 / (R_d + \sqrt{R_d^2 - d^2})$: exact, no cancellation for $d \ll R_d$, and 0
    for `radius` = inf. Valid for $|d| < R_d$ (NaN beyond)."""
    d = jnp.asarray(d, dtype=float)
    if isinstance(radius, (int, float)) and math.isinf(radius):
        return 0.0 * d
    return d * d / (radius + jnp.sqrt(radius * radius - d * d))


def sag_slope(d, curvature):
    r"""$\mathrm{d}\,\mathrm{sag}/\mathrm{d}d = \kappa d / \sqrt{1 - (\kappa d)^2}$ for the curvature
    $\kappa = 1/R_d$ (traceable; exactly 0 for $\kappa = 0$)."""
    kd = curvature * d
    return kd / jnp.sqrt(1.0 - kd * kd)


def sag_curvature(d, curvature):
    r"""`sag` from the curvature $\kappa = 1/R_d$: $\kappa d^2 / (1 + \sqrt{1 - (\kappa d)^2})$
    (traceable; exactly 0 for the flat road, $\kappa = 0$)."""
    kd = curvature * d
    return curvature * d * d / (1.0 + jnp.sqrt(1.0 - kd * kd))


def curvature(radius) -> float:
    """$1 / R_d$ (1/m); 0 for the flat road (`radius` None or inf)."""
    return 0.0 if radius is None or math.isinf(radius) else 1.0 / float(radius)


def contact_ratio(r_tyre, radius):
    r"""$a_\mathrm{drum} / a_\mathrm{flat} = \sqrt{R_d / (R_t + R_d)} = 1/\sqrt{1 + R_t/R_d}$
    (first order in the deflection; 1 exactly for `radius` = inf). Traceable in `r_tyre`."""
    return 1.0 / jnp.sqrt(1.0 + r_tyre * (1.0 / radius))


def on_drum(p, radius):
    r"""The tyre `p` (`TyreParams`) as its contact sees a drum of `radius` (m): `a_half`, `l_s`
    scaled by `contact_ratio` $\rho$, `k_contact` by $\rho$, `c_contact` by $\sqrt\rho$ (module
    docstring). `radius` = inf returns the same values (a factor 1.0 exactly)."""
    rho = contact_ratio(p.r_free, radius)
    return p.replace(a_half=p.a_half * rho, l_s=p.l_s * rho, k_contact=p.k_contact * rho,
                     c_contact=p.c_contact * jnp.sqrt(rho))


def check_radius(radius, r_tyre: float, where: str = "drum_radius") -> float:
    """`radius` (m) as a float, checked: a number, inf (a flat belt) or >= the tyre's unloaded radius."""
    if isinstance(radius, bool) or not isinstance(radius, (int, float)) or math.isnan(radius):
        raise ValueError(f"{where} = {radius!r} must be a number of metres (the drum's outer radius, "
                         f"or inf for a flat belt)")
    radius = float(radius)
    lo = MIN_RADIUS_OVER_TYRE * float(r_tyre)
    if not radius >= lo:
        raise ValueError(f"{where} = {radius:g} m must be >= the tyre's unloaded radius {lo:.4g} m (a drum smaller "
                         f"than the tyre is outside the drum contact's approximations; SAE J2730 drums are "
                         f"0.85 to 1.5 m in radius)")
    return radius


