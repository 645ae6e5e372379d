r"""Parameters of the flexible ring reference model, derived from the rigid ring tyre data.

The flexible ring (`flexring.py`) is a rigid rim and a belt of $N$ lumped nodes of mass
$m = m_b / N$ on a circle of radius $R$ (the inflated belt at rest), joined to the rim by
radial and tangential spring-dampers (the sidewalls), to each other by extension springs
and by in-plane bending springs, pushed outwards by the inflation pressure, and carrying
$n_b$ massless tread blocks per segment. Per unit belt length ($\Delta s = R\,\Delta\varphi$,
$\Delta\varphi = 2\pi/N$): foundation moduli $k_r = k_{r,\mathrm{node}}/\Delta s$,
$k_t = k_{t,\mathrm{node}}/\Delta s$; membrane stiffness $EA = k_\mathrm{ext}\,l_0$; bending
stiffness $EI = k_\mathrm{bend}\,l_0$ ($l_0$ the segment length); mass $\rho A = m/\Delta s$;
pressure line load $q = \tfrac12\,p\,w$ (seed 002 Eq. 5: $|F| = \tfrac12 (2\pi R/N) w p$ per
node) and the tension $T_0 = q R$ that balances it.

## Ring frequencies (clamped rim, no contact)

For the continuous ring, $u = U \cos n\varphi$ (radial), $v = V \sin n\varphi$
(tangential); the strain $\varepsilon = (u + v')/R$, the change of curvature
$(v' - u'')/R^2$, and the tension and follower pressure together store
$\tfrac{T_0}{2R}\int (u'^2 - u^2)\,d\varphi$. Per mode the stiffness and mass are

$$K = \begin{pmatrix} R k_r + \frac{EA}{R} + \frac{T_0}{R}(n^2 - 1) + \frac{EI}{R^3} n^4 &
\frac{EA}{R} n + \frac{EI}{R^3} n^3 \\ \cdot & R k_t + \frac{EA}{R} n^2 + \frac{EI}{R^3} n^2
\end{pmatrix},\qquad M = \rho A\,R\,I,$$

so $\omega^2$ are the eigenvalues of $M^{-1}K$ (`ring_frequencies`); $n = 0$ separates into
rotation $\omega^2 = k_t / \rho A$ and breathing $\omega^2 = (k_r + (EA - T_0)/R^2)/\rho A$.

## Parameterisation (`from_tyre`)

1. Geometry: $R = r_\mathrm{free} - h$ with the tread block height $h = d_\mathrm{tread} +
   d_\mathrm{tread,0}$ of the tyre's tread (`tyres.TREADS`: 8 mm tread depth, seed 002 Table 1 for
   the van and assumed for the car tyres, + 2 mm rubber over the belt).
2. Mass: the belt carries the rigid ring's ring and tread mass, $m_b = m_\mathrm{ring} +
   m_\mathrm{tread}$ (belt + half sidewalls + tread); the rim keeps $m_\mathrm{rim}, I_\mathrm{rim}$.
3. $n = 0$ rotation: $k_t = \rho A\,\omega_0^2$, $\omega_0^2 = k_\theta / I_b$ with
   $I_b = I_\mathrm{ring} + m_\mathrm{tread} r_\mathrm{eff}^2$ (the rigid belt on the torsional sidewall).
4. $n = 1$ translation: $k_r$ solved so that the lower $n = 1$ frequency equals
   $\omega_1^2 = k_x / m_b$ (the rigid belt on the longitudinal sidewall). An axisymmetric ring
   has one $n = 1$ frequency for both directions; frey_ps2's measured $k_z$ is 5.2 times lower
   than $k_x$ and cannot be reproduced by any axisymmetric ring (with $k_z$ the radial
   foundation would have to be negative), so the longitudinal value is kept and the vertical
   compliance goes into the belt's flattening (step 6).
5. Tread blocks: seed 002 Eq. 3 from the tread's own facts (`tyres.tread_block_stiffness`),
   $$c_\mathrm{radial} = \frac{P}{100}\,\frac{\Delta A}{h}\,E(S),\qquad
   \Delta A = \frac{2\pi R\,w}{N\,n_b},$$
   $P$ the positive-profile percentage, $E(S)$ the rubber's modulus from its Shore A hardness
   (`tyres.shore_a_modulus`), $w$ the rolling tread width; progressive
   ($f = c\,\delta\,(1 + \delta / h)$); $c_\mathrm{tangential} = c_\mathrm{radial}/3$ (seed 002 Eq. 4);
   damping with the same time constant as the rigid ring's contact. The rigid ring's
   $k_\mathrm{contact}$ is the same formula over its patch $2a \times w$ (`tyres.contact_penalty`),
   i.e. these blocks in parallel, so the two models share one tread.
6. Bending stiffness $EI$: calibrated (`calibrate_bending`, a secant search over static solves)
   so that the static deflection at the reference load equals load / $K_V$, with the rigid
   ring's vertical stiffness $1/K_V = 1/k_z + 1/k_{vr} + 1/k_\mathrm{contact}$.
7. Membrane stiffness $EA = 50\,T_0$ (no source gives one: a nearly inextensible belt, 2 %
   strain under inflation); damping: sidewall time constants from the rigid ring
   ($c = \tau k$, $\tau_r = c_x/k_x$, $\tau_t = c_\theta/k_\theta$), belt extension and bending
   $\tau = 10^{-5}$ s (numerical hygiene for the highest belt modes).
8. Friction (seed 002: depends on pressure and sliding velocity; no numbers given):
   $\mu = \mu_0\,\mathrm{clip}(1 - 0.1\,(p/p_\mathrm{ref} - 1), 0.7, 1.1)\,(1 - 0.2\,|v|/(|v| + 1\,\mathrm{m/s}))$,
   $\mu_0$ the rigid ring's `mu`, $p_\mathrm{ref}$ the inflation pressure, $p$ the block pressure.
"""

