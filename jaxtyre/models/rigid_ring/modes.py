r"""Modal frequencies of the linearised tyre (Jacobian by `jax.jacfwd`).

The state equation $\dot y = f(y)$ is linearised at an equilibrium, $A = \partial f/\partial y$,
once with every damper removed ($A_0$) and once as it is ($A$). Each imaginary pair
$\pm i\omega_k$ of $A_0$ is a mode with natural frequency $\omega_k / 2\pi$ (Hz, the
MF-Swift convention: FREQ_LONG is $\sqrt{c/m}/2\pi$). Its damping ratio is the first-order
perturbation of that eigenvalue by the dampers,
$\zeta_k = -\mathrm{Re}\,\frac{w_k^H (A - A_0) v_k}{w_k^H v_k} / \omega_k$ with $v_k, w_k$ the right
and left eigenvectors (exact to first order in the damping; heavily damped modes such as
the tread's are approximate). Real eigenvalues (the first-order bristle state, rigid-body
drift) are not modes and are left out.

Two conditions:

- `unloaded`: the tyre on a clamped rim, not touching the road. This is the MF-Swift
  convention of FREQ_LONG (in-plane translational belt mode) and FREQ_WINDUP (rotational).
- `loaded`: the fixed-axle rig at the static load on a flat road, rim free to spin.

A mode is named after the motion that carries most of its kinetic energy
($\tfrac12 m |v|^2$ per coordinate, from the eigenvector's velocity components). A rotation
mode in which both the rim and the ring turn (each at least `ROTATION_SHARE` of the energy:
the loaded condition, rim free) is named by how they turn, from the eigenvector's rim and ring
angular velocities: `ROTATION_IN_PHASE` (the same sense; the lower of the pair: the wheel
turning against the road), `ROTATION_COUNTER_PHASE` (opposite senses: the ring winding up
against the rim) or, with the rotation rigid (RRT8, RRT7), `ROTATION_ONE_BODY`. The labels
of a condition are unique: a name left twice (no built-in tyre has one) gets ` #2`, ` #3`
by frequency. `energy_share` keeps the carriers' names.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from .equations import ROTATION, Couplings
from .params import TyreParams
from .rigs import FixedAxle

#: N: the "unloaded" modes linearise about the static state at this load with the road then
#: taken away (the springs are linear; only the loaded radius, the moment arm, depends on it)
UNLOADED_REFERENCE_LOAD = 1.0

# Kinetic-energy carriers: state field -> (label, mass attribute).
_CARRIERS = {
    "vdx": ("belt fore-aft (ring x)", "m_ring"),
    "vz_b": ("belt vertical (ring z)", "m_ring"),
    "w_b": ("belt windup (ring rotation)", "i_ring"),
    "w_r": ("rim rotation", "i_rim"),
    "v_t": ("tread fore-aft", "m_tread"),
    "vz_t": ("tread vertical", "m_tread"),
}


class _Flat(eqx.Module):
    height: float = 0.0

    def __call__(self, x):
        z = jnp.zeros_like(x)
        return z + self.height, z, z


def _field_names(state) -> list[str]:
    """Names of the flattened state's entries, in ravel_pytree order."""
    names = []
    for group in state:
        names.extend(group._fields)
    return names


def linearise(p: TyreParams, cfg: Couplings, condition: str, load: float = 0.0):
    """State matrix `A`, state names and the equilibrium for one condition."""
    p = cfg.apply(p)
    rig = FixedAxle(0.0, load if condition == "loaded" else UNLOADED_REFERENCE_LOAD, 0.0)
    y0, setup = rig.initial(p)
    road = _Flat()
    if condition == "unloaded":
        # lift the rim 1 m above the road: no contact, the system is linear about any point
        road = _Flat(height=-1.0)
    elif condition != "loaded":
        raise ValueError(f"condition '{condition}' is unknown: choose unloaded or loaded")
    flat, unravel = ravel_pytree(y0)

    def f(v):
        dy, _ = rig.rhs(0.0, unravel(v), p, cfg, road, setup)
        return ravel_pytree(dy)[0]

    a = jax.jacfwd(f)(flat)
    names = _field_names(y0)
    keep = [i for i, n in enumerate(names) if n not in ("z_r", "vz_r", "z_s", "vz_s")]
    clamp = set()
    if condition == "unloaded":
        clamp.add("w_r")  # clamped rim
        if ROTATION in cfg.rigid:
            clamp.add("w_b")  # the ring rotates with the clamped rim
    keep = [i for i in keep if names[i] not in clamp]
    a = np.asarray(a)[np.ix_(keep, keep)]
    return a, [names[i] for i in keep]


