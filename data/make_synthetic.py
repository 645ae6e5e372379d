"""Make the synthetic cleat test that `make demo` identifies RRT10 against.

Truth: frey_ps2 (reference/tyres.md) with its ten couplings scaled by the factors in
TRUTH_FACTORS (a documented, arbitrary draw: the fit starts from frey_ps2 itself, so it
must find them). Test: fixed axle, default 9.5 x 19 mm cleat, 10 km/h, 5778 N, 0.5 s,
2000 Hz. Noise: Gaussian, sigma = 1 % of each channel's peak-to-peak range, seed 2026.

Run: .venv/bin/python data/make_synthetic.py   (writes data/synthetic_cleat_10kmh.csv)
"""

import os
import sys

import numpy as np

import jaxtyre.cpu  # noqa: E402

jaxtyre.cpu.configure()  # the command line's settings (jaxtyre/cpu.py), before JAX starts

import jaxtyre  # noqa: F401
from jaxtyre.scenario import Scenario
from jaxtyre.simulate import simulate

TRUTH_FACTORS = {"k_x": 1.25, "c_x": 0.8, "k_z": 0.85, "c_z": 1.3, "k_theta": 1.2, "c_theta": 0.75,
                 "k_vr": 1.15, "c_vr": 0.8, "k_cr": 0.8, "c_cr": 1.25}
NOISE = 0.01
SEED = 2026
HERE = os.path.dirname(os.path.abspath(__file__))


def truth_params_file(path):
    from jaxtyre.models.rigid_ring.tyres import tyre

    base = tyre("frey_ps2", 5778.0)
    with open(path, "w") as fh:
        fh.write("# synthetic truth: frey_ps2 couplings x TRUTH_FACTORS (data/make_synthetic.py)\n")
        for n, f in TRUTH_FACTORS.items():
            fh.write(f"{n} = {float(getattr(base, n)) * f!r}\n")


def make(out_csv, params_toml, noise=NOISE, seed=SEED):
    truth_params_file(params_toml)
    scn = Scenario(model="rrt10", tyre="frey_ps2", rig="fixed-axle", road="cleat", speed_kmh=10.0,
                   load=5778.0, duration=0.5, params_file=params_toml)
    cols, summary, _ = simulate(scn)
    rng = np.random.default_rng(seed)
    fx = cols["Fx_N"] + noise * np.ptp(cols["Fx_N"]) * rng.standard_normal(cols["Fx_N"].shape)
    fz = cols["Fz_N"] + noise * np.ptp(cols["Fz_N"]) * rng.standard_normal(cols["Fz_N"].shape)
    with open(out_csv, "w") as fh:
        fh.write("# synthetic cleat test made by data/make_synthetic.py (jaxtyre simulate --model rrt10 --tyre frey_ps2 "
                 f"--rig fixed-axle --road cleat --speed 10 --load 5778 --duration 0.5 --params {os.path.basename(params_toml)})\n")
        fh.write(f"# plus Gaussian noise sigma = {noise:g} x peak-to-peak of each channel, numpy seed {seed}\n")
        fh.write("t_s,x_m,Fx_N,Fz_N,Fx_clean_N,Fz_clean_N\n")
        rows = np.column_stack([cols["t_s"], cols["x_m"], fx, fz, cols["Fx_N"], cols["Fz_N"]])
        for r in rows:
            fh.write(",".join(repr(float(v)) for v in r) + "\n")
    return summary


if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(HERE, "synthetic_cleat_10kmh.csv")
    make(out, os.path.join(os.path.dirname(os.path.abspath(out)), "synthetic_truth.toml"))
    print("wrote", out)