from __future__ import annotations

import math

import equinox as eqx
import numpy as np

from ..rigid_ring.params import TyreParams
from ..rigid_ring.tyres import TreadFacts, tread_block_stiffness

EA_OVER_T0 = 50.0  # membrane stiffness over inflation tension
TAU_BELT = 1e-5  # s, extension and bending damping time constant
MU_P_SLOPE = 0.1  # friction falls by 10 % per inflation pressure of block pressure above it ...
MU_P_MIN, MU_P_MAX = 0.7, 1.1  # ... within these factors
MU_V_DROP = 0.2  # friction falls by up to 20 % with sliding speed ...
MU_V_REF = 1.0  # m/s ... half of it by this speed
MIN_SEGMENTS, MAX_SEGMENTS = 50, 360
DEFAULT_SEGMENTS = 100
DEFAULT_BLOCKS = 5


class FlexRingParams(eqx.Module):
    r"""Flexible ring parameters (SI units; per node / per segment / per block as named).

    | field | unit | meaning |
    |---|---|---|
    | `n_seg`, `n_blocks` | - | belt nodes (= segments), tread blocks per segment (static) |
    | `r_belt` | m | belt radius, inflated at rest |
    | `h_tread` | m | tread block height (block tip at $R + h$) |
    | `m_node` | kg | belt node mass |
    | `m_rim`, `i_rim` | kg, kg m^2 | rim body |
    | `k_r`, `c_r` | N/m, N s/m | node-rim radial spring, damper |
    | `k_t`, `c_t` | N/m, N s/m | node-rim tangential spring, damper |
    | `k_ext`, `c_ext` | N/m, N s/m | node-node extension spring, damper (per segment) |
    | `tension0` | N | belt tension of the inflated ring at rest |
    | `k_bend`, `c_bend` | N m/rad, N m s/rad | in-plane bending spring, damper (per node) |
    | `q_press` | N/m | pressure line load $\tfrac12 p w$ |
    | `k_block`, `c_block` | N/m, N s/m | tread block radial stiffness (at zero compression), damping |
    | `kt_block`, `ct_block` | N/m, N s/m | tread block tangential stiffness, damping |
    | `mu0`, `p_ref`, `block_area` | -, Pa, m^2 | friction at `p_ref` and rest; block footprint |
    | `r_free`, `tread_width` | m | unloaded radius (= $R + h$), tread width |
    """

    n_seg: int = eqx.field(static=True)
    n_blocks: int = eqx.field(static=True)
    r_belt: float
    h_tread: float
    m_node: float
    m_rim: float
    i_rim: float
    k_r: float
    kr_asym: float
    c_r: float
    k_t: float
    c_t: float
    k_ext: float
    c_ext: float
    tension0: float
    k_bend: float
    c_bend: float
    q_press: float
    k_block: float
    c_block: float
    kt_block: float
    ct_block: float
    mu0: float
    p_ref: float
    block_area: float
    r_free: float
    tread_width: float

    @property
    def dphi(self) -> float:
        return 2.0 * math.pi / self.n_seg

    @property
    def seg_length(self):
        """Chord length of a segment at rest (m)."""
        return 2.0 * self.r_belt * np.sin(self.dphi / 2.0)

    @property
    def belt_mass(self):
        return self.m_node * self.n_seg

    @property
    def ea(self):
        return self.k_ext * self.seg_length

    @property
    def ei(self):
        return self.k_bend * self.seg_length

    def undamped(self, friction: bool = True) -> "FlexRingParams":
        """The same ring with every damper zero (and friction off unless `friction`)."""
        zero = dict(c_r=0.0, c_t=0.0, c_ext=0.0, c_bend=0.0, c_block=0.0, ct_block=0.0)
        if not friction:
            zero["mu0"] = 0.0
        return eqx.tree_at(lambda p: [getattr(p, k) for k in zero], self, list(zero.values()))

    def replace(self, **kw) -> "FlexRingParams":
        return eqx.tree_at(lambda p: [getattr(p, k) for k in kw], self, list(kw.values()))


