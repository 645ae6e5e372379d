r"""Flexible ring tyre (FTire-like, in-plane): belt nodes, tread blocks, implicit friction.

## Coordinates

Generalised coordinates $q = (X_1 \dots X_N, x_r, z_r, \theta, z_s)$: the belt nodes'
positions $X_i = (x_i, z_i)$ (m, ISO 8855 $x$ forward, $z$ up, absolute), the rim centre
$C = (x_r, z_r)$, the rim rotation $\theta$ (rad, + when rolling forward) and the sprung
mass height $z_s$ (quarter car only). Node $i$ is attached to the rim at the material angle
$\alpha_i = \varphi_i - \theta$, $\varphi_i = i\,\Delta\varphi$ counterclockwise from $+x$
in the $x$-$z$ plane, unit vectors $e_r = (\cos\alpha, \sin\alpha)$, $e_t = (-\sin\alpha, \cos\alpha)$.
The interface (`tyre_forces`, `strains`, the static solve) takes $q$ with the nodes
interleaved, $(x_1, z_1, x_2, \dots)$; `tyre_forces_soa` and `tyre_forces_window` (the integrator's) take it as
$(x_1 \dots x_N, z_1 \dots z_N, x_r, z_r, \theta, z_s)$ (`to_soa`, `from_soa`).

## Strains $g(q)$ and forces

| strain | definition | force law |
|---|---|---|
| radial $u_i$ | $(X_i - C)\cdot e_r - R$ | $f_r(u) + c_r \dot u$ (`sidewall_radial_force`) |
| tangential $v_i$ | $(X_i - C)\cdot e_t$ | $k_t v + c_t \dot v$ |
| segment length $l_i$ | $\lvert X_{i+1} - X_i\rvert$ | $T_0 + k_\mathrm{ext}(l - l_0) + c_\mathrm{ext}\dot l$ |
| turning angle $\psi_i$ | angle from segment $i-1$ to $i$ | $k_b(\psi - \Delta\varphi) + c_b\dot\psi$ |
| enclosed area $A$ | $\tfrac12\sum_i X_i \times X_{i+1}$ | $-q$ (pressure: energy $-qA$, $q = \tfrac12 p w$) |
| block penetration $\delta_b$ | $z_\mathrm{road}(x_b) - z_b$ of the block tip | $f_n = \max(c\,\delta(1 + \delta/h) + d\,\dot\delta, 0)$ if $\delta > 0$ |
| block tip position $x_b$ | tip of the unsheared block | $-F_t$ (friction, below) |

Every force is a generalised force $Q = -J^\top\sigma$ with $J = \partial g/\partial q$ and
$\sigma$ the force laws of the table: one `jax.vjp` of $g$, the rates $\dot g = J\dot q$
from one `jax.jvp`. The conservative part derives from the potential
$U = \sum \tfrac12 k_r u^2 + \tfrac12 k_t v^2 + T_0 (l - l_0) + \tfrac12 k_\mathrm{ext}(l - l_0)^2
+ \tfrac12 k_b (\psi - \Delta\varphi)^2 - qA + \sum_b \phi(\delta_b^+) + g \sum m z$,
so the undamped frictionless ring conserves energy up to the integrator's error
(`energy`). Centrifugal stiffening is not a separate term: the nodes move in the inertial
frame, so a spinning belt is stretched by its own inertia.

Block $j$ of segment $i$ sits at $P = X_i + \lambda_j (X_{i+1} - X_i)$,
$\lambda_j = (j + \tfrac12)/n_b$, its tip at $P + h\,n_i$ ($n_i$ the segment's outward
normal); it touches the actual road (no enveloping filter), which `contact_road` averages
over the block's footprint length. On a drum of radius $R_d$ (a `DrumContactRoad`, its
`curvature` $\kappa = 1/R_d$) the road under a block tip at $x$ is the profile less the
drum's sag from its top under the rim, $z(x) - \mathrm{sag}(x - x_r)$ (`road.drum`): the drum's
surface in the rim's frame. The rim's $x$ enters as a given position, not a strain (the drum is
on the rig's frame, not on the rim: no contact force acts on the rim through it), and the
block's penetration rate gets the drum's motion under the wheel, $\mathrm{sag}'\,\dot x_r$
(`tyre_forces`; `tyre_forces_autodiff` is the flat road's reference).

## Friction (seed 002 Eqs. 1-2)

The massless block tip at road position $x$ is joined to the unsheared tip $x_B$ by the
tangential spring $c$ and damper $d$. Implicit in time (step $\Delta t$, $v = (x - x_{old})/\Delta t$):
$\operatorname{sign}(v) F_f(v) + (d + c\Delta t)\,v = r = d\,v_B + c\,x_B - c\,x_{old}$, with
$F_f = \mu(p, v)\,f_n$; stick ($v = 0$) when $|r| \le F_f(0)$, else the sliding speed is the
root of $g(v) = r$ (bracketed Newton). The force on the belt is $F_t = c(x - x_B) + d(v - v_B)$
along $x$ (the road's mean tangent; obstacles are low against the radius).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ...constants import G  # noqa: F401 (m/s^2, re-exported: other modules import it from here)
from ...fastmath import atan2
from ...road.drum import sag_curvature, sag_slope
from ...road.grid import interp_uniform
from .params import MU_P_MAX, MU_P_MIN, MU_P_SLOPE, MU_V_DROP, MU_V_REF, FlexRingParams

WINDOW_FRACTION = 1.0 / 3.0  # of the belt, about its bottom, whose blocks may touch the road
SIDEWALL_BLEND = 1e-3  # m, width of the sidewall's change from push to pull stiffness


class ContactRoad(NamedTuple):
    """Road heights for the blocks on a uniform grid (m): the profile averaged over a footprint."""

    x0: float
    dx: float
    z: jnp.ndarray

    def __call__(self, x, x_rim=0.0):
        return interp_uniform(self.z, self.x0, self.dx, x)


class DrumContactRoad(NamedTuple):
    """`ContactRoad` on a drum of curvature `curvature` (1/R_d, 1/m): the profile less the drum's sag
    from its top at `x_rim`. A type of its own, so that the flat road's code stays as it was (the
    drum's terms are not even traced there)."""

    x0: float
    dx: float
    z: jnp.ndarray
    curvature: float

    def __call__(self, x, x_rim=0.0):
        return interp_uniform(self.z, self.x0, self.dx, x) - sag_curvature(x - x_rim, self.curvature)


