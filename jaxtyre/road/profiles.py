r"""Road profiles on a uniform grid, and the obstacles of the reference scenarios.

A `Profile` is the road height $z(x)$ (m, $z$ up) sampled on a uniform grid
$x_i = x_0 + i\,\Delta x$, $i = 0 \dots n-1$, read by linear interpolation between
samples and held at the end values beyond the ends. Every builder puts a flat
lead-in and lead-out of length `margin` (m) around the obstacle and records the
obstacle's reference position `x_ref` (m, its centre; for a step, the step
itself); the rig places the wheel relative to `x_ref`. The builders lay the grid
symmetrically about `x_ref` ($x_i = x_\mathrm{ref} + k\,\Delta x$, $k = -K \dots K$),
so a symmetric obstacle gives an exactly symmetric sample set.

| builder | shape |
|---|---|
| `cleat` | rectangular block, optional chamfer at each top edge |
| `step` | $z = 0$ before `x_ref`, $z = h$ from `x_ref` on |
| `bump` | one full $1 - \cos$ period |
| `rumble` | `count` milled grooves (circular segments) `period` apart |
| `sampled`, `from_csv` | arbitrary samples, linearly resampled |

The sample spacing defaults to `DEFAULT_DX` = 0.5 mm: a sharp edge becomes a
ramp one sample long, and the enveloping filter (`envelope.py`) is exact on the
samples.
"""

from __future__ import annotations

import inspect
import math
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..io._lines import csv_columns
from .grid import check_count, check_real, interp_uniform, is_concrete

#: Default sample spacing (m).
DEFAULT_DX = 0.5e-3

#: Largest grid a builder makes (samples): a guard against a mistyped `dx`.
MAX_SAMPLES = 20_000_000

#: Relative tolerance for "is this grid point on the edge": $10^{-9}\,\Delta x$.
_EDGE_TOL = 1e-9


class Profile(eqx.Module):
    r"""Road height on a uniform grid.

    | field | unit | meaning |
    |---|---|---|
    | `x0` | m | position of the first sample |
    | `dx` | m | sample spacing (static) |
    | `z` | m | heights $z_i = z(x_0 + i\,\Delta x)$, $z$ up, shape `(n,)`, `n >= 2` |
    | `x_ref` | m | the obstacle's reference position (its centre) |

    `x0`, `dx` and `x_ref` are static Python floats (grid metadata); `z` is the
    only array leaf, so a profile may be differentiated with respect to its heights.
    """

    x0: float = eqx.field(static=True)
    dx: float = eqx.field(static=True)
    z: Float[Array, "n"]
    x_ref: float = eqx.field(static=True, default=0.0)

    def __init__(self, x0: float, dx: float, z, x_ref: float = 0.0):
        self.x0 = check_real("Profile", "x0", x0)
        self.dx = check_real("Profile", "dx", dx, "> 0")
        self.x_ref = check_real("Profile", "x_ref", x_ref)
        z = jnp.asarray(z, dtype=float)
        if z.ndim != 1 or z.shape[0] < 2:
            raise ValueError(f"Profile: z must be 1-D with at least 2 samples, got shape {z.shape}")
        if is_concrete(z) and not bool(np.all(np.isfinite(np.asarray(z)))):
            i = int(np.flatnonzero(~np.isfinite(np.asarray(z)))[0])
            raise ValueError(f"Profile: z must be finite, got z[{i}] = {float(z[i])!r}")
        self.z = z

    @property
    def n(self) -> int:
        """Number of samples."""
        return self.z.shape[-1]

    @property
    def x(self) -> Float[Array, "n"]:
        r"""Sample positions $x_i = x_0 + i\,\Delta x$ (m)."""
        return jnp.asarray(self.x0 + self.dx * np.arange(self.n, dtype=np.float64))  # static grid

    @property
    def x_end(self) -> float:
        """Position of the last sample (m)."""
        return self.x0 + (self.n - 1) * self.dx

    def __call__(self, x) -> Float[Array, "..."]:
        """Height $z(x)$ (m) by linear interpolation; end values held outside."""
        return interp_uniform(self.z, self.x0, self.dx, x)


# --------------------------------------------------------------------------
# Grid helpers
# --------------------------------------------------------------------------