def block_pitch(p: FlexRingParams):
    """Length (m) of one tread block's footprint: the belt's circumference over all its blocks (the
    box filter of the road the blocks touch, `flexring.scenario.contact_road`)."""
    return 2 * math.pi * p.r_belt / (p.n_seg * p.n_blocks)


def continuum(p: FlexRingParams) -> dict:
    """Per-length moduli of the continuous ring that the discrete one approximates."""
    ds = p.r_belt * p.dphi
    return {
        "R": p.r_belt, "rhoA": p.m_node / ds, "k_r": p.k_r / ds, "k_t": p.k_t / ds,
        "EA": p.ea, "EI": p.ei, "T0": p.q_press * p.r_belt,
    }


def ring_frequencies(R, rhoA, k_r, k_t, EA, EI, T0, n: int) -> np.ndarray:
    """Analytic in-plane frequencies (Hz, ascending) of mode number `n` of a tensioned ring
    on a radial + tangential elastic foundation, clamped rim (see the module docstring)."""
    if n == 0:
        w2 = np.array([k_t / rhoA, (k_r + (EA - T0) / R**2) / rhoA])
    else:
        kuu = R * k_r + EA / R + T0 / R * (n * n - 1) + EI / R**3 * n**4
        kuv = EA / R * n + EI / R**3 * n**3
        kvv = R * k_t + EA / R * n * n + EI / R**3 * n * n
        w2 = np.linalg.eigvalsh(np.array([[kuu, kuv], [kuv, kvv]])) / (rhoA * R)
    return np.sort(np.sqrt(np.maximum(w2, 0.0)) / (2.0 * math.pi))


def _solve_k_r(target_w1, R, rhoA, k_t, EA, EI, T0) -> float:
    """Radial foundation modulus (N/m^2) giving the lower n = 1 angular frequency `target_w1`."""
    target = target_w1 / (2.0 * math.pi)

    def f(log_kr):
        return ring_frequencies(R, rhoA, math.exp(log_kr), k_t, EA, EI, T0, 1)[0] - target

    lo, hi = math.log(1e-3 * k_t + 1.0), math.log(1e4 * (k_t + 1.0))
    if f(lo) > 0 or f(hi) < 0:
        raise ValueError(
            f"flexring: no radial sidewall stiffness gives an n = 1 frequency of {target:.4g} Hz "
            f"(rotation needs k_t = {k_t:.4g} N/m^2; the n = 1 frequency cannot be below "
            f"{ring_frequencies(R, rhoA, math.exp(lo), k_t, EA, EI, T0, 1)[0]:.4g} Hz)")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(mid) > 0:
            hi = mid
        else:
            lo = mid
    return math.exp(0.5 * (lo + hi))


