"""Figures through matplotlib's object API: no backend, no pyplot, no global state.

Each figure has a builder `*_figure(...) -> matplotlib.figure.Figure` (a notebook shows it
inline; `fig.savefig` writes it anywhere) and a thin writer `write_*_png(path, ...)` that
saves it atomically (`save`). Nothing here selects a matplotlib backend: a `Figure` made
directly renders PNG with the Agg canvas itself, whatever backend the session has.
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib.figure import Figure

from .io.results import atomic_path
from .models.flexring.equations import RIM_X, RIM_Z, block_tips, nodes

DPI = 110  # dots per inch of the PNG files


def _legend(ax, **kw) -> None:
    """`ax.legend(**kw)` where `ax` has labelled artists (matplotlib warns about an empty legend)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kw)


def save(fig: Figure, path: str) -> None:
    """Write `fig` as PNG to `path`: a unique temporary `.png` in the same folder, then a rename."""
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=DPI, format="png")


def trace_figure(cols: dict, title: str, road_xz=None) -> Figure:
    """Fx, Fz (N) (and the quarter car's accelerations, m/s²) against time (s); `cols` as trace.csv."""
    quarter = "az_axle_ms2" in cols
    n = 3 if quarter else 2
    fig = Figure(figsize=(8, 2.6 * n))
    ax = fig.subplots(n, 1, sharex=True)
    t = cols["t_s"]
    ax[0].plot(t, cols["Fz_N"], label="Fz (axle)")
    if "Fz_road_N" in cols:
        ax[0].plot(t, cols["Fz_road_N"], lw=0.8, alpha=0.7, label="Fz (road on tread)")
    ax[0].set_ylabel("Fz [N]")
    _legend(ax[0], loc="upper right", fontsize=8)
    ax[1].plot(t, cols["Fx_N"], color="C3")
    ax[1].axhline(0, color="k", lw=0.5)
    ax[1].set_ylabel("Fx [N] (+ forward)")
    if quarter:
        ax[2].plot(t, cols["az_axle_ms2"], label="axle")
        ax[2].plot(t, cols["az_body_ms2"], label="body")
        ax[2].set_ylabel("vertical accel. [m/s²]")
        _legend(ax[2], loc="upper right", fontsize=8)
    ax[-1].set_xlabel("t [s]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def profile_figure(x, z, w, title: str) -> Figure:
    """A road profile `z` (m) and its effective height `w` (m) against `x` (m), drawn in mm."""
    fig = Figure(figsize=(8, 3))
    ax = fig.subplots()
    ax.plot(np.asarray(x), 1e3 * np.asarray(z), label="profile")
    ax.plot(np.asarray(x), 1e3 * np.asarray(w), label="effective height (two cams)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [mm]")
    _legend(ax)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig


def sensitivity_figure(names, features, perturb, linear, title: str) -> Figure:
    """Tornado chart of the two sensitivity measures, most influential parameter on top.

    `names` (n,) in rank order; `features` (k,) labels; `perturb` (n, k) and `linear`
    (n, k): the +50 % study's change and the Jacobian's linear prediction of the same
    change, ln(1.5) d f / d ln(param), both divided by the feature's scale s_j, in %.
    """
    names = list(names)
    perturb, linear = np.asarray(perturb, float), np.asarray(linear, float)
    n, k = perturb.shape
    fig = Figure(figsize=(11, 0.55 * n + 1.8))
    axes = fig.subplots(1, 2, sharey=True, sharex=True)
    y = np.arange(n)[::-1]  # rank 1 at the top
    h = 0.8 / k
    for ax, data, label in ((axes[0], perturb, "+50 % study: Δf / s_j [%]"),
                            (axes[1], linear, "Jacobian: ln(1.5)·∂f/∂ln p / s_j [%]")):
        for j in range(k):
            ax.barh(y + (k / 2 - j - 0.5) * h, data[:, j], height=h, color=f"C{j}", label=features[j])
        ax.axvline(0, color="k", lw=0.6)
        ax.set_xlabel(label)
        ax.grid(axis="x", lw=0.3)
    axes[0].set_yticks(y)
    axes[0].set_yticklabels(names)
    axes[0].set_ylabel("parameter (rank 1 on top)")
    _legend(axes[1], loc="lower right", fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def model_comparison_figure(t, traces: dict, title: str, window=None) -> Figure:
    """Fx and Fz against time for several models; `traces` = {label: (Fx, Fz)} (N).

    `window` = (t0, t1) s limits the time axis (e.g. the impact window).
    """
    fig = Figure(figsize=(8, 5.6))
    ax = fig.subplots(2, 1, sharex=True)
    t = np.asarray(t)
    styles = ("-", "--", ":", "-.")
    for i, (label, (fx, fz)) in enumerate(traces.items()):
        ax[0].plot(t, np.asarray(fz), styles[i % 4], color=f"C{i}", label=label)
        ax[1].plot(t, np.asarray(fx), styles[i % 4], color=f"C{i}", label=label)
    ax[0].set_ylabel("Fz [N]")
    ax[1].set_ylabel("Fx [N] (+ forward)")
    ax[1].axhline(0, color="k", lw=0.5)
    ax[1].set_xlabel("t [s]")
    _legend(ax[0], loc="upper right", fontsize=8)
    if window is not None:
        ax[1].set_xlim(*window)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def fit_figure(tests: list, history: list, refine_history: list, uncertainty: dict | None = None,
               initial: dict | None = None) -> Figure:
    """Measured vs fitted Fx, Fz for every test, the loss history (search, then any refinement on
    the same axis) and, with `uncertainty` (summary.json's: {name: value, std_log, ci95, ...}), the
    fitted parameters' 95 % intervals over their values; `initial` {name: value} marks the start."""
    n = len(tests)
    fig = Figure(figsize=(10, 2.8 * (n + 1)))
    ax = fig.subplots(n + 1, 2, squeeze=False)
    for i, t in enumerate(tests):
        tr = t["trace"]
        for j, ch in enumerate(("Fx", "Fz")):
            a = ax[i, j]
            a.plot(tr["t_s"], tr[f"{ch}_meas"], lw=0.8, color="0.5", label="measured")
            a.plot(tr["t_s"], tr[f"{ch}_fit"], lw=1.2, color="C3" if ch == "Fx" else "C0", label="fitted")
            a.set_ylabel(f"{ch} [N]")
            a.set_title(f"{os.path.basename(t['file'])}: NRMSE {100 * t['nrmse_' + ch]:.2f} %", fontsize=9)
            _legend(a, fontsize=7, loc="upper right")
        ax[i, 0].set_xlabel("t [s]")
        ax[i, 1].set_xlabel("t [s]")
    h = np.asarray(history, dtype=float).reshape(-1, 5)
    r = np.asarray(refine_history, dtype=float).reshape(-1, 2)
    a = ax[n, 0]
    if h.size:
        a.semilogy(h[:, 0], h[:, 1], label="best")
        a.semilogy(h[:, 0], np.minimum(h[:, 2], 1e3), label="mean (finite members)", alpha=0.6)
    if r.size:  # after the last generation, on the same axis
        g0 = h[-1, 0] + 1 if h.size else 0
        a.semilogy(g0 + r[:, 0], r[:, 1], marker="." if len(r) < 10 else None, color="C2",
                   label="refinement (smooth loss, best start)")
    a.set_xlabel("generation, then refinement step" if r.size else "generation")
    a.set_ylabel("loss")
    _legend(a, fontsize=7)
    _intervals(ax[n, 1], uncertainty, initial)
    fig.tight_layout()
    return fig


def _intervals(a, uncertainty: dict | None, initial: dict | None) -> None:
    """The 95 % interval of every fitted parameter over its fitted value (log axis; a linear
    coordinate over its value + 1), the start as a dot; undetermined ones hatched across."""
    if not uncertainty:
        a.text(0.5, 0.5, "no uncertainty", ha="center", va="center", transform=a.transAxes, color="0.5")
        a.set_axis_off()
        return
    names = list(uncertainty)
    y = np.arange(len(names))[::-1]
    span = [1.0]
    for e in uncertainty.values():
        if e.get("ci95") and e["value"] and not e.get("linear"):
            span += [e["ci95"][1] / e["value"], e["value"] / e["ci95"][0]]
    top = min(max(2.0 * max(span), 1.2), 1e3)
    for yi, n in zip(y, names):
        e = uncertainty[n]
        colour = "C2" if e["identifiable"] else "C1"
        if not e["determined"]:
            a.barh(yi, top - 1 / top, left=1 / top, height=0.5, color="none", edgecolor="0.5", hatch="//")
        elif e.get("linear"):
            lo, hi = e["ci95"]
            a.plot([1.0 + lo - e["value"], 1.0 + hi - e["value"]], [yi, yi], color=colour, lw=4, solid_capstyle="butt")
        else:
            lo, hi = e["ci95"]
            a.plot([lo / e["value"], hi / e["value"]], [yi, yi], color=colour, lw=4, solid_capstyle="butt")
        if initial and n in initial and e["value"] and not e.get("linear"):
            a.plot(np.clip(initial[n] / e["value"], 1 / top, top), yi, "o", color="0.3", ms=3)
        if e["at_bound"]:
            a.text(top, yi, f"at the {e['bound']} bound ", ha="right", va="center", fontsize=7, color="C3")
    a.axvline(1.0, color="k", lw=0.5)
    a.set_xscale("log")
    a.set_xlim(1 / top, top)
    steps = (1e-3, 1e-2, 0.1, 1.0, 10.0, 100.0, 1e3) if top > 20 else (0.1, 0.2, 0.5, 0.8, 1.0, 1.25, 2.0, 5.0, 10.0)
    ticks = [x for x in steps if 1 / top <= x <= top]
    a.set_xticks(ticks, [f"{x:g}" for x in ticks])
    a.set_xticks([], minor=True)
    a.set_yticks(y)
    a.set_yticklabels(names, fontsize=7)
    a.set_xlabel("95 % interval / fitted value (dot: start; hatched: not determined)", fontsize=8)
    a.set_title("uncertainty: green identifiable, orange not", fontsize=9)


def rumble_figure(depths_mm, speeds_kmh, peak, rms, bands=(), title: str = "") -> Figure:
    """Peak and rms acceleration (m/s²) against speed (km/h): one column of panels per depth (mm).

    `depths_mm`, `speeds_kmh`, `peak`, `rms`: one entry per case. `bands`: a sequence of
    `(label, peak_low, peak_high, rms_low, rms_high)` (per case), drawn shaded, the first one lightest.
    """
    depths_mm, speeds_kmh = np.asarray(depths_mm, float), np.asarray(speeds_kmh, float)
    ds = sorted(set(depths_mm))
    fig = Figure(figsize=(2.6 * len(ds) + 1.0, 6.2))
    ax = fig.subplots(2, len(ds), sharex=True, sharey="row", squeeze=False)
    alphas = np.linspace(0.15, 0.35, max(len(bands), 1))
    for j, d in enumerate(ds):
        k = np.flatnonzero(depths_mm == d)
        k = k[np.argsort(speeds_kmh[k])]
        for r, (val, label) in enumerate(((peak, "peak |a_z| [m/s²]"), (rms, "rms a_z [m/s²]"))):
            a = ax[r, j]
            for b, band in enumerate(bands):
                lo, hi = np.asarray(band[1 + 2 * r], float), np.asarray(band[2 + 2 * r], float)
                a.fill_between(speeds_kmh[k], lo[k], hi[k], color="C0", alpha=alphas[b], lw=0,
                               label=band[0] if (j == 0 and r == 0) else None)
            a.plot(speeds_kmh[k], np.asarray(val, float)[k], "o-", color="C3", ms=3.5,
                   label="prediction (nominal)" if (j == 0 and r == 0) else None)
            a.grid(lw=0.3)
            if j == 0:
                a.set_ylabel(label)
        ax[0, j].set_title(f"{d:g} mm grooves", fontsize=9)
        ax[1, j].set_xlabel("speed [km/h]")
    _legend(ax[0, 0], fontsize=7, loc="upper left")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def rumble_traces_figure(t, traces: dict, title: str = "") -> Figure:
    """Acceleration traces; `traces` = {label: (a_z array, (t_start, t_end) window)}: one panel each."""
    n = len(traces)
    fig = Figure(figsize=(9, 2.1 * n + 0.6))
    ax = fig.subplots(n, 1, squeeze=False)
    t = np.asarray(t)
    for a, (label, (az, win)) in zip(ax[:, 0], traces.items()):
        a.plot(t, np.asarray(az), lw=0.6)
        a.axvspan(win[0], win[1], color="0.85", zorder=0)
        a.set_xlim(0.0, win[1] + 0.05)
        a.set_ylabel("a_z [m/s²]")
        a.set_title(label, fontsize=9)
    ax[-1, 0].set_xlabel("t [s] (grey: evaluation window)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def belt_figure(p, profile, q_static, q_impact, t_impact: float, title: str) -> Figure:
    """The flexible ring's belt and block tips at the impact against the static shape.

    Left: the whole wheel; right: the contact region at true scale. Coordinates relative to
    the rim centre at each instant (m); the road shown relative to it too.
    """
    fig = Figure(figsize=(11, 4.6))
    axes = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.6]})
    x_road = np.asarray(profile.x)
    z_road = np.asarray(profile.z)
    for ax, zoom in zip(axes, (False, True)):
        for q, label, style in ((q_static, "static (flat road)", "--"), (q_impact, f"impact t = {t_impact:.4f} s", "-")):
            q = np.asarray(q)
            c = np.array([q[RIM_X], q[RIM_Z]])
            X = np.asarray(nodes(p, q)) - c
            tips = np.asarray(block_tips(p, np.asarray(nodes(p, q)))).reshape(-1, 2) - c
            ring = np.vstack([X, X[:1]])
            ax.plot(ring[:, 0], ring[:, 1], style, lw=1.2, label=f"belt, {label}")
            ax.plot(tips[:, 0], tips[:, 1], ".", ms=1.5)
            if q is q_impact or zoom is False:
                sel = np.abs(x_road - c[0]) < 0.5
                ax.plot(x_road[sel] - c[0], z_road[sel] - c[1], "k-", lw=1.6,
                        label="road (impact)" if q is q_impact else None)
        ax.set_xlabel("x - x_rim [m]")
        ax.set_ylabel("z - z_rim [m]")
        if zoom:
            qi = np.asarray(q_impact)
            level = float(np.interp(qi[RIM_X], x_road, z_road)) - qi[RIM_Z]  # flat road under the rim
            ax.set_xlim(-0.13, 0.13)
            ax.set_ylim(level - 0.004, level + 0.03)
            _legend(ax, fontsize=8, loc="upper center", ncol=3)
            ax.set_title("contact region, vertical scale x4; dots: tread block tips", fontsize=9)
        else:
            ax.set_aspect("equal")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def overlay_grid_figure(rows: list, title: str = "") -> Figure:
    """A grid of overlaid traces: one row of panels per entry of `rows`, one panel per channel.

    Each row is a dict: `title` (or `titles`, one per channel), `t` (s), `channels` =
    [(ylabel, {label: values}), ...] (the first label is the reference, drawn in black),
    optional `window` = (t0, t1) s.
    """
    n = len(rows)
    m = max(len(r["channels"]) for r in rows)
    fig = Figure(figsize=(4.2 * m, 2.5 * n + 0.6))
    ax = fig.subplots(n, m, squeeze=False)
    styles = ("-", "--", "-.", ":")
    for i, r in enumerate(rows):
        t = np.asarray(r["t"])
        for j, (ylabel, series) in enumerate(r["channels"]):
            a = ax[i, j]
            for k, (label, y) in enumerate(series.items()):
                if k == 0:
                    a.plot(t, np.asarray(y), "-", color="k", lw=1.6, alpha=0.75, label=label)
                else:
                    a.plot(t, np.asarray(y), styles[(k - 1) % 4], color=f"C{k - 1}", lw=1.1, label=label)
            a.set_ylabel(ylabel, fontsize=8)
            a.tick_params(labelsize=7)
            if r.get("window") is not None:
                a.set_xlim(*r["window"])
            a.set_title(r["titles"][j] if "titles" in r else r["title"], fontsize=7)
            if i == 0 and j == 0:
                _legend(a, fontsize=7, loc="best")
        for j in range(len(r["channels"]), m):
            ax[i, j].set_visible(False)
    for j in range(m):
        ax[n - 1, j].set_xlabel("t [s]", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


# ----------------------------------------------------------------------------- writers

def write_trace_png(path: str, cols: dict, title: str) -> None:
    save(trace_figure(cols, title), path)


def write_profile_png(path: str, x, z, w, title: str) -> None:
    save(profile_figure(x, z, w, title), path)


def write_sensitivity_png(path: str, names, features, perturb, linear, title: str) -> None:
    save(sensitivity_figure(names, features, perturb, linear, title), path)


def write_model_comparison_png(path: str, t, traces: dict, title: str, window=None) -> None:
    save(model_comparison_figure(t, traces, title, window), path)


def write_fit_png(path: str, tests: list, history: list, refine_history: list, uncertainty: dict | None = None,
                  initial: dict | None = None) -> None:
    save(fit_figure(tests, history, refine_history, uncertainty, initial), path)


def write_rumble_png(path: str, depths_mm, speeds_kmh, peak, rms, bands=(), title: str = "") -> None:
    save(rumble_figure(depths_mm, speeds_kmh, peak, rms, bands, title), path)


def write_rumble_traces_png(path: str, t, traces: dict, title: str = "") -> None:
    save(rumble_traces_figure(t, traces, title), path)


def write_belt_png(path: str, p, profile, q_static, q_impact, t_impact: float, title: str) -> None:
    save(belt_figure(p, profile, q_static, q_impact, t_impact, title), path)


def write_overlay_grid_png(path: str, rows: list, title: str = "") -> None:
    save(overlay_grid_figure(rows, title), path)