def _check_dx(where: str, dx) -> float:
    return check_real(where, "dx", dx, "> 0")


def _samples_text(n: float) -> str:
    """A sample count for a message: exact when it is an ordinary number, else rounded."""
    if not math.isfinite(n):
        return "more than 1e308"
    return f"{int(n)}" if n < 1e15 else f"about {n:.3g}"


def _too_long(where: str, cause: str, n: float, dx: float) -> ValueError:
    return ValueError(
        f"{where}: {cause} gives {_samples_text(n)} road samples at dx = {dx!r} m (at most {MAX_SAMPLES})"
    )


def _symmetric_grid(where: str, x_ref: float, half: float, dx: float,
                    cause: str | None = None) -> tuple[float, np.ndarray]:
    r"""Offsets $s_k = k\,\Delta x$, $k = -K \dots K$, $K = \lceil half/\Delta x \rceil$; returns $(x_0, s)$.

    `cause` names the inputs that set `half` (`"length = 0.019 m"`) in the error for a grid
    of more than `MAX_SAMPLES` samples (default: dx).
    """
    k = half / dx - _EDGE_TOL  # Python floats: inf on overflow, never an exception
    if not (math.isfinite(k) and 2.0 * k + 1.0 <= MAX_SAMPLES + 2):
        raise _too_long(where, cause or f"half width {half!r} m", 2.0 * k + 1.0, dx)
    K = int(math.ceil(k))
    n = 2 * K + 1
    if n > MAX_SAMPLES:
        raise _too_long(where, cause or f"half width {half!r} m", n, dx)
    s = dx * np.arange(-K, K + 1, dtype=np.float64)
    return x_ref - K * dx, s


def _largest(*terms: tuple[float, str]) -> str:
    """The text of the largest of `(size, text)` terms: what makes a grid long."""
    return max(terms, key=lambda t: t[0])[1]


def _resolvable(where: str, name: str, value: float, dx: float) -> None:
    """A feature must span at least two samples, or the grid cannot show it."""
    if value < 2.0 * dx * (1.0 - _EDGE_TOL):
        raise ValueError(
            f"{where}: {name} = {value!r} m must be >= 2 dx = {2 * dx!r} m (the grid cannot resolve it)"
        )


def _common(where: str, x_ref, dx, margin) -> tuple[float, float, float]:
    return (
        check_real(where, "x_ref", x_ref),
        _check_dx(where, dx),
        check_real(where, "margin", margin, ">= 0"),
    )


# --------------------------------------------------------------------------
# Builders
# --------------------------------------------------------------------------


def cleat(
    height: float = 0.0095,
    length: float = 0.019,
    bevel: float = 0.0,
    x_ref: float = 0.0,
    dx: float = DEFAULT_DX,
    margin: float = 1.0,
    bevel_height: float | None = None,
) -> Profile:
    r"""Rectangular cleat of `height` (m) and `length` (m) centred at `x_ref` (m).

    With $u = |x - x_\mathrm{ref}|$, $L$ = `length`, $h$ = `height`, $e$ = `bevel`
    (horizontal length of the chamfer at each top edge, m) and $e_z$ = `bevel_height`
    (its vertical drop, m; default $e$, a 45 degree chamfer):

    $$
    z(u) = \begin{cases}
    h & u \le L/2 - e \\
    h - e_z \, (u - L/2 + e)/e & L/2 - e < u \le L/2 \\
    0 & u > L/2
    \end{cases}
    $$

    `bevel = 0` gives sharp edges. Rules: $h > 0$, $L \ge 2\Delta x$,
    $0 \le e < L/2$, $0 < e_z \le h$ when $e > 0$; flat `margin` (m) each side.
    """
    where = "cleat"
    h = check_real(where, "height", height, "> 0")
    L = check_real(where, "length", length, "> 0")
    e = check_real(where, "bevel", bevel, ">= 0")
    x_ref, dx, margin = _common(where, x_ref, dx, margin)
    _resolvable(where, "length", L, dx)
    if not e < L / 2:
        raise ValueError(f"{where}: bevel = {e!r} m must be < length/2 = {L / 2!r} m")
    if e > 0.0:
        ez = e if bevel_height is None else check_real(where, "bevel_height", bevel_height, "> 0")
        if ez > h:
            raise ValueError(
                f"{where}: bevel_height = {ez!r} m must be <= height = {h!r} m"
                + (" (the default is bevel, a 45 degree chamfer)" if bevel_height is None else "")
            )
    else:
        ez = 0.0
    x0, s = _symmetric_grid(where, x_ref, L / 2 + margin, dx,
                            _largest((L / 2, f"length = {L!r} m"), (margin, f"margin = {margin!r} m")))
    u = np.abs(s)
    tol = _EDGE_TOL * dx
    z = np.where(u <= L / 2 + tol, h, 0.0)
    if e > 0.0:
        on_bevel = (u > L / 2 - e + tol) & (u <= L / 2 + tol)
        z = np.where(on_bevel, h - ez * np.clip((u - (L / 2 - e)) / e, 0.0, 1.0), z)
    return Profile(x0, dx, z, x_ref)


