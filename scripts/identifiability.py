"""What one cleat test can identify: the Cramer-Rao bound of the couplings and the cams.

    .venv/bin/python scripts/identifiability.py [--noise 0.01] [--free k_x,...,ellips_shift]
                                                    [--out out/identifiability]

At frey_ps2 (fixed axle, default cleat, 10 km/h, 5778 N, 0.5 s, 2 kHz), with white noise
of sigma = 1 % of each channel's peak-to-peak range (as the recovery test), the
least-squares estimate of ln(theta) from the Fx and Fz traces has covariance
C = (J^T W J)^-1, J = d(trace)/d ln(theta) (forward-mode autodiff through the
simulation), W = diag(1/sigma^2). sqrt(C_ii) is the smallest achievable relative
standard error of parameter i; the eigenvectors of J^T W J with the smallest
eigenvalues name the combinations the test cannot see.

Two parameter sets, one Jacobian each:

* `couplings`: the ten couplings, the cams fixed lengths (a_e, b_e, c_e, l_s, a_half of
  the tyre): the setting of `scripts/recovery.py` with its default `--free`.
* `with_geometry`: `--free` (default the ten couplings and the four cam ratios
  ellips_length, ellips_height, ellips_order, ellips_shift) in the dimensionless form a fit
  with free geometry uses (`models.rigid_ring_ratios.apply_ratios` at the test's load,
  inside the differentiated function: the contact half length a = q_ra2 rho follows the
  static deflection rho, so k_z moves the cam spacing l_s = ellips_shift a as well). Its
  sub-block of the ten couplings alone (the geometry known in that form) is reported too.
"""

import argparse
import json
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxtyre.cpu  # noqa: E402

jaxtyre.cpu.configure()  # the command line's settings (jaxtyre/cpu.py), before JAX starts

import jaxtyre  # noqa: F401
from jaxtyre.fit import build_for_fit
from jaxtyre.models.rigid_ring.ratios import RATIO_NAMES, apply_ratios, tyre_ratios
from jaxtyre.models.rigid_ring.params import COUPLING_NAMES
from jaxtyre.scenario import Scenario
from jaxtyre.models import build

CAM_RATIOS = ("ellips_length", "ellips_height", "ellips_order", "ellips_shift")


def jacobian(names, ratios_form: bool):
    """(clean trace [Fx; Fz], d trace / d ln theta) at frey_ps2 for the parameters `names`."""
    scn = Scenario()
    b = build_for_fit(scn, names) if ratios_form else build(scn)
    p0 = b.params
    r0 = tyre_ratios(b.scenario, p0) if ratios_form else {}
    theta0 = {n: float(r0[n]) if n in RATIO_NAMES else float(getattr(p0, n)) for n in names}
    load = float(b.scenario.load)

    def traces(z):
        vals = {n: theta0[n] * jnp.exp(z[i]) for i, n in enumerate(names)}
        p = p0.replace(**{n: v for n, v in vals.items() if n not in RATIO_NAMES})
        if ratios_form:
            p = apply_ratios(p, load, {**r0, **{n: v for n, v in vals.items() if n in RATIO_NAMES}})
        tr = b(p, mode="forward")
        return jnp.concatenate([tr.Fx, tr.Fz])

    z = jnp.zeros(len(names))
    t0 = time.perf_counter()
    y, jac = jax.jit(lambda z: (traces(z), jax.jacfwd(traces)(z)))(z)
    return np.asarray(y), np.asarray(jac), theta0, time.perf_counter() - t0


def bound(names, y, jac, noise):
    n = y.size // 2
    sigma = np.concatenate([np.full(n, noise * np.ptp(y[:n])), np.full(n, noise * np.ptp(y[n:]))])
    jw = jac / sigma[:, None]
    fisher = jw.T @ jw
    return fisher


def report(title, names, fisher, n_weak=4):
    cov = np.linalg.inv(fisher)
    se = np.sqrt(np.diag(cov))
    corr = cov / np.outer(se, se)
    lam, vec = np.linalg.eigh(fisher)
    print(f"{title}: Cramer-Rao relative standard error (sqrt C_ii of ln theta):")
    for name, s in sorted(zip(names, se), key=lambda r: r[1]):
        print(f"  {name:14s} {100 * s:9.3f} %")
    print("  weakest directions (eigenvalues of the Fisher matrix, smallest first):")
    weak = []
    for k in range(min(n_weak, len(names))):
        v = vec[:, k] * np.sign(vec[np.argmax(np.abs(vec[:, k])), k])
        top = sorted(zip(names, v), key=lambda r: -abs(r[1]))[:5]
        weak.append({"eigenvalue": float(lam[k]), "std_of_combination": float(1 / np.sqrt(lam[k])),
                     "combination": {nm: float(c) for nm, c in top},
                     "full_vector": {nm: float(c) for nm, c in zip(names, v)}})
        print(f"    1/sqrt(lambda) = {1 / np.sqrt(lam[k]):.3g}:  " + " ".join(f"{c:+.2f} ln {nm}" for nm, c in top))
    m = len(names)
    strongest = sorted(((names[i], names[j], corr[i, j]) for i in range(m) for j in range(i)),
                       key=lambda r: -abs(r[2]))[:6]
    print("  largest correlations:", ", ".join(f"{i}/{j} {c:+.3f}" for i, j, c in strongest))
    return {"relative_standard_error": {n: float(s) for n, s in zip(names, se)}, "weak_directions": weak,
            "largest_correlations": [[i, j, float(c)] for i, j, c in strongest],
            "fisher_condition_number": float(lam[-1] / lam[0])}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="out/identifiability")
    ap.add_argument("--noise", type=float, default=0.01)
    ap.add_argument("--free", default=",".join(COUPLING_NAMES + CAM_RATIOS),
                    help="parameters of the with-geometry bound, comma-separated (ratios: ellips_*, q_ra*)")
    a = ap.parse_args()
    free = tuple(s.strip() for s in a.free.split(",") if s.strip())
    out = {"noise": a.noise, "scenario": "frey_ps2, fixed axle, default cleat, 10 km/h, 5778 N, 0.5 s, 2 kHz"}

    y, jac, theta0, wall = jacobian(COUPLING_NAMES, False)
    print(f"couplings, fixed cam lengths ({wall:.1f} s, {y.size // 2} samples per channel)")
    out["couplings"] = report("couplings (fixed cam lengths)", COUPLING_NAMES, bound(COUPLING_NAMES, y, jac, a.noise))
    out["couplings"]["at"] = theta0

    y, jac, theta0, wall = jacobian(free, True)
    print(f"\n{', '.join(free)} in ratio form ({wall:.1f} s)")
    fisher = bound(free, y, jac, a.noise)
    out["with_geometry"] = report("with the geometry", free, fisher)
    out["with_geometry"]["at"] = theta0
    idx = [i for i, n in enumerate(free) if n not in RATIO_NAMES]
    if len(idx) < len(free):
        sub = [free[i] for i in idx]
        print()
        out["couplings_ratio_form_geometry_known"] = report("couplings, geometry ratios known", sub,
                                                            fisher[np.ix_(idx, idx)])
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, "identifiability.json"), "w") as fh:
        json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
