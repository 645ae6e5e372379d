"""Figures (matplotlib, Agg backend). Each function writes one PNG atomically."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def save(fig, path: str) -> None:
    """Write a figure to `path` through a temporary file and a rename."""
    tmp = os.path.join(os.path.dirname(path) or ".", "." + os.path.basename(path) + ".tmp")
    fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    os.replace(tmp, path)


def trace_figure(cols: dict, title: str, road_xz=None):
    """Fx, Fz (and the quarter car's accelerations) against time."""
    quarter = "az_axle_ms2" in cols
    n = 3 if quarter else 2
    fig, ax = plt.subplots(n, 1, figsize=(8, 2.6 * n), sharex=True)
    t = cols["t_s"]
    ax[0].plot(t, cols["Fz_N"], label="Fz (axle)")
    if "Fz_road_N" in cols:
        ax[0].plot(t, cols["Fz_road_N"], lw=0.8, alpha=0.7, label="Fz (road on tread)")
    ax[0].set_ylabel("Fz [N]")
    ax[0].legend(loc="upper right", fontsize=8)
    ax[1].plot(t, cols["Fx_N"], color="C3")
    ax[1].axhline(0, color="k", lw=0.5)
    ax[1].set_ylabel("Fx [N] (+ forward)")
    if quarter:
        ax[2].plot(t, cols["az_axle_ms2"], label="axle")
        ax[2].plot(t, cols["az_body_ms2"], label="body")
        ax[2].set_ylabel("vertical accel. [m/s²]")
        ax[2].legend(loc="upper right", fontsize=8)
    ax[-1].set_xlabel("t [s]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def write_trace_png(path: str, cols: dict, title: str) -> None:
    save(trace_figure(cols, title), path)


def write_profile_png(path: str, x, z, w, title: str) -> None:
    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(np.asarray(x), 1e3 * np.asarray(z), label="profile")
    ax.plot(np.asarray(x), 1e3 * np.asarray(w), label="effective height (two cams)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [mm]")
    ax.legend()
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    save(fig, path)