def step(
    height: float,
    x_ref: float = 0.0,
    dx: float = DEFAULT_DX,
    margin: float = 1.0,
) -> Profile:
    r"""Step up of `height` (m) at `x_ref` (m): $z = 0$ for $x < x_\mathrm{ref}$, $z = h$ for $x \ge x_\mathrm{ref}$.

    The lead-out is flat at $h$; `margin` (m) of road each side. Rule: $h > 0$.
    """
    where = "step"
    h = check_real(where, "height", height, "> 0")
    x_ref, dx, margin = _common(where, x_ref, dx, margin)
    _resolvable(where, "margin", margin, dx)
    x0, s = _symmetric_grid(where, x_ref, margin, dx, f"margin = {margin!r} m")
    z = np.where(s >= -_EDGE_TOL * dx, h, 0.0)
    return Profile(x0, dx, z, x_ref)


def flat(x_ref: float = 0.0, dx: float = DEFAULT_DX, margin: float = 1.0) -> Profile:
    r"""A flat road, $z = 0$, `margin` (m) each side of `x_ref`: for drive, brake and
    slip-ratio tests (`--torque`, `--slip-ratio`), where the rig, not the road, excites the tyre."""
    where = "flat"
    x_ref, dx, margin = _common(where, x_ref, dx, margin)
    _resolvable(where, "margin", margin, dx)
    x0, s = _symmetric_grid(where, x_ref, margin, dx, f"margin = {margin!r} m")
    return Profile(x0, dx, np.zeros_like(s), x_ref)


def bump(
    height: float = 0.102,
    length: float = 0.305,
    x_ref: float = 0.0,
    dx: float = DEFAULT_DX,
    margin: float = 1.0,
) -> Profile:
    r"""One full $1 - \cos$ period of `height` (m) and `length` (m) centred at `x_ref` (m).

    $$ z(x) = \frac{h}{2}\left(1 - \cos\frac{2\pi (x - x_s)}{L}\right), \quad x_s \le x \le x_s + L, $$

    with $x_s = x_\mathrm{ref} - L/2$; zero outside. Rules: $h > 0$, $L \ge 2\Delta x$.
    """
    where = "bump"
    h = check_real(where, "height", height, "> 0")
    L = check_real(where, "length", length, "> 0")
    x_ref, dx, margin = _common(where, x_ref, dx, margin)
    _resolvable(where, "length", L, dx)
    x0, s = _symmetric_grid(where, x_ref, L / 2 + margin, dx,
                            _largest((L / 2, f"length = {L!r} m"), (margin, f"margin = {margin!r} m")))
    u = np.abs(s)  # cos is even about the centre: this keeps the samples exactly symmetric
    z = np.where(u <= L / 2, 0.5 * h * (1.0 + np.cos(2.0 * np.pi * u / L)), 0.0)
    return Profile(x0, dx, z, x_ref)


def groove_radius(depth: float, width: float) -> float:
    r"""Radius of the milling drum that cuts a groove of `depth` and `width` (m).

    The circle through the groove edges $(\pm w/2, 0)$ and its bottom $(0, -d)$:
    $R = (w^2/4 + d^2)/(2 d)$.
    """
    return (width**2 / 4.0 + depth**2) / (2.0 * depth)  # inf (no exception) for a depth of ~1e-308 or less


