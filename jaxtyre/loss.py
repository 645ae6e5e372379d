r"""The identification loss: simulated against measured forces of one test.

Every term is normalised so that $F_x$ and $F_z$ weigh alike: a force difference is
divided by the measured channel's range $s_x = \operatorname{ptp} F_x^{meas}$,
$s_z = \operatorname{ptp} F_z^{meas}$ over the test window (at least 1 N).

- **peaks** (the seed paper's idea, Eq. 8): the 8 peak values of
  [`jaxtyre.features`][] (max and min of $F_x$, $F_z$ over the test window and the
  impact window) and the times of those peaks,
  $$L_{peaks} = \frac{1}{8}\sum_k \Big(\frac{f_k^{sim} - f_k^{meas}}{s_{c(k)}}\Big)^2
      + \frac{w_t}{8}\sum_k \Big(\frac{t_k^{sim} - t_k^{meas}}{T_{imp}}\Big)^2,$$
  $T_{imp}$ the length of the impact window, $w_t$ = `TIME_WEIGHT`;
- **trace**: the mean squared normalised difference over all samples,
  $$L_{trace} = \frac{1}{2N}\sum_i \Big(\frac{F_{x,i}^{sim} - F_{x,i}^{meas}}{s_x}\Big)^2 +
      \Big(\frac{F_{z,i}^{sim} - F_{z,i}^{meas}}{s_z}\Big)^2;$$
- **both** (default): $L_{peaks} + L_{trace}$.

The *exact* loss uses exact peaks (reported, and used by the population search); the
*smooth* loss replaces them by the log-sum-exp soft max/min and soft-argmax times at
temperature $\tau$ (N), on both the simulated and the measured trace, so the two carry
the same bias and the smooth loss tends to the exact one as $\tau \to 0$.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from .features import Windows, exact_features, smooth_features

LOSS_KINDS = ("peaks", "trace", "both")
TIME_WEIGHT = 1.0
DEFAULT_TAU_REL = 0.005  # smooth-peak temperature as a fraction of the channel range


class Target(NamedTuple):
    """A measured test prepared for the loss (arrays over its samples)."""

    t: jnp.ndarray
    fx: jnp.ndarray
    fz: jnp.ndarray
    windows: Windows
    s_x: float
    s_z: float
    t_imp: float


def make_target(t, fx, fz, win: Windows) -> Target:
    t, fx, fz = (np.asarray(a, float) for a in (t, fx, fz))
    mask = np.asarray(win.test)
    s_x = max(float(np.ptp(fx[mask])), 1.0)
    s_z = max(float(np.ptp(fz[mask])), 1.0)
    imp = np.asarray(win.impact)
    t_imp = float(t[imp].max() - t[imp].min()) if imp.sum() > 1 else float(t[-1] - t[0])
    return Target(jnp.asarray(t), jnp.asarray(fx), jnp.asarray(fz), win, s_x, s_z, max(t_imp, 1e-3))


def _scales(tg: Target):
    s = jnp.array([tg.s_x, tg.s_x, tg.s_z, tg.s_z])
    return jnp.concatenate([s, s])


def _features_both(tg: Target, fx, fz, smooth_tau: float | None):
    """`(v_s, t_s, v_m, t_m)`: the simulated and the measured peak features and their times."""
    if smooth_tau is None:
        return (*exact_features(tg.t, fx, fz, tg.windows), *exact_features(tg.t, tg.fx, tg.fz, tg.windows))
    # one temperature per channel: tau is relative to the channel's range
    return (*_smooth_by_channel(tg, fx, fz, smooth_tau), *_smooth_by_channel(tg, tg.fx, tg.fz, smooth_tau))


def peak_term(tg: Target, fx, fz, smooth_tau: float | None = None):
    v_s, t_s, v_m, t_m = _features_both(tg, fx, fz, smooth_tau)
    dv = (v_s - v_m) / _scales(tg)
    dt = (t_s - t_m) / tg.t_imp
    return jnp.mean(dv**2) + TIME_WEIGHT * jnp.mean(dt**2)


def _smooth_by_channel(tg: Target, fx, fz, tau_rel):
    vx, tx = smooth_features(tg.t, fx, fz, tg.windows, tau_rel * tg.s_x)
    vz, tz = smooth_features(tg.t, fx, fz, tg.windows, tau_rel * tg.s_z)
    is_x = jnp.array([True, True, False, False] * 2)
    return jnp.where(is_x, vx, vz), jnp.where(is_x, tx, tz)


def trace_term(tg: Target, fx, fz):
    m = tg.windows.test
    ex = jnp.where(m, (fx - tg.fx) / tg.s_x, 0.0)
    ez = jnp.where(m, (fz - tg.fz) / tg.s_z, 0.0)
    return 0.5 * (jnp.sum(ex**2) + jnp.sum(ez**2)) / jnp.sum(m)


def loss(tg: Target, fx, fz, kind: str = "both", smooth_tau: float | None = None):
    """Loss of simulated `fx, fz` (sampled at `tg.t`) against the target; see module doc."""
    if kind == "peaks":
        return peak_term(tg, fx, fz, smooth_tau)
    if kind == "trace":
        return trace_term(tg, fx, fz)
    if kind == "both":
        return peak_term(tg, fx, fz, smooth_tau) + trace_term(tg, fx, fz)
    raise ValueError(f"--loss {kind!r} is unknown: choose one of {', '.join(LOSS_KINDS)}")


def residuals(tg: Target, fx, fz, kind: str = "both", smooth_tau: float | None = None):
    r"""The loss as a residual vector: `sum(residuals(...)**2) == loss(...)` (a least-squares
    solver's input, `identify.make_residuals`).

    *peaks*: the 8 normalised peak differences and the 8 time differences, each over
    $\sqrt 8$ (the times also times $\sqrt{w_t}$); *trace*: every sample's normalised Fx and Fz
    difference in the test window times $\sqrt{1/(2N)}$ (samples outside it are left out);
    *both*: the peaks' then the trace's.
    """
    if kind not in LOSS_KINDS:
        raise ValueError(f"--loss {kind!r} is unknown: choose one of {', '.join(LOSS_KINDS)}")
    parts = []
    if kind in ("peaks", "both"):
        v_s, t_s, v_m, t_m = _features_both(tg, fx, fz, smooth_tau)
        n = v_s.shape[0]
        parts += [(v_s - v_m) / _scales(tg) / np.sqrt(n), np.sqrt(TIME_WEIGHT / n) * (t_s - t_m) / tg.t_imp]
    if kind in ("trace", "both"):
        idx = np.flatnonzero(np.asarray(tg.windows.test))
        w = np.sqrt(0.5 / idx.size)
        parts += [w * (fx[idx] - tg.fx[idx]) / tg.s_x, w * (fz[idx] - tg.fz[idx]) / tg.s_z]
    return jnp.concatenate(parts)


def force_residuals(tg: Target, fx, fz):
    """`(rx, rz)`: the simulated minus measured Fx and Fz (N) at the samples of the test window
    (the data the uncertainty's noise is estimated from: `jaxtyre.uncertainty`)."""
    idx = np.flatnonzero(np.asarray(tg.windows.test))
    return fx[idx] - tg.fx[idx], fz[idx] - tg.fz[idx]


def nrmse(sim, meas) -> float:
    """Root-mean-square error over the measured range (fraction)."""
    sim, meas = np.asarray(sim), np.asarray(meas)
    return float(np.sqrt(np.mean((sim - meas) ** 2)) / max(np.ptp(meas), 1e-12))