DAMPERS = ("c_x", "c_z", "c_theta", "c_vr", "c_cr", "c_contact")

#: Eigenvalues whose moduli agree to this relative tolerance form one degenerate cluster.
DEGENERATE_RTOL = 1e-6
#: Energy shares closer than this are a tie, broken by the order of `_CARRIERS`.
_SHARE_TIE = 1e-9

#: A rotation mode's labels when the rim and the ring both turn (see the module docstring; no
#: comma: they are cells of modal_sensitivity.csv).
ROTATION_IN_PHASE = "rim and ring rotation (in phase)"
ROTATION_COUNTER_PHASE = "rim and ring rotation (counter-phase: windup)"
ROTATION_ONE_BODY = "rim and ring rotation (one body)"
#: The least energy share of each of the rim and the ring for a mode to be named by both.
ROTATION_SHARE = 0.05


def _label(share: dict, vj: np.ndarray, names, cfg: Couplings) -> str:
    """The name of a mode: its dominant carrier, or how the rim and the ring turn (module docstring)."""
    carrier = next(iter(share))
    rim, ring = _CARRIERS["w_r"][0], _CARRIERS["w_b"][0]
    if carrier not in (rim, ring) or "w_r" not in names or "w_b" not in names:
        return carrier
    if min(share.get(rim, 0.0), share.get(ring, 0.0)) < ROTATION_SHARE:
        return carrier
    if ROTATION in cfg.rigid:
        return ROTATION_ONE_BODY
    c = vj[names.index("w_r")] * np.conj(vj[names.index("w_b")])  # undamped: a real ratio, phase 0 or 180 deg
    return ROTATION_IN_PHASE if c.real > 0 else ROTATION_COUNTER_PHASE


def _energy_forms(names, p):
    """Per-carrier diagonal kinetic-energy weights over the state entries: label -> vector."""
    forms = {}
    for i, n in enumerate(names):
        if n in _CARRIERS:
            label, mass = _CARRIERS[n]
            forms.setdefault(label, np.zeros(len(names)))[i] = float(getattr(p, mass))
    return forms


def _aligned_basis(v: np.ndarray, forms: dict) -> tuple[np.ndarray, list[str]]:
    r"""A basis of the span of `v` (n x m, eigenvectors of one degenerate eigenvalue) chosen by a rule.

    Any basis of a degenerate eigenspace is as valid as any other, so `np.linalg.eig`
    returns one that depends on rounding. This picks, one vector at a time, the vector of
    the subspace that puts the largest share of its kinetic energy $T = \sum_i m_i |v_i|^2$
    on one carrier (the carrier whose best share is largest; ties by the fixed carrier
    order), then continues in the T-orthogonal complement. For a subspace spanned by two
    pure motions (the TNO tyre's belt x and z at 76.63 Hz) it returns exactly those two.
    Returns the basis (n x m) and the carrier each vector was aligned with.
    """
    labels = list(forms)
    d_tot = sum(forms.values())
    t = (v.conj().T * d_tot) @ v  # m x m Hermitian kinetic-energy form
    t = 0.5 * (t + t.conj().T)
    ell = np.linalg.cholesky(t)
    whiten = np.linalg.inv(ell).conj().T  # v @ whiten has a T-orthonormal basis
    w = v @ whiten
    parts = {lbl: (w.conj().T * forms[lbl]) @ w for lbl in labels}
    basis = np.eye(v.shape[1], dtype=complex)  # remaining subspace, orthonormal, in whitened coordinates
    out, chosen = [], []
    while basis.shape[1]:
        best = None
        for lbl in labels:
            h = basis.conj().T @ parts[lbl] @ basis
            s, y = np.linalg.eigh(0.5 * (h + h.conj().T))
            if best is None or s[-1] > best[0] + _SHARE_TIE:
                best = (s[-1], lbl, y[:, -1])
        _, lbl, y = best
        out.append(w @ (basis @ y))
        chosen.append(lbl)
        # the orthogonal complement of y within the remaining subspace
        q, _ = np.linalg.qr(np.column_stack([y, np.eye(len(y))]))
        basis = basis @ q[:, 1:len(y)]
    return np.column_stack(out), chosen