def groove_height(u, depth: float, width: float):
    r"""Height (m, $\le 0$) of one milled groove at distance `u` (m) from its centre.

    $$ z(u) = (R - d) - \sqrt{R^2 - u^2}, \quad |u| \le w/2, $$

    zero beyond; $z(0) = -d$ and $z(\pm w/2) = 0$ since $R^2 - w^2/4 = (R - d)^2$.
    It is evaluated as the equal
    $z(u) = -(w^2/4 - u^2) / (\sqrt{(R - u)(R + u)} + R - d)$ (as $2Rd - d^2 = w^2/4$), which
    has no cancellation for a shallow groove (a large $R$) and no overflow: a depth so small
    that $R$ overflows to infinity gives the flat road it tends to, without a warning.
    NumPy in, NumPy out (a builder helper).
    """
    R = groove_radius(depth, width)
    u = np.abs(np.asarray(u, dtype=np.float64))
    inside = u <= width / 2
    uc = np.where(inside, u, 0.0)
    root = np.sqrt(np.maximum(R - uc, 0.0)) * np.sqrt(R + uc)  # sqrt(R^2 - u^2); R >= w/2 >= u
    den = root + (R - depth)  # 0 only on the edge of a half-circle groove (d = w/2, u = w/2), where z = 0
    z = -(width * width / 4.0 - uc * uc) / np.where(den > 0.0, den, 1.0)
    return np.where(inside & (den > 0.0), np.minimum(z, 0.0), 0.0)


def rumble(
    depth: float = 0.010,
    width: float = 0.160,
    period: float = 0.305,
    count: int = 10,
    x_ref: float = 0.0,
    dx: float = DEFAULT_DX,
    margin: float = 1.0,
) -> Profile:
    r"""Milled shoulder rumble strip: `count` grooves, centres `period` (m) apart, centred at `x_ref`.

    Groove $j$ ($j = 0 \dots N-1$) is centred at $c_j = x_\mathrm{ref} + (j - (N-1)/2)\,p$
    and is the circular segment of a drum of radius $R = (w^2/4 + d^2)/(2d)$
    (`groove_height`). Rules: $d > 0$, $w \ge 2\Delta x$, $d \le w/2$ (a segment no
    deeper than a half circle), $p \ge w$ (grooves do not overlap), $N \ge 1$.
    """
    where = "rumble"
    d = check_real(where, "depth", depth, "> 0")
    w = check_real(where, "width", width, "> 0")
    p = check_real(where, "period", period, "> 0")
    N = check_count(where, "count", count, 1)
    x_ref, dx, margin = _common(where, x_ref, dx, margin)
    _resolvable(where, "width", w, dx)
    if d > w / 2:
        raise ValueError(f"{where}: depth = {d!r} m must be <= width/2 = {w / 2!r} m")
    if p < w:
        raise ValueError(f"{where}: period = {p!r} m must be >= width = {w!r} m")
    if N > MAX_SAMPLES:  # every groove takes at least two samples (p >= w >= 2 dx)
        raise _too_long(where, f"count = {N if N < 10**15 else f'about {float(min(N, 10**300)):.3g}'} grooves",
                        2.0 * min(N, 10**300), dx)
    pattern = (N - 1) / 2 * p  # a float, inf when huge
    half = pattern + w / 2
    x0, s = _symmetric_grid(where, x_ref, half + margin, dx,
                            _largest((pattern, f"count = {N} grooves at period = {p!r} m"),
                                     (w / 2, f"width = {w!r} m"), (margin, f"margin = {margin!r} m")))
    u = np.abs(s)  # the pattern is symmetric about x_ref
    z = np.zeros_like(s)
    for j in range(N):
        c = (j - (N - 1) / 2) * p
        z = np.minimum(z, groove_height(u - c, d, w))
    return Profile(x0, dx, z, x_ref)


