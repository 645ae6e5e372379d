"""Which RRT10 couplings one cleat test can identify: the Cramer-Rao bound from the Jacobian.

    .venv/bin/python experiments/identifiability.py [--out out/identifiability]

At frey_ps2 (fixed axle, default cleat, 10 km/h, 5778 N, 0.5 s, 2 kHz), with white noise
of sigma = 1 % of each channel's peak-to-peak range (as the recovery test), the
least-squares estimate of ln(theta) from the Fx and Fz traces has covariance
C = (J^T W J)^-1, J = d(trace)/d ln(theta) (forward-mode autodiff through the
simulation), W = diag(1/sigma^2). sqrt(C_ii) is the smallest achievable relative
standard error of parameter i; the eigenvectors of J^T W J with the smallest
eigenvalues name the combinations the test cannot see.
"""

import argparse
import json
import os

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

import jaxtyre  # noqa: F401
from jaxtyre.params import COUPLING_NAMES
from jaxtyre.scenario import Scenario, build
from jaxtyre.simulate import Solver, make_simulator


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="out/identifiability")
    ap.add_argument("--noise", type=float, default=0.01)
    a = ap.parse_args()
    b = build(Scenario())
    run = make_simulator(b.rig, b.cfg, 0.5, 2000.0, Solver(dt=b.dt), adjoint=diffrax.ForwardMode(), t_start=b.t_start)
    p0 = b.params

    def traces(log_factors):
        p = p0.replace(**{n: getattr(p0, n) * jnp.exp(log_factors[i]) for i, n in enumerate(COUPLING_NAMES)})
        tr = run(p, None, b.road)
        return jnp.concatenate([tr.Fx, tr.Fz])

    z = jnp.zeros(len(COUPLING_NAMES))
    y = np.asarray(traces(z))
    jac = np.asarray(jax.jit(jax.jacfwd(traces))(z))
    n = y.size // 2
    sigma = np.concatenate([np.full(n, a.noise * np.ptp(y[:n])), np.full(n, a.noise * np.ptp(y[n:]))])
    jw = jac / sigma[:, None]
    fisher = jw.T @ jw
    cov = np.linalg.inv(fisher)
    se = np.sqrt(np.diag(cov))
    corr = cov / np.outer(se, se)
    lam, vec = np.linalg.eigh(fisher)
    rows = sorted(zip(COUPLING_NAMES, se), key=lambda r: r[1])
    print(f"Cramer-Rao relative standard error of each coupling from one cleat test, {100 * a.noise:g} % noise:")
    for name, s in rows:
        print(f"  {name:8s} {100 * s:8.2f} %")
    print("weakest directions (eigenvalues of the Fisher matrix, smallest first):")
    weak = []
    for k in range(3):
        v = vec[:, k]
        top = sorted(zip(COUPLING_NAMES, v), key=lambda r: -abs(r[1]))[:4]
        weak.append({"eigenvalue": float(lam[k]), "std_of_combination": float(1 / np.sqrt(lam[k])),
                     "combination": {nm: float(c) for nm, c in top}})
        print(f"  1/sqrt(lambda) = {1 / np.sqrt(lam[k]):.3g}:  " + " ".join(f"{c:+.2f} ln {nm}" for nm, c in top))
    strongest_corr = sorted(((COUPLING_NAMES[i], COUPLING_NAMES[j], corr[i, j]) for i in range(10) for j in range(i)),
                            key=lambda r: -abs(r[2]))[:5]
    print("largest correlations:", ", ".join(f"{i}/{j} {c:+.3f}" for i, j, c in strongest_corr))
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, "identifiability.json"), "w") as fh:
        json.dump({"noise": a.noise, "relative_standard_error": dict(rows), "weak_directions": weak,
                   "largest_correlations": [[i, j, float(c)] for i, j, c in strongest_corr]}, fh, indent=2)


if __name__ == "__main__":
    main()