def modes(p: TyreParams, cfg: Couplings, condition: str, load: float = 0.0) -> list[dict]:
    r"""The modes of one condition, sorted by frequency (see the module docstring).

    Degenerate modes (eigenvalue moduli equal to `DEGENERATE_RTOL`) get a basis chosen
    by a rule ([`_aligned_basis`][]) and all report the cluster's mean frequency; the
    damping of each is the diagonal entry of the dampers' perturbation in that basis,
    $\delta\lambda_k = w_k^T (A - A_0) v_k$ with $w_k$ the dual left basis ($W^T V = I$).
    The list is ordered by frequency, then by the fixed carrier order, so it does not
    depend on rounding.
    """
    a0, names = linearise(p.replace(**{n: 0.0 for n in DAMPERS}), cfg, condition, load)
    a, _ = linearise(p, cfg, condition, load)
    if not (np.all(np.isfinite(a0)) and np.all(np.isfinite(a))):
        raise ValueError(f"load = {load:g} N: the tyre linearised at this load ({condition}) has infinite or NaN "
                         f"entries, so it has no modes (a very light load or extreme parameters)")
    lam, vec = np.linalg.eig(a0)
    lam_t, vec_t = np.linalg.eig(a0.T)  # left eigenvectors: w^H = u^T
    forms = _energy_forms(names, p)
    order = {lbl: i for i, (lbl, _) in enumerate(_CARRIERS.values())}
    upper = [k for k in np.argsort(np.abs(lam), kind="stable")
             if lam[k].imag > 1e-6 * max(1.0, abs(lam[k]))]  # real eigenvalues and lower halves are not modes
    clusters = []
    for k in upper:
        if clusters and abs(abs(lam[k]) - abs(lam[clusters[-1][0]])) <= DEGENERATE_RTOL * abs(lam[k]):
            clusters[-1].append(k)
        else:
            clusters.append([k])
    out = []
    for ks in clusters:
        v = vec[:, ks]
        used = set()
        left = []
        for k in ks:  # the left eigenvectors of the same eigenvalues
            j = min((j for j in range(len(lam_t)) if j not in used), key=lambda j: abs(lam_t[j] - lam[k]))
            used.add(j)
            left.append(vec_t[:, j])
        u = np.column_stack(left)
        if len(ks) > 1:
            v, _ = _aligned_basis(v, forms)
        w = u @ np.linalg.inv(v.T @ u)  # dual basis: w^T v = I
        d_lam = np.einsum("ik,ij,jk->k", w, a - a0, v)
        wn = float(np.mean(np.abs(lam[ks])))
        for j in range(len(ks)):
            vj = v[:, j]
            energy = {lbl: float(np.sum(d * np.abs(vj) ** 2)) for lbl, d in forms.items()}
            total = sum(energy.values()) or 1.0
            share = {lbl: e / total for lbl, e in sorted(energy.items(), key=lambda kv: (-kv[1], order[kv[0]]))}
            out.append(({
                "name": _label(share, vj, names, cfg),
                "frequency_hz": wn / (2 * np.pi),
                "damping_ratio": float(-d_lam[j].real / wn),
                "energy_share": {lbl: round(s, 4) for lbl, s in share.items() if s > 1e-4},
            }, order[next(iter(share))]))
    out = [m for m, _ in sorted(out, key=lambda mc: (mc[0]["frequency_hz"], mc[1]))]
    count: dict = {}
    for m in out:  # unique names: a name left twice gets " #2", " #3" (module docstring)
        count[m["name"]] = count.get(m["name"], 0) + 1
        if count[m["name"]] > 1:
            m["name"] = f"{m['name']} #{count[m['name']]}"
    return out


def find(mode_list: list[dict], label_part: str) -> dict:
    """The lowest mode whose dominant motion contains `label_part`."""
    for m in mode_list:
        if label_part in m["name"]:
            return m
    raise KeyError(label_part)