def sampled(x, z, dx: float | None = None, x_ref: float | None = None) -> Profile:
    r"""Profile from arbitrary samples `(x, z)` (m), linearly resampled onto a uniform grid.

    Rules: 1-D, same length, at least 2 samples, finite, `x` strictly increasing.
    The grid starts at `x[0]` with spacing `dx` (default
    $\min(\mathtt{DEFAULT\_DX}, \operatorname{median}(\Delta x_i))$) and covers `x[-1]`;
    heights beyond the sampled range are held at the end values. `x_ref` defaults to
    the middle of the sampled range.
    """
    where = "sampled"
    x = np.asarray(x, dtype=np.float64)
    z = np.asarray(z, dtype=np.float64)
    if x.ndim != 1 or z.ndim != 1:
        raise ValueError(f"{where}: x and z must be 1-D, got shapes {x.shape} and {z.shape}")
    if x.shape != z.shape:
        raise ValueError(f"{where}: x and z must have the same length, got {x.size} and {z.size}")
    if x.size < 2:
        raise ValueError(f"{where}: need at least 2 samples, got {x.size}")
    for name, v in (("x", x), ("z", z)):
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise ValueError(f"{where}: {name} must be finite, got {name}[{bad[0]}] = {v[bad[0]]!r}")
    with np.errstate(over="ignore"):  # x spanning more than ~1.8e308 m: an infinite step, refused below
        steps = np.diff(x)
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        i = int(bad[0]) + 1
        raise ValueError(
            f"{where}: x must be strictly increasing, got x[{i}] = {x[i]!r} <= x[{i - 1}] = {x[i - 1]!r}"
        )
    if dx is None:
        with np.errstate(invalid="ignore"):  # a median of infinite steps
            dx = min(DEFAULT_DX, float(np.median(steps)))
    dx = _check_dx(where, dx)
    span = float(x[-1]) - float(x[0])  # Python floats: inf on overflow, no warning
    k = span / dx - _EDGE_TOL
    if not (math.isfinite(k) and k + 1.0 <= MAX_SAMPLES + 1):
        raise _too_long(where, f"x from {float(x[0])!r} to {float(x[-1])!r} m", k + 1.0, dx)
    n = int(math.ceil(k)) + 1
    if n > MAX_SAMPLES:
        raise _too_long(where, f"x from {float(x[0])!r} to {float(x[-1])!r} m", n, dx)
    n = max(n, 2)
    x_ref = 0.5 * (x[0] + x[-1]) if x_ref is None else check_real(where, "x_ref", x_ref)  # no overflow: |x| < 1e20 here
    xg = x[0] + dx * np.arange(n, dtype=np.float64)
    return Profile(float(x[0]), dx, np.interp(xg, x, z), float(x_ref))


def from_csv(path, dx: float | None = None, x_ref: float | None = None) -> Profile:
    """Profile from a CSV file with a header holding the columns `x_m` and `z_m` (m).

    Other columns are ignored; blank lines and lines starting with `#` are skipped.
    Missing columns, non-numeric or non-finite values and unsorted `x` raise a
    one-line `ValueError` naming the file, line and value. Resampled by `sampled`.
    """
    path = Path(path)
    cols = csv_columns(path, ("x_m", "z_m"), str(path), "empty CSV, need a header with columns x_m and z_m",
                       lambda absent, header: f"missing column(s) {', '.join(absent)}; the header has {header}")
    xs, zs = cols["x_m"], cols["z_m"]
    try:
        return sampled(xs, zs, dx=dx, x_ref=x_ref)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


#: Names accepted by `build` (the CLI's `--road`).
BUILDERS = {"cleat": cleat, "step": step, "bump": bump, "rumble": rumble, "flat": flat}


def build(name: str, **kw) -> Profile:
    """Build the named profile: `build("cleat", height=0.0095)` is `cleat(height=0.0095)`.

    Names: `"cleat"`, `"step"`, `"bump"`, `"rumble"`. Unknown names or keywords raise
    `ValueError`.
    """
    if name not in BUILDERS:
        raise ValueError(f"unknown road {name!r}; known: {', '.join(sorted(BUILDERS))}")
    fn = BUILDERS[name]
    allowed = set(inspect.signature(fn).parameters)
    unknown = sorted(set(kw) - allowed)
    if unknown:
        raise ValueError(f"road {name!r}: unknown argument(s) {', '.join(unknown)}; allowed: {', '.join(sorted(allowed))}")
    try:
        return fn(**kw)
    except TypeError as err:  # e.g. step() without height
        raise ValueError(f"road {name!r}: {err}") from None
