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
($\tfrac12 m |v|^2$ per coordinate, from the eigenvector's velocity components).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from .models.rigid_ring import ROTATION, Couplings
from .params import TyreParams
from .rigs import FixedAxle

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
    rig = FixedAxle(0.0, load if condition == "loaded" else 1.0, 0.0)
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


def modes(p: TyreParams, cfg: Couplings, condition: str, load: float = 0.0) -> list[dict]:
    """The modes of one condition, sorted by frequency (see the module docstring)."""
    a0, names = linearise(p.replace(**{n: 0.0 for n in DAMPERS}), cfg, condition, load)
    a, _ = linearise(p, cfg, condition, load)
    lam, vec = np.linalg.eig(a0)
    lam_t, vec_t = np.linalg.eig(a0.T)  # left eigenvectors: w^H = u^T
    out = []
    for k in np.argsort(np.abs(lam)):
        if lam[k].imag <= 1e-6 * max(1.0, abs(lam[k])):
            continue  # real eigenvalue, or the lower half of a pair
        v = vec[:, k]
        u = vec_t[:, int(np.argmin(np.abs(lam_t - lam[k])))]
        d_lam = (u @ (a - a0) @ v) / (u @ v)
        energy = {}
        for i, n in enumerate(names):
            if n in _CARRIERS:
                label, mass = _CARRIERS[n]
                energy[label] = energy.get(label, 0.0) + float(getattr(p, mass)) * abs(v[i]) ** 2
        total = sum(energy.values()) or 1.0
        share = {lbl: e / total for lbl, e in sorted(energy.items(), key=lambda kv: -kv[1])}
        wn = abs(lam[k])
        out.append({
            "name": next(iter(share)),
            "frequency_hz": float(wn / (2 * np.pi)),
            "damping_ratio": float(-d_lam.real / wn),
            "energy_share": {lbl: round(s, 4) for lbl, s in share.items() if s > 1e-4},
        })
    return out


def find(mode_list: list[dict], label_part: str) -> dict:
    """The lowest mode whose dominant motion contains `label_part`."""
    for m in mode_list:
        if label_part in m["name"]:
            return m
    raise KeyError(label_part)