def n_coords(p: FlexRingParams) -> int:
    return 2 * p.n_seg + 4


RIM_X, RIM_Z, RIM_THETA, BODY_Z = range(-4, 0)  # indices from the end of q


def nodes(p: FlexRingParams, q):
    return q[: 2 * p.n_seg].reshape(p.n_seg, 2)


def ref_angles(p: FlexRingParams):
    return jnp.arange(p.n_seg) * p.dphi


def circle(p: FlexRingParams, centre, theta=0.0, radius=None):
    """Node positions (N, 2) on a circle of `radius` (default the belt's) about `centre`."""
    r = p.r_belt if radius is None else radius
    a = ref_angles(p) - theta
    return jnp.stack([centre[0] + r * jnp.cos(a), centre[1] + r * jnp.sin(a)], axis=1)


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def window_start(p: FlexRingParams, theta):
    r"""First segment (int32, 0 .. N-1) of the `window_segments(p)` segments centred on the bottom of the belt.

    The bottom node sits at the material angle $\varphi = \theta - \pi/2$; the window spans
    $\pm 60$ degrees about it (cyclic: it may wrap past segment N-1 to 0).
    """
    w = window_segments(p)
    centre = jnp.round((jax.lax.stop_gradient(theta) - 0.5 * jnp.pi) / p.dphi).astype(jnp.int32)
    return jnp.mod(centre - w // 2, p.n_seg).astype(jnp.int32)


def window(p: FlexRingParams, theta):
    """Indices of the `window_segments(p)` segments from `window_start`: only these segments'
    blocks are checked for contact."""
    return jnp.mod(window_start(p, theta) + jnp.arange(window_segments(p)), p.n_seg)


def window_segments(p: FlexRingParams) -> int:
    return min(p.n_seg, int(math.ceil(p.n_seg * WINDOW_FRACTION)) + 1)


def block_tips(p: FlexRingParams, X, idx=None):
    """Tips of the unsheared tread blocks of segments `idx` (default all), shape (S, n_b, 2)."""
    idx = jnp.arange(p.n_seg) if idx is None else idx
    a = X[idx]
    s = X[jnp.mod(idx + 1, p.n_seg)] - a
    length = jnp.sqrt(jnp.sum(s * s, axis=1, keepdims=True))
    n = jnp.stack([s[:, 1], -s[:, 0]], axis=1) / length
    lam = (jnp.arange(p.n_blocks) + 0.5) / p.n_blocks
    base = a[:, None, :] + lam[None, :, None] * s[:, None, :]
    return base + p.h_tread * n[:, None, :]


class Strains(NamedTuple):
    u: jnp.ndarray  # (N,) m
    v: jnp.ndarray  # (N,) m
    l: jnp.ndarray  # (N,) m
    psi: jnp.ndarray  # (N,) rad
    area: jnp.ndarray  # () m^2
    delta: jnp.ndarray  # (N, n_b) m
    x_tip: jnp.ndarray  # (N, n_b) m


def strains(p: FlexRingParams, road: ContactRoad, q, idx=None) -> Strains:
    """The strains $g(q)$ of the module docstring; blocks of the segments `idx` (default all)."""
    X = nodes(p, q)
    c = jnp.stack([q[RIM_X], q[RIM_Z]])
    a = ref_angles(p) - q[RIM_THETA]
    cos, sin = jnp.cos(a), jnp.sin(a)
    d = X - c
    u = d[:, 0] * cos + d[:, 1] * sin - p.r_belt
    v = -d[:, 0] * sin + d[:, 1] * cos
    s = jnp.roll(X, -1, axis=0) - X
    l = jnp.sqrt(jnp.sum(s * s, axis=1))
    s_prev = jnp.roll(s, 1, axis=0)
    psi = jnp.arctan2(_cross(s_prev, s), jnp.sum(s_prev * s, axis=1))
    area = 0.5 * jnp.sum(_cross(X, jnp.roll(X, -1, axis=0)))
    tips = block_tips(p, X, idx)
    delta = (road(tips[..., 0], jax.lax.stop_gradient(q[RIM_X])) if isinstance(road, DrumContactRoad)
             else road(tips[..., 0])) - tips[..., 1]
    return Strains(u, v, l, psi, area, delta, tips[..., 0])


def sidewall_radial_force(p: FlexRingParams, u):
    r"""Radial sidewall force (N): stiffness $k_r(1 + a)$ in extension, $k_r(1 - a)$ in compression.

    $f(u) = k_r\,[u + a(\sqrt{u^2 + s^2} - s)]$, $s$ = `SIDEWALL_BLEND`, $a$ = `kr_asym`: tangent
    $k_r$ at $u = 0$ (the linearised ring's foundation); an inflated sidewall pulls harder
    than it pushes.
    """
    s = SIDEWALL_BLEND
    return p.k_r * (u + p.kr_asym * (jnp.sqrt(u * u + s * s) - s))


def sidewall_radial_energy(p: FlexRingParams, u):
    s = SIDEWALL_BLEND
    r = jnp.sqrt(u * u + s * s)
    return p.k_r * (0.5 * u * u + p.kr_asym * (0.5 * u * r + 0.5 * s * s * jnp.arcsinh(u / s) - s * u))


def block_normal_force(p: FlexRingParams, delta, delta_dot):
    """Radial block force (N, >= 0): progressive spring and damper, only in contact."""
    el = p.k_block * delta * (1.0 + delta / p.h_tread)
    return jnp.where(delta > 0.0, jnp.maximum(el + p.c_block * delta_dot, 0.0), 0.0)


def block_energy(p: FlexRingParams, delta):
    d = jnp.maximum(delta, 0.0)
    return p.k_block * (0.5 * d**2 + d**3 / (3.0 * p.h_tread))


def friction_coefficient(p: FlexRingParams, pressure, speed):
    """mu(p, v): falls linearly with the block pressure (clipped) and with the sliding speed."""
    fp = jnp.clip(1.0 - MU_P_SLOPE * (pressure / p.p_ref - 1.0), MU_P_MIN, MU_P_MAX)
    return p.mu0 * fp * (1.0 - MU_V_DROP * speed / (speed + MU_V_REF))


def friction(p: FlexRingParams, f_n, x_b, v_b, x_old, dt):
    r"""Implicit tread friction (seed 002 Eq. 2) for every block.

    Returns the new tip positions and the tangential forces on the belt (N, + forward).
    Sliding: with $\mu = \mu_p (1 - b\,u/(u + v_c))$ the equation $\mu f_n + D u = |r|$
    ($D = d + c\,\Delta t$, $u = |v|$) is a quadratic in $u$ with one positive root.
    Blocks out of contact have their tip at `x_b` and no force.
    """
    c, d = p.kt_block, p.ct_block
    dd = d + c * dt
    r = d * v_b + c * x_b - c * x_old
    ar = jnp.abs(r)
    f_static = friction_coefficient(p, f_n / p.block_area, 0.0) * f_n
    # D u^2 + B u + C0 = 0, C0 < 0 when sliding
    b_ = dd * MU_V_REF + f_static * (1.0 - MU_V_DROP) - ar
    c0 = jnp.minimum(MU_V_REF * (f_static - ar), 0.0)
    disc = jnp.sqrt(b_ * b_ - 4.0 * dd * c0)
    u = jnp.where(b_ > 0.0, -2.0 * c0 / jnp.where(b_ + disc > 0, b_ + disc, 1.0), (disc - b_) / (2.0 * dd))
    stick = ar <= f_static
    vel = jnp.where(stick, 0.0, jnp.sign(r) * u)
    x_new = x_old + vel * dt
    f_t = c * (x_new - x_b) + d * (vel - v_b)
    touching = f_n > 0.0
    return jnp.where(touching, x_new, x_b), jnp.where(touching, f_t, 0.0)


class Forces(NamedTuple):
    Q: jnp.ndarray  # generalised forces of the tyre on every coordinate (N, N m)
    x_tip: jnp.ndarray | WindowTips  # (N, n_b) new block tip positions (m); `tyre_forces_window`: the window's (`WindowTips`)
    f_n: jnp.ndarray  # (S, n_b) normal forces of the window's blocks (N)
    f_t: jnp.ndarray  # (S, n_b) their tangential forces (N)


def tyre_forces_autodiff(p: FlexRingParams, road: ContactRoad, q, qdot, x_tip_old, dt) -> Forces:
    """`tyre_forces` by automatic differentiation of `strains` (the reference for the hand-written one).

    `x_tip_old`: block tip positions of every block, shape (N, n_b); only the window's
    blocks (`window`) are updated, the others keep their value (they touch nothing).
    """
    idx = window(p, q[RIM_THETA])
    fun = lambda y: strains(p, road, y, idx)  # noqa: E731
    g, lin = jax.linearize(fun, q)
    gdot = lin(qdot)
    f_n = block_normal_force(p, g.delta, gdot.delta)
    x_tip, f_t = friction(p, f_n, g.x_tip, gdot.x_tip, x_tip_old[idx], dt)
    sigma = Strains(
        u=sidewall_radial_force(p, g.u) + p.c_r * gdot.u,
        v=p.k_t * g.v + p.c_t * gdot.v,
        l=p.tension0 + p.k_ext * (g.l - p.seg_length) + p.c_ext * gdot.l,
        psi=p.k_bend * (g.psi - p.dphi) + p.c_bend * gdot.psi,
        area=-p.q_press + 0.0 * g.area,
        delta=f_n,
        x_tip=-f_t,
    )
    (jt_sigma,) = jax.linear_transpose(lin, q)(sigma)
    return Forces(-jt_sigma, x_tip_old.at[idx].set(x_tip), f_n, f_t)


def _road_and_slope(road: ContactRoad, x, x_rim=0.0):
    """Road height and slope at `x`; on a `DrumContactRoad` the drum's sag from its top at `x_rim`."""
    n = road.z.shape[0]
    sidx = (x - road.x0) / road.dx
    i = jnp.clip(jnp.floor(sidx), 0, n - 2).astype(jnp.int32)
    t = jnp.clip(sidx - i, 0.0, 1.0)
    # one gather of both ends; XLA hoists the (n - 1, 2) table out of the time loop (seen in the compiled step)
    pair = jnp.stack([road.z[:-1], road.z[1:]], axis=-1)[i]
    z0, z1 = pair[..., 0], pair[..., 1]
    inside = (sidx >= 0.0) & (sidx <= n - 1)
    if not isinstance(road, DrumContactRoad):
        return (1.0 - t) * z0 + t * z1, jnp.where(inside, (z1 - z0) / road.dx, 0.0)
    d = x - x_rim
    return ((1.0 - t) * z0 + t * z1 - sag_curvature(d, road.curvature),
            jnp.where(inside, (z1 - z0) / road.dx, 0.0) - sag_slope(d, road.curvature))


def to_soa(p: FlexRingParams, q):
    r"""`q` (or $\dot q$, $Q$) with the nodes' coordinates as $(x_1 \dots x_N, z_1 \dots z_N)$, then the
    four rim/body coordinates (same order): the layout `tyre_forces_soa` and the integrator use."""
    n = p.n_seg
    return jnp.concatenate([q[0: 2 * n: 2], q[1: 2 * n: 2], q[2 * n:]])


def from_soa(p: FlexRingParams, q):
    r"""The inverse of `to_soa`: back to the interleaved $(x_1, z_1, x_2, \dots)$ coordinates."""
    n = p.n_seg
    return jnp.concatenate([jnp.stack([q[:n], q[n: 2 * n]], axis=1).reshape(-1), q[2 * n:]])


def tyre_forces(p: FlexRingParams, road: ContactRoad, q, qdot, x_tip_old, dt) -> Forces:
    r"""Generalised forces $Q = -J^\top\sigma$ of the belt, sidewalls and contact; no gravity.

    `tyre_forces_soa` on the interleaved coordinates of the module docstring (`Q` interleaved too).
    """
    f = tyre_forces_soa(p, road, to_soa(p, q), to_soa(p, qdot), x_tip_old, dt)
    return f._replace(Q=from_soa(p, f.Q))


def _window_of(a, start, m: int, axis: int = 0):
    """`a[(start + j) mod N]` for j < `m` along `axis` (N = the axis's length, m <= N): a dynamic slice
    of `a` with its first `m` entries along the axis appended (exact)."""
    head = jax.lax.slice_in_dim(a, 0, m, axis=axis)
    return jax.lax.dynamic_slice_in_dim(jnp.concatenate([a, head], axis=axis), start, m, axis=axis)


def _fold_back(v, start, n: int, axis: int = 0):
    """The inverse of `_window_of`: length `n` along `axis`, holding `v`'s entry j (m <= n of them) at
    `(start + j) mod n` and 0 elsewhere (exact). A dynamic slice of `v` padded and repeated, which XLA
    fuses into its consumers, where a dynamic update would be a kernel of its own (a scatter under vmap)."""
    m = v.shape[axis]
    shape = list(v.shape)
    shape[axis] = n - m
    vp = jnp.concatenate([v, jnp.zeros(shape, v.dtype)], axis=axis)
    return jax.lax.dynamic_slice_in_dim(jnp.concatenate([vp, vp], axis=axis), n - start, n, axis=axis)


def _in_window(start, m: int, n: int):
    """(n,) bool: index i lies in the cyclic window of `m` from `start`."""
    return jnp.mod(jnp.arange(n) - start, n) < m


def _forces_soa(p: FlexRingParams, road: ContactRoad, q, qdot, old_tips, dt, extension: bool = True):
    """`tyre_forces_soa`'s body: `old_tips(start, tips_unsheared)` gives the window's old block tips (w, n_b).
    `extension=False` leaves out the extension's excess over the prestress (`flexring.extension`).

    Returns (Q, the window's new tips (w, n_b), f_n, f_t, the window's start)."""
    N = p.n_seg
    w = window_segments(p)  # w + 1 <= N: N >= MIN_SEGMENTS (50) gives w = 18 .. 121
    x, z, xd, zd = q[:N], q[N: 2 * N], qdot[:N], qdot[N: 2 * N]
    xr, zr, th = q[RIM_X], q[RIM_Z], q[RIM_THETA]
    xrd, zrd, thd = qdot[RIM_X], qdot[RIM_Z], qdot[RIM_THETA]
    # sidewalls: e_r = (cos a, sin a), e_t = (-sin a, cos a), a = phi_i - theta
    phi = np.arange(N) * p.dphi
    cphi, sphi = jnp.asarray(np.cos(phi), q.dtype), jnp.asarray(np.sin(phi), q.dtype)
    cth, sth = jnp.cos(th), jnp.sin(th)
    cr, sr = cphi * cth + sphi * sth, sphi * cth - cphi * sth
    dx, dz, ddx, ddz = x - xr, z - zr, xd - xrd, zd - zrd
    u = dx * cr + dz * sr - p.r_belt
    v = -dx * sr + dz * cr
    ud = ddx * cr + ddz * sr - thd * v
    vd = -ddx * sr + ddz * cr + thd * (u + p.r_belt)
    su = sidewall_radial_force(p, u) + p.c_r * ud
    sv = p.k_t * v + p.c_t * vd
    fsx, fsz = su * cr - sv * sr, su * sr + sv * cr  # J^T sigma on X
    rim = jnp.sum(jnp.stack([fsx, fsz, -su * v + sv * (u + p.r_belt)]), axis=1)  # on x_r, z_r (negated), theta
    # segments s_i = X_{i+1} - X_i: extension and bending; the next and previous nodes in one shift each
    Y = jnp.stack([x, z, xd, zd])
    (xn, zn, xdn, zdn), (xp, zp, xdp, zdp) = jnp.roll(Y, -1, axis=1), jnp.roll(Y, 1, axis=1)
    sx, sz, sxd, szd = xn - x, zn - z, xdn - xd, zdn - zd
    l2 = sx * sx + sz * sz
    il = 1.0 / jnp.sqrt(l2)  # one reciprocal: XLA gives each division of an array with several consumers a kernel
    il2 = il * il
    shx, shz = sx * il, sz * il
    sl = p.tension0
    if extension:
        sl = sl + p.k_ext * (l2 * il - p.seg_length) + p.c_ext * (shx * sxd + shz * szd)
    pbx, pbz = -sz * il2, sx * il2  # d(direction angle)/ds
    spx, spz, spxd, spzd = x - xp, z - zp, xd - xdp, zd - zdp  # segment i - 1
    psi = atan2(spx * sz - spz * sx, spx * sx + spz * sz)
    bd = pbx * sxd + pbz * szd
    bdp = (spx * spzd - spz * spxd) / (spx * spx + spz * spz)
    sb = p.k_bend * (psi - p.dphi) + p.c_bend * (bd - bdp)
    sbb = sb - jnp.roll(sb, -1)
    cts = jnp.stack([sl * shx + sbb * pbx, sl * shz + sbb * pbz])  # on segment i: -(node i), +(node i + 1)
    # pressure: d(area)/dX_i = (z_{i+1} - z_{i-1}, x_{i-1} - x_{i+1}) / 2
    ct = jnp.stack([fsx - p.q_press * 0.5 * (zn - zp), fsz - p.q_press * 0.5 * (xp - xn)])
    ct = ct + jnp.roll(cts, 1, axis=1) - cts
    # tread blocks of the window's segments (start .. start + w - 1, cyclic): its w + 1 nodes
    start = window_start(p, th)
    W = _window_of(Y, start, w + 1, axis=1)
    ax, az, axd, azd = W[:, :-1]
    Sx, Sz, Sxd, Szd = W[:, 1:] - W[:, :-1]
    L = jnp.sqrt(Sx * Sx + Sz * Sz)
    Shx, Shz = Sx / L, Sz / L
    nx, nz = Sz / L, -Sx / L  # outward normal (s_z, -s_x) / l
    shsd = Shx * Sxd + Shz * Szd
    ndx, ndz = (Szd - nx * shsd) / L, (-Sxd - nz * shsd) / L
    lam = jnp.asarray((np.arange(p.n_blocks) + 0.5) / p.n_blocks, q.dtype)[None, :]
    tx = ax[:, None] + lam * Sx[:, None] + p.h_tread * nx[:, None]
    tz = az[:, None] + lam * Sz[:, None] + p.h_tread * nz[:, None]
    txd = axd[:, None] + lam * Sxd[:, None] + p.h_tread * ndx[:, None]
    tzd = azd[:, None] + lam * Szd[:, None] + p.h_tread * ndz[:, None]
    zroad, slope = _road_and_slope(road, tx, xr)
    delta = zroad - tz
    if isinstance(road, DrumContactRoad):  # the drum turns: its surface at a fixed x moves as the rim does
        deltad = slope * txd + sag_slope(tx - xr, road.curvature) * xrd - tzd
    else:
        deltad = slope * txd - tzd
    f_n = block_normal_force(p, delta, deltad)
    x_tip, f_t = friction(p, f_n, tx, txd, old_tips(start, tx), dt)
    cx, cz = f_n * slope - f_t, -f_n  # sigma_delta (z', -1) + sigma_x (1, 0)
    sum_x, sum_z = jnp.sum(cx, axis=1), jnp.sum(cz, axis=1)
    yx, yz = p.h_tread * sum_x, p.h_tread * sum_z
    ny = nx * yx + nz * yz
    # (dn/ds)^T y = (R^T y - s_hat (n . y)) / l, R^T y = (-y_z, y_x)
    add_sx = jnp.sum(lam * cx, axis=1) + (-yz - Shx * ny) / L
    add_sz = jnp.sum(lam * cz, axis=1) + (yx - Shz * ny) / L
    # on the window's node k: the blocks of segment k, and its segment terms -(segment k) + (segment k - 1)
    zero = jnp.zeros((2, 1), q.dtype)
    add = jnp.stack([add_sx, add_sz])
    win = (jnp.concatenate([jnp.stack([sum_x, sum_z]) - add, zero], axis=1)
           + jnp.concatenate([zero, add], axis=1))
    ct = ct + _fold_back(win, start, N, axis=1)
    ctr = jnp.concatenate([-rim[:2], jnp.stack([rim[2], jnp.zeros((), q.dtype)])])
    return -jnp.concatenate([ct.reshape(-1), ctr]), x_tip, f_n, f_t, start


def tyre_forces_soa(p: FlexRingParams, road: ContactRoad, q, qdot, x_tip_old, dt) -> Forces:
    r"""Generalised forces $Q = -J^\top\sigma$ of the belt, sidewalls and contact; no gravity.

    `q`, `qdot` and the returned `Q` in the `to_soa` layout (all $x$, all $z$, then the rim);
    `x_tip_old`: block tip positions of every block, shape (N, n_b); only the window's blocks
    (`window`) are updated. $J^\top\sigma$ and $\dot g = J\dot q$ are written out by hand
    (`tyre_forces_autodiff`, by automatic differentiation of `strains`, is the reference the
    tests compare with) on whole x and z vectors, so that XLA fuses long chains of
    whole-vector arithmetic; the unit vectors of the sidewalls are the fixed ones of
    the material angles $\varphi_i$ turned by $-\theta$ (two trigonometric calls a step), the
    bending angles come from `fastmath.atan2`.

    Written for few XLA kernels a step (a single run is bound by their number, not by its
    arithmetic): the node coordinates and velocities are shifted together, as one (4, N)
    array, once each way; the previous segment's quantities are recomputed from the previous
    node rather than shifted; the window is one dynamic slice of that array ($w + 1$ nodes),
    its segments recomputed from them; the contact's forces on the window's nodes are summed in
    the window and folded back once, by a dynamic slice (`_fold_back`), as are the new block
    tips here (the integrator carries the window's tips alone: `tyre_forces_window`). Each of
    these is worth measuring again before it is undone (`docs/flexring_batch.md`).
    """
    w = window_segments(p)
    Q, tips, f_n, f_t, start = _forces_soa(p, road, q, qdot, lambda start, _: _window_of(x_tip_old, start, w), dt)
    table = jnp.where(_in_window(start, w, p.n_seg)[:, None], _fold_back(tips, start, p.n_seg).astype(x_tip_old.dtype),
                      x_tip_old)
    return Forces(Q, table, f_n, f_t)


class WindowTips(NamedTuple):
    """The block tips of the contact window alone: what the integrator carries (`tyre_forces_window`)."""

    tips: jnp.ndarray  # (w, n_b) m, tips of the window's blocks, row j = segment (start + j) mod N
    start: jnp.ndarray  # int32 (`window_start`'s), the window's first segment


def window_tips(p: FlexRingParams, theta, table) -> WindowTips:
    """The window at rim angle `theta` (rad) of a full tip table (N, n_b)."""
    start = window_start(p, theta)
    return WindowTips(_window_of(table, start, window_segments(p)), start)


def _shift_window(tips, d, n: int, fill):
    """Rows of `tips` (a window from some start s) as the window from s + `d` (cyclic, mod `n`) sees them;
    rows new to the window get `fill`'s."""
    w = tips.shape[0]
    d = jnp.mod(d + n // 2, n) - n // 2  # the signed shift
    pad = jnp.zeros_like(tips)
    shifted = jax.lax.dynamic_slice_in_dim(jnp.concatenate([pad, tips, pad], axis=0), w + d, w, axis=0)
    j = jnp.arange(w) + d
    return jnp.where(((j >= 0) & (j < w))[:, None], shifted, fill)


def tyre_forces_window(p: FlexRingParams, road: ContactRoad, q, qdot, old: WindowTips, dt,
                       extension: bool = True) -> Forces:
    r"""`tyre_forces_soa` with the block tips of the contact window only (`WindowTips`, in and out).

    The window moves with the rim (at most a segment a step at any stable step); a segment that
    enters it has its blocks' old tips at their unsheared positions, where the full table would
    hold the tips they had when they last left it (a turn before, or a few steps before if the
    window stepped back). Both give the same forces
    unless a block touches the road as it enters the window ($\pm 60$ degrees from the bottom,
    far outside any contact patch): a block out of contact has its tip at the unsheared position
    whatever its old one (`friction`). Carrying (w, n_b) tips instead of the (N, n_b) table
    spares the integrator the table's write, which XLA would compute over the whole table (a
    scatter under vmap). `extension=False`: without the extension's excess over the prestress
    (the `"imex"` scheme integrates it implicitly, `flexring.extension`).
    """
    Q, tips, f_n, f_t, start = _forces_soa(p, road, q, qdot,
                                           lambda start, fill: _shift_window(old.tips, start - old.start, p.n_seg, fill),
                                           dt, extension)
    return Forces(Q, WindowTips(tips.astype(old.tips.dtype), start.astype(old.start.dtype)), f_n, f_t)  # the scan's carry


def potential(p: FlexRingParams, road: ContactRoad, q):
    """Potential energy (J) of the tyre's springs, pressure and contact (gravity excluded)."""
    g = strains(p, road, q)
    e = jnp.sum(sidewall_radial_energy(p, g.u) + 0.5 * p.k_t * g.v**2)
    dl = g.l - p.seg_length
    e += jnp.sum(p.tension0 * dl + 0.5 * p.k_ext * dl**2)
    e += 0.5 * jnp.sum(p.k_bend * (g.psi - p.dphi) ** 2)
    e += -p.q_press * g.area
    return e + jnp.sum(block_energy(p, g.delta))


def masses(p: FlexRingParams, m_rim, m_body):
    """Diagonal mass matrix: nodes, rim (x, z), rim inertia, sprung mass."""
    return jnp.concatenate([jnp.full(2 * p.n_seg, p.m_node), jnp.stack([m_rim, m_rim, p.i_rim, m_body])])


def gravity_mask(p: FlexRingParams):
    """1 on every vertical coordinate (node z, rim z, body z), else 0."""
    m = jnp.zeros(n_coords(p)).at[1: 2 * p.n_seg: 2].set(1.0)
    return m.at[RIM_Z].set(1.0).at[BODY_Z].set(1.0)
