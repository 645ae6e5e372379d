r"""Peak features of a force trace, exact and smooth, and the windows they are taken over.

The seed paper's identification compares the max and min of $F_x$ and the max of
$F_z$ over the test window and again inside a sub-window around the impact. Here:

- the **test window** is the whole trace;
- the **impact window** is found from the road and the speed (never hard-coded): the
  times at which the contact point $x_c \approx x_0 + V t$ lies where the effective road
  differs from flat, $|w| > 10^{-3} \max|w|$ or $|\tan\beta| > 10^{-3}\max|\tan\beta|$,
  widened by `IMPACT_PAD` on each side.

Features, per window $W$ (suffix `` for the test window, `_imp` for the impact window):
`Fx_max, Fx_min, Fz_max, Fz_min` and the times of those peaks `t_Fx_max ...`.

**Smooth counterparts** (for gradients): with temperature $\tau$ (N),

$$\operatorname{smax}_\tau f = \tau \log \frac{1}{|W|}\sum_{i \in W} e^{f_i/\tau},\qquad
\operatorname{smin}_\tau f = -\operatorname{smax}_\tau(-f),$$

so $\max f - \tau\log|W| \le \operatorname{smax}_\tau f \le \max f$ and the smooth value
tends to the exact one as $\tau \to 0$; the time of a peak is the soft-argmax
$\sum_i t_i\, \mathrm{softmax}(f/\tau)_i$.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

IMPACT_PAD = 0.02  # s, margin on each side of the impact window
PEAKS = ("Fx_max", "Fx_min", "Fz_max", "Fz_min")
WINDOWS = ("", "_imp")
#: Names of the peak-value features, in a fixed order.
FEATURE_NAMES = tuple(f + w for w in WINDOWS for f in PEAKS)
#: Names of the peak-time features (s).
TIME_NAMES = tuple("t_" + n for n in FEATURE_NAMES)


class Windows(NamedTuple):
    """Boolean masks over the output samples."""

    test: jnp.ndarray
    impact: jnp.ndarray


def impact_interval(road, x_start: float, speed: float, duration: float) -> tuple[float, float]:
    """(t0, t1) in s during which the contact point is on the non-flat part of the road."""
    x = np.asarray(road.x)
    w, tb = np.abs(np.asarray(road.w)), np.abs(np.asarray(road.tan_beta))
    active = (w > 1e-3 * max(w.max(), 1e-12)) | (tb > 1e-3 * max(tb.max(), 1e-12))
    if speed <= 0 or not active.any():
        return 0.0, duration
    xa, xb = x[active].min(), x[active].max()
    t0 = max(0.0, (xa - x_start) / speed - IMPACT_PAD)
    t1 = min(duration, (xb - x_start) / speed + IMPACT_PAD)
    if t1 <= t0:
        return 0.0, duration
    return float(t0), float(t1)


def windows(ts, road, x_start: float, speed: float) -> Windows:
    ts = np.asarray(ts)
    t0, t1 = impact_interval(road, x_start, speed, float(ts[-1]))
    return Windows(jnp.ones(ts.shape, bool), jnp.asarray((ts >= t0) & (ts <= t1)))


def _masked(f, mask, fill):
    return jnp.where(mask, f, fill)


def exact_features(ts, fx, fz, win: Windows):
    """`(values, times)`: arrays over FEATURE_NAMES (N) and TIME_NAMES (s)."""
    vals, times = [], []
    for mask in (win.test, win.impact):
        for f, sign in ((fx, 1.0), (fx, -1.0), (fz, 1.0), (fz, -1.0)):
            g = _masked(sign * f, mask, -jnp.inf)
            i = jnp.argmax(g)
            vals.append(sign * g[i])
            times.append(ts[i])
    return jnp.stack(vals), jnp.stack(times)


def smooth_features(ts, fx, fz, win: Windows, tau: float):
    """Smooth `(values, times)` with temperature `tau` (N); see the module docstring."""
    vals, times = [], []
    for mask in (win.test, win.impact):
        log_n = jnp.log(jnp.sum(mask))
        for f, sign in ((fx, 1.0), (fx, -1.0), (fz, 1.0), (fz, -1.0)):
            g = _masked(sign * f / tau, mask, -jnp.inf)
            vals.append(sign * tau * (jax.nn.logsumexp(g) - log_n))
            times.append(jnp.sum(ts * jax.nn.softmax(g)))
    return jnp.stack(vals), jnp.stack(times)


def as_dict(values, times=None) -> dict:
    d = {n: float(v) for n, v in zip(FEATURE_NAMES, np.asarray(values))}
    if times is not None:
        d.update({n: float(v) for n, v in zip(TIME_NAMES, np.asarray(times))})
    return d