def from_tyre(tp: TyreParams, pressure: float, tread: TreadFacts, ei: float, kr_asym: float,
              n_seg: int = DEFAULT_SEGMENTS, n_blocks: int = DEFAULT_BLOCKS) -> FlexRingParams:
    """Flexible ring from rigid ring parameters `tp` (at the tyre's reference load), the
    inflation `pressure` (Pa), the `tread` (`tyres.TreadFacts`: height, width, Eq. 3's P and
    hardness) and a bending stiffness `ei` (N m^2).

    `calibrate_bending` finds `ei`; steps 1-5 and 7-8 of the module docstring are here.
    """
    n_seg, n_blocks = int(n_seg), int(n_blocks)
    if not MIN_SEGMENTS <= n_seg <= MAX_SEGMENTS:
        raise ValueError(f"segments = {n_seg} must lie within {MIN_SEGMENTS} .. {MAX_SEGMENTS}")
    if not 1 <= n_blocks <= 20:
        raise ValueError(f"blocks = {n_blocks} must lie within 1 .. 20 (tread blocks per segment)")
    f = lambda name: float(getattr(tp, name))  # noqa: E731
    h = tread.height
    tread_width = tread.width
    R = f("r_free") - h
    dphi = 2.0 * math.pi / n_seg
    ds = R * dphi
    l0 = 2.0 * R * math.sin(dphi / 2.0)
    m_belt = f("m_ring") + f("m_tread")
    rhoA = m_belt / (2.0 * math.pi * R)
    q = 0.5 * pressure * tread_width
    T0 = q * R
    EA = EA_OVER_T0 * T0
    i_belt = f("i_ring") + f("m_tread") * f("r_eff") ** 2
    w0 = math.sqrt(f("k_theta") / i_belt)
    w1 = math.sqrt(f("k_x") / m_belt)
    k_t = rhoA * w0**2
    k_r = _solve_k_r(w1, R, rhoA, k_t, EA, ei, T0)
    tau_r = f("c_x") / f("k_x")
    tau_t = f("c_theta") / f("k_theta")
    block_area = 2.0 * math.pi * R * tread_width / (n_seg * n_blocks)  # seed 002's Delta A
    k_block = tread_block_stiffness(tread, block_area)
    tau_block = f("c_contact") / f("k_contact")
    kr_node, kt_node = k_r * ds, k_t * ds
    return FlexRingParams(
        n_seg=n_seg, n_blocks=n_blocks, r_belt=R, h_tread=h, m_node=m_belt / n_seg,
        m_rim=f("m_rim"), i_rim=f("i_rim"),
        k_r=kr_node, kr_asym=kr_asym, c_r=tau_r * kr_node, k_t=kt_node, c_t=tau_t * kt_node,
        k_ext=EA / l0, c_ext=TAU_BELT * EA / l0,
        # discrete equilibrium of the regular polygon: 2 T sin(dphi/2) = q R sin(dphi)
        tension0=q * R * math.cos(dphi / 2.0),
        k_bend=ei / l0, c_bend=TAU_BELT * ei / l0,
        q_press=q, k_block=k_block, c_block=tau_block * k_block,
        kt_block=k_block / 3.0, ct_block=tau_block * k_block / 3.0,
        mu0=f("mu"), p_ref=pressure, block_area=block_area,
        r_free=f("r_free"), tread_width=tread_width,
    )


def target_frequencies(tp: TyreParams) -> dict:
    """The rigid ring values the flexible ring matches (Hz): n = 0 rotation, n = 1 translation."""
    m_belt = float(tp.m_ring + tp.m_tread)
    i_belt = float(tp.i_ring + tp.m_tread * tp.r_eff**2)
    return {"n0_rotation_hz": math.sqrt(float(tp.k_theta) / i_belt) / (2 * math.pi),
            "n1_translation_hz": math.sqrt(float(tp.k_x) / m_belt) / (2 * math.pi)}


def vertical_stiffness(tp: TyreParams) -> float:
    """The rigid ring's static vertical stiffness (N/m): k_z, k_vr and the contact in series."""
    return 1.0 / (1.0 / float(tp.k_z) + 1.0 / float(tp.k_vr) + 1.0 / float(tp.k_contact))
