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

**Filters** (on NumPy records after a solve; scipy is not a run-time dependency): the
second-order Butterworth section (`butter2`) and the zero-phase cascade of second-order
sections (`sosfiltfilt`, with `sosfilt` and `sosfilt_zi`), the rules of `scipy.signal`'s
functions of those names (`tests/test_rumble_strips.py` checks them against it).
"""

from __future__ import annotations

import math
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


# ----------------------------------------------------------------------------- filters


def butter2(kind: str, f_c: float, fs: float) -> np.ndarray:
    r"""Second-order Butterworth section `[b0, b1, b2, 1, a1, a2]` (`"lowpass"` or `"highpass"`), corner `f_c`
    (Hz) at sample rate `fs`: the analogue $\omega_c^2/(s^2 + \sqrt2\,\omega_c s + \omega_c^2)$ (or
    $s^2/(\dots)$) through the bilinear transform, prewarped so the corner is exact: with $K = \tan(\pi f_c/f_s)$
    and $n = 1/(1 + \sqrt2 K + K^2)$, $a = (1,\ 2(K^2 - 1)n,\ (1 - \sqrt2 K + K^2)n)$, $b = K^2 n (1, 2, 1)$
    (low-pass) or $n(1, -2, 1)$ (high-pass): `scipy.signal.butter(2, f_c, kind, fs=fs, output="sos")`."""
    if not 0.0 < f_c < fs / 2.0:
        raise ValueError(f"filter corner {f_c:g} Hz must lie within 0 .. {fs / 2:g} Hz (Nyquist)")
    K = math.tan(math.pi * f_c / fs)
    n = 1.0 / (1.0 + math.sqrt(2.0) * K + K * K)
    a = [1.0, 2.0 * (K * K - 1.0) * n, (1.0 - math.sqrt(2.0) * K + K * K) * n]
    if kind == "lowpass":
        b = [K * K * n, 2.0 * K * K * n, K * K * n]
    elif kind == "highpass":
        b = [n, -2.0 * n, n]
    else:
        raise ValueError(f"kind = {kind!r}: 'lowpass' or 'highpass'")
    return np.array(b + a)


def sosfilt(sos: np.ndarray, x: np.ndarray, zi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cascade of second-order sections (direct form II transposed) along the last axis of `x`;
    `zi` (sections, ..., 2) the initial states. Returns `(y, final states)`."""
    y = np.moveaxis(np.array(x, dtype=float), -1, 0).copy()  # time first: one row per step
    zf = np.empty_like(zi, dtype=float)
    for s, (b0, b1, b2, _, a1, a2) in enumerate(np.asarray(sos, dtype=float)):
        z0, z1 = np.array(zi[s][..., 0], dtype=float), np.array(zi[s][..., 1], dtype=float)
        for n in range(y.shape[0]):
            xn = y[n].copy()
            yn = b0 * xn + z0
            z0 = b1 * xn - a1 * yn + z1
            z1 = b2 * xn - a2 * yn
            y[n] = yn
        zf[s] = np.stack([z0, z1], axis=-1)
    return np.moveaxis(y, 0, -1), zf


def sosfilt_zi(sos: np.ndarray) -> np.ndarray:
    r"""Initial states (sections, 2) of the cascade's steady state for a unit step: per section the solution of
    $(I - A^\top) z = b_{1:} - a_{1:} b_0$ ($A$ the companion matrix of $a$), times the DC gain of the
    sections before it."""
    out = np.empty((len(sos), 2))
    scale = 1.0
    for s, (b0, b1, b2, _, a1, a2) in enumerate(np.asarray(sos, dtype=float)):
        m = np.array([[1.0 + a1, -1.0], [a2, 1.0]])
        out[s] = scale * np.linalg.solve(m, np.array([b1 - a1 * b0, b2 - a2 * b0]))
        scale *= (b0 + b1 + b2) / (1.0 + a1 + a2)
    return out


def sosfiltfilt(sos: np.ndarray, x: np.ndarray, padlen: int | None = None) -> np.ndarray:
    """Zero-phase filtering along the last axis: forward, then backward, through `sos`, after an odd
    extension of `padlen` samples at each end (default 3 (2 sections + 1)), each pass started in the steady
    state of its first sample (`sosfilt_zi`): the rule of `scipy.signal.sosfiltfilt` (checked against it)."""
    x = np.asarray(x, dtype=float)
    n = 3 * (2 * len(sos) + 1) if padlen is None else int(padlen)
    if n >= x.shape[-1]:
        raise ValueError(f"sosfiltfilt: {x.shape[-1]} samples are too few for a pad of {n}")
    if n > 0:
        left, right = x[..., :1], x[..., -1:]
        x = np.concatenate([2 * left - x[..., n:0:-1], x, 2 * right - x[..., -2:-(n + 2):-1]], axis=-1)
    zi = sosfilt_zi(sos).reshape((len(sos),) + (1,) * (x.ndim - 1) + (2,))
    y, _ = sosfilt(sos, x, zi * x[..., :1])
    y, _ = sosfilt(sos, y[..., ::-1], zi * y[..., -1:])
    y = y[..., ::-1]
    return y[..., n:-n] if n > 0 else y
