r"""The flexible ring's steady longitudinal slip stiffness, against the rigid ring's `c_fk`.

A slip-controlled rig (issue 14, item 1): the rim moves forward at V on a fixed axle and
turns at a prescribed spin (`RigSpec(spin_prescribed=True)`). Per tyre and discretisation:

1. **Free rolling** (rim spin free) for `--free-s` seconds from the steady-rolling start:
   the flexible ring's own free-rolling spin $\Omega_0$ (the rim angle's slope over the last
   half), its effective rolling radius $R_e = V / \Omega_0$, and its rolling resistance
   $F_x(\kappa = 0)$.
2. **Prescribed spins** $\Omega = (1 + \kappa)\,\Omega_0$ from the steady-rolling start at that
   spin (the block tips unsheared: a slip step at t = 0), all slips in one `vmap`: the steady
   $F_x$ is the mean over the last `TAIL` of the run; $C_{F\kappa}$ is the least-squares
   slope through $|\kappa| \le 0.01$; $\kappa = 0.02, 0.05$ show the saturation.
3. **Relaxation**: $\Delta F_x(t) = F_x(\kappa, t) - F_x(0, t)$ (which removes the start's own
   transient) for $\kappa = \pm 0.005$; the distance travelled until it first reaches 63 % of
   its steady value.

Closed forms it is compared with (brush theory, `c_px` the blocks' tangential stiffness per
unit length, `kt_block` over the block pitch $2\pi R / (N n_b)$, $2a$ the static contact length):

- rigid carcass: $C_{F\kappa} = 2 c_{px} a^2$;
- carcass of a belt with membrane stiffness $EA$ (tension changes by $\pm F_x/2$ at the patch's
  edges, the strain in the patch changes the belt's speed there):
  $s' = \kappa - t/EA$, $t' = -c_{px} s$, $t(0) = F_x/2$ gives
  $C_{F\kappa} = 2\,EA \tanh^2(\lambda a)$, $\lambda = \sqrt{c_{px}/EA}$ (-> $2 c_{px} a^2$ as $EA \to \infty$).

Variants on frey_ps2 (`--variants`) isolate the causes: friction x 100 (no sliding: the
elastic limit), EA x 10 (a stiffer belt: towards the rigid carcass), and a halved step.

Run: `nice -n 10 .venv/bin/python scripts/flexring_slip.py` (writes
`docs/results/flexring_slip.md` and `.json`; `--quick` for a smoke run).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxtyre.cpu  # noqa: E402

jaxtyre.cpu.configure()  # the command line's settings (jaxtyre/cpu.py), before JAX starts

from jaxtyre.models.flexring.scenario import build_flex  # noqa: E402
from jaxtyre.models.flexring.integrator import make_flex_simulator, rolling_start, stable_step  # noqa: E402
from jaxtyre.models.flexring.equations import RIM_THETA, RIM_X  # noqa: E402
from jaxtyre.models.flexring.static import contact_length, longest_step, static_solve  # noqa: E402
from jaxtyre.models.rigid_ring.equations import relaxation_length  # noqa: E402
from jaxtyre.scenario import Scenario  # noqa: E402
from jaxtyre.models.rigid_ring.tyres import tyre  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "results"
SAMPLE_RATE = 2000.0  # Hz
TAIL = 0.3  # of a run: the steady window
SMALL = 0.01  # |kappa| <= SMALL: the linear fit
KAPPAS = (-0.05, -0.02, -0.01, -0.005, 0.0, 0.005, 0.01, 0.02, 0.05)
RELAX = (-0.005, 0.005)
RELAX_LEVEL = 1.0 - math.exp(-1.0)


def brush_rigid(c_px, a):
    return 2.0 * c_px * a * a


def brush_belt(c_px, a, ea):
    lam = math.sqrt(c_px / ea)
    return 2.0 * ea * math.tanh(lam * a) ** 2


def setup(tyre_name, load, segments, speed_kmh, duration, dt_factor=1.0, change=None):
    """Params, road, static start, step for a flat-road fixed-axle rig (`change`: params overrides)."""
    scn = Scenario(model="flexring", tyre=tyre_name, road="flat", speed_kmh=speed_kmh, load=load,
                   duration=duration, t_obstacle=0.0, sample_rate=SAMPLE_RATE, segments=segments)
    b = build_flex(scn)
    p, road, rig, q0 = b["params"], b["road"], b["rig"], b["q0"]
    limit = b["dt_limit"]
    if change:
        p = p.replace(**{k: getattr(p, k) * f for k, f in change.items()})
        q0, _ = static_solve(p, road, load, x_r=float(q0[RIM_X]), spin=scn.speed / p.r_belt)
        limit, _ = longest_step(p, road, q0)
    dt = stable_step(limit, SAMPLE_RATE) * dt_factor
    return {"scn": scn, "p": p, "road": road, "rig": rig, "q0": q0, "dt": dt, "limit": limit,
            "contact_length_m": float(contact_length(p, road, q0))}


def free_rolling(s, duration):
    """Omega_0 (rad/s) and the rolling resistance Fx (N) of the free-rolling ring."""
    p, V = s["p"], s["scn"].speed
    sim = make_flex_simulator(p, s["rig"], duration, SAMPLE_RATE, s["dt"], return_states=True)
    qd0 = rolling_start(p, s["q0"], V, V / p.r_belt)
    outs, qs = jax.jit(sim)(p, s["road"], s["q0"], qd0)
    t = np.arange(len(outs.Fx)) / SAMPLE_RATE
    th = np.asarray(qs)[:, RIM_THETA]
    late = t >= 0.5 * duration
    omega0 = float(np.polyfit(t[late], th[late], 1)[0])
    fx = np.asarray(outs.Fx)
    return {"omega0_rad_s": omega0, "r_e_m": V / omega0, "fx_rr_N": float(np.mean(fx[late])),
            "fz_N": float(np.mean(np.asarray(outs.Fz)[late])), "dt_s": sim.dt}


def prescribed(s, omega0, kappas, duration):
    """Fx(t) (N) for each slip ratio, the rim's spin held at (1 + kappa) Omega_0."""
    p, V = s["p"], s["scn"].speed
    rig = s["rig"]._replace(spin_prescribed=True)
    sim = make_flex_simulator(p, rig, duration, SAMPLE_RATE, s["dt"])
    spins = jnp.asarray([(1.0 + k) * omega0 for k in kappas])
    qd0s = jax.vmap(lambda w: rolling_start(p, s["q0"], V, w))(spins)
    def one(qd0):
        o = sim(p, s["road"], s["q0"], qd0)[0]
        return o.Fx, o.Fz

    fx, fz = jax.jit(jax.vmap(one))(qd0s)
    return np.asarray(fx), np.asarray(fz)


def steady(fx):
    n = fx.shape[-1]
    return np.mean(fx[..., int((1.0 - TAIL) * n):], axis=-1)


def fit(kappas, f):
    k, f = np.asarray(kappas), np.asarray(f)
    m = np.abs(k) <= SMALL + 1e-12
    c, f0 = np.polyfit(k[m], f[m], 1)
    return float(c), float(f0)


def relaxation_distance(dfx, speed):
    """Distance (m) travelled until dFx first reaches RELAX_LEVEL of its steady value (linear interpolation)."""
    target = RELAX_LEVEL * steady(dfx)
    r = dfx / target
    i = int(np.argmax(r >= 1.0))
    if r[i] < 1.0:
        return float("nan")
    t0 = (i - 1 + (1.0 - r[i - 1]) / (r[i] - r[i - 1])) / SAMPLE_RATE if i > 0 else 0.0
    return float(speed * t0)


def case(tyre_name, load, segments, speed_kmh, free_s, slip_s, kappas, dt_factor=1.0, change=None, label=None):
    t0 = time.perf_counter()
    s = setup(tyre_name, load, segments, speed_kmh, max(free_s, slip_s), dt_factor, change)
    p, V = s["p"], s["scn"].speed
    fr = free_rolling(s, free_s)
    fx_t, fz_t = prescribed(s, fr["omega0_rad_s"], kappas, slip_s)
    fx, fz = steady(fx_t), steady(fz_t)
    c_fk, f0 = fit(kappas, fx)
    a = 0.5 * s["contact_length_m"]
    pitch = 2.0 * math.pi * p.r_belt / (p.n_seg * p.n_blocks)
    c_px = float(p.kt_block) / pitch
    ea = float(p.ea)
    relax = {}
    if 0.0 in kappas:
        base = fx_t[list(kappas).index(0.0)]
        for k in RELAX:
            if k in kappas:
                relax[f"{k:+g}"] = relaxation_distance(fx_t[list(kappas).index(k)] - base, V)
    tail = {f"{k:+g}": float(f) for k, f in zip(kappas, fx)}
    sym = {}
    for k in (0.005, 0.01):
        if k in kappas and -k in kappas:
            fp, fm = tail[f"{k:+g}"] - f0, tail[f"{-k:+g}"] - f0
            sym[f"{k:g}"] = {"secant_N": (tail[f"{k:+g}"] - tail[f"{-k:+g}"]) / (2 * k),
                             "asymmetry": (fp + fm) / (fp - fm)}
    sec = {k: sym[k]["secant_N"] for k in sym}
    tangent = 2.0 * sec["0.005"] - sec["0.01"] if len(sec) == 2 else None  # secants fall linearly in |kappa| (sliding)
    out = {
        "label": label or f"{tyre_name} {segments} seg", "tyre": tyre_name, "load_N": load,
        "speed_kmh": speed_kmh, "segments": segments, "blocks": p.n_blocks, "dt_s": fr["dt_s"],
        "dt_limit_s": s["limit"], "change": change or {},
        "free_s": free_s, "slip_s": slip_s, "steady_window_s": TAIL * slip_s,
        "omega0_rad_s": fr["omega0_rad_s"], "r_e_m": fr["r_e_m"], "r_belt_m": float(p.r_belt),
        "r_free_m": float(p.r_free), "fx_free_rolling_N": fr["fx_rr_N"], "fz_N": fr["fz_N"],
        "kappa": list(kappas), "fx_steady_N": [float(f) for f in fx],
        "fz_steady_N": [float(f) for f in fz],
        "c_fk_N": c_fk, "fx_kappa0_fit_N": f0, "symmetry": sym, "c_fk_tangent_N": tangent,
        "contact_length_m": s["contact_length_m"], "kt_block_N_m": float(p.kt_block), "pitch_m": pitch,
        "c_px_N_m2": c_px, "ea_N": ea, "k_t_foundation_N_m2": float(p.k_t) / (float(p.r_belt) * p.dphi),
        "brush_rigid_N": brush_rigid(c_px, a), "brush_belt_N": brush_belt(c_px, a, ea),
        "relaxation_63_m": relax, "wall_s": None,
    }
    out["wall_s"] = time.perf_counter() - t0
    print(f"{out['label']}: C_Fk = {c_fk:.4g} N, R_e = {fr['r_e_m']:.5f} m, Fx_rr = {fr['fx_rr_N']:.1f} N, "
          f"brush {out['brush_rigid_N']:.4g} / belt {out['brush_belt_N']:.4g} N, relax {relax}, "
          f"dt {fr['dt_s']:.3g} s, {out['wall_s']:.0f} s", flush=True)
    return out


def rigid(tyre_name, load):
    tp = tyre(tyre_name, load)
    return {"c_fk_N": float(tp.c_fk), "r_eff_m": float(tp.r_eff), "r_free_m": float(tp.r_free),
            "sigma_kappa_m": float(relaxation_length(tp)), "a_half_m": float(tp.a_half)}


def git_commit():
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "jaxtyre"], cwd=ROOT, capture_output=True,
                               text=True).stdout.strip()
        return sha + (" (with uncommitted changes under jaxtyre/)" if dirty else "")
    except OSError:
        return "unknown"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: 50 segments, short runs, no variants")
    ap.add_argument("--no-variants", action="store_true")
    ap.add_argument("--report-only", action="store_true", help="rewrite the .md from the stored .json")
    ap.add_argument("--free-s", type=float, default=0.6)
    ap.add_argument("--slip-s", type=float, default=1.0)
    args = ap.parse_args()
    if args.report_only:
        (OUT / "flexring_slip.md").write_text(report(json.loads((OUT / "flexring_slip.json").read_text())))
        return
    t0 = time.perf_counter()
    V = 20.0
    cases = []
    if args.quick:
        cases.append(case("frey_ps2", 5778.0, 50, V, 0.3, 0.4, (-0.005, 0.0, 0.005)))
    else:
        F, S = args.free_s, args.slip_s
        cases.append(case("frey_ps2", 5778.0, 100, V, F, S, KAPPAS))
        cases.append(case("frey_ps2", 5778.0, 150, V, F, S, (-0.01, -0.005, 0.0, 0.005, 0.01)))
        cases.append(case("tno_205_60r15", 4000.0, 100, V, F, S, KAPPAS))
        if not args.no_variants:
            small = (-0.01, -0.005, 0.0, 0.005, 0.01)
            cases.append(case("frey_ps2", 5778.0, 100, V, F, S, small, dt_factor=0.5, label="frey_ps2 100 seg, dt / 2"))
            cases.append(case("frey_ps2", 5778.0, 100, V, F, S, (-0.02, -0.01, -0.005, 0.0, 0.005, 0.01, 0.02),
                              change={"mu0": 100.0}, label="frey_ps2 100 seg, mu x 100 (no sliding)"))
            cases.append(case("frey_ps2", 5778.0, 100, V, F, S, small, change={"k_ext": 10.0, "c_ext": 10.0},
                              label="frey_ps2 100 seg, EA x 10"))
    res = {"commit": git_commit(), "command": "nice -n 10 .venv/bin/python scripts/flexring_slip.py"
           + (" --quick" if args.quick else ""),
           "rigid_ring": {"frey_ps2": rigid("frey_ps2", 5778.0), "tno_205_60r15": rigid("tno_205_60r15", 4000.0)},
           "cases": cases, "wall_s": time.perf_counter() - t0}
    if args.quick:
        print(json.dumps(res, indent=1))
        return
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "flexring_slip.json").write_text(json.dumps(res, indent=1) + "\n")
    (OUT / "flexring_slip.md").write_text(report(res))
    print(f"wrote {OUT / 'flexring_slip.md'} ({res['wall_s']:.0f} s)")


def report(res) -> str:
    """The tables of docs/results/flexring_slip.md (the prose is filled in by hand below them)."""
    L = ["# The flexible ring's longitudinal slip stiffness", "",
         f"Generated by `{res['command']}` (commit {res['commit']}; {res['wall_s']:.0f} s wall).",
         "The method, the closed forms and the variants: the docstring of `scripts/flexring_slip.py`.",
         "20 km/h, fixed axle, flat road, Fx the tyre's force on the rim (+ forward), kappa = (R_e Omega - V) / V "
         "with the flexible ring's own R_e.", "",
         "| case | dt (s) | R_e (m) | Fx free rolling (N) | C_Fk fit, abs(kappa) <= 0.01 (N) | C_Fk / Fz | "
         "secant +-0.005 / +-0.01 (N) | tangent 2 s(0.005) - s(0.01) (N) | asymmetry +-0.01 | 2a (m) | c_px (N/m^2) | brush 2 c_px a^2 (N) | brush + belt 2 EA tanh^2(lambda a) (N) | "
         "63 % distance k = -0.005 / +0.005 (m) |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in res["cases"]:
        sym = c["symmetry"]
        sec = " / ".join(f"{sym[k]['secant_N']:.4g}" for k in ("0.005", "0.01") if k in sym)
        asy = f"{sym['0.01']['asymmetry']:+.3f}" if "0.01" in sym else "-"
        rl = " / ".join(f"{v:.3f}" for v in c["relaxation_63_m"].values()) or "-"
        L.append(f"| {c['label']} | {c['dt_s']:.3g} | {c['r_e_m']:.5f} | {c['fx_free_rolling_N']:.1f} | "
                 f"{c['c_fk_N']:.4g} | {c['c_fk_N'] / c['load_N']:.2f} | {sec} | "
                 f"{'-' if c['c_fk_tangent_N'] is None else format(c['c_fk_tangent_N'], '.4g')} | {asy} | {c['contact_length_m']:.4f} | "
                 f"{c['c_px_N_m2']:.3g} | {c['brush_rigid_N']:.4g} | {c['brush_belt_N']:.4g} | {rl} |")
    L += ["", "Rigid ring (`tyres.slip_stiffness`, `rigid_ring.relaxation_length`):", "",
          "| tyre | c_fk (N) | c_fk / Fz | r_eff (m) | r_free (m) | sigma_kappa = C_Fk / C_x (m) |", "|---|---|---|---|---|---|"]
    for name, r in res["rigid_ring"].items():
        load = 5778.0 if name == "frey_ps2" else 4000.0
        L.append(f"| {name} | {r['c_fk_N']:.4g} | {r['c_fk_N'] / load:.2f} | {r['r_eff_m']:.5f} | {r['r_free_m']:.5f} | "
                 f"{r['sigma_kappa_m']:.3f} |")
    L += ["", "Steady Fx (N) against kappa:", "", "| case | " + " | ".join(f"{k:+g}" for k in KAPPAS) + " |",
          "|---|" + "---|" * len(KAPPAS)]
    for c in res["cases"]:
        d = dict(zip(c["kappa"], c["fx_steady_N"]))
        L.append(f"| {c['label']} | " + " | ".join(f"{d[k]:.1f}" if k in d else "" for k in KAPPAS) + " |")
    L += ["", "Steady Fz (N) against kappa (fixed axle height):", "", "| case | " + " | ".join(f"{k:+g}" for k in KAPPAS) + " |",
          "|---|" + "---|" * len(KAPPAS)]
    for c in res["cases"]:
        d = dict(zip(c["kappa"], c["fz_steady_N"]))
        L.append(f"| {c['label']} | " + " | ".join(f"{d[k]:.0f}" if k in d else "" for k in KAPPAS) + " |")
    return "\n".join(L + discussion(res)) + "\n"


def inverse_c_px(c_fk, a, ea):
    """The c_px (N/m^2) that gives `c_fk` by 2 EA tanh^2(lambda a) (no sliding)."""
    t = math.sqrt(c_fk / (2.0 * ea))
    return (math.atanh(t) / a) ** 2 * ea


def discussion(res) -> list[str]:
    """The physics, with the numbers of `res` (cases in the order of `main`)."""
    by = {c["label"]: c for c in res["cases"]}
    f, f150, tno = by["frey_ps2 100 seg"], by["frey_ps2 150 seg"], by["tno_205_60r15 100 seg"]
    half, nosl, ea10 = (by.get(k) for k in ("frey_ps2 100 seg, dt / 2", "frey_ps2 100 seg, mu x 100 (no sliding)",
                                             "frey_ps2 100 seg, EA x 10"))
    rf, rt = res["rigid_ring"]["frey_ps2"], res["rigid_ring"]["tno_205_60r15"]
    sec = lambda c, k: c["symmetry"][k]["secant_N"]  # noqa: E731
    a = 0.5 * f["contact_length_m"]
    lam_a = math.sqrt(f["c_px_N_m2"] / f["ea_N"]) * a
    need = inverse_c_px(rf["c_fk_N"], a, f["ea_N"])
    kt_found = f.get("k_t_foundation_N_m2")
    if kt_found is None:  # a .json from before the field
        from jaxtyre.models.flexring.tyres import flexring_tyre
        p = flexring_tyre("frey_ps2", f["segments"])
        kt_found = float(p.k_t) / (float(p.r_belt) * p.dphi)
    L = ["", "## What it shows", "",
         f"- **Slip stiffness.** frey_ps2 at 5778 N: the flexible ring's tangent C_Fk = {f['c_fk_tangent_N'] / 1e3:.0f} kN "
         f"(secant through +-0.5 %: {sec(f, '0.005') / 1e3:.1f} kN; least-squares slope over |kappa| <= 1 %: "
         f"{f['c_fk_N'] / 1e3:.1f} kN, {f['c_fk_N'] / f['load_N']:.1f} Fz), against the rigid ring's c_fk = "
         f"{rf['c_fk_N'] / 1e3:.1f} kN (21.7 Fz, TNO's PKX curve): {f['c_fk_N'] / rf['c_fk_N']:.2f} times it. "
         f"tno_205_60r15 at 4000 N: {tno['c_fk_N'] / 1e3:.1f} kN (tangent {tno['c_fk_tangent_N'] / 1e3:.0f} kN) against its "
         f".tir's {rt['c_fk_N'] / 1e3:.1f} kN: {tno['c_fk_N'] / rt['c_fk_N']:.2f} times. They are not the same: the "
         "difference is the tread's tangential stiffness, explained below.",
         f"- **Converged.** 150 against 100 segments: {100 * (f150['c_fk_N'] / f['c_fk_N'] - 1):+.1f} % in C_Fk, "
         f"{1e3 * (f150['r_e_m'] - f['r_e_m']):+.2f} mm in R_e"
         + (f"; half the step: {100 * (sec(half, '0.005') / sec(f, '0.005') - 1):+.2f} % in the +-0.5 % secant" if half else "")
         + ". The steady window is the last 30 % of each run (several relaxation lengths after the step).",
         f"- **Effective rolling radius.** The flexible ring's own R_e = V / Omega_0 = {f['r_e_m'] * 1e3:.2f} mm (frey; belt "
         f"{f['r_belt_m'] * 1e3:.2f}, free {f['r_free_m'] * 1e3:.2f}) against the rigid ring's r_eff = {rf['r_eff_m'] * 1e3:.2f} mm; "
         f"tno {tno['r_e_m'] * 1e3:.2f} against {rt['r_eff_m'] * 1e3:.2f} mm. Spinning the flexible ring at the rigid ring's "
         f"V / r_eff is already a slip of {100 * (f['r_e_m'] / rf['r_eff_m'] - 1):+.2f} % (frey) and "
         f"{100 * (tno['r_e_m'] / rt['r_eff_m'] - 1):+.2f} % (tno), "
         f"{f['c_fk_N'] * (f['r_e_m'] / rf['r_eff_m'] - 1):+.0f} N and {tno['c_fk_N'] * (tno['r_e_m'] / rt['r_eff_m'] - 1):+.0f} N: "
         "a slip test of the flexible ring must take its own R_e, as this one does.",
         f"- **Free rolling**: Fx = {f['fx_free_rolling_N']:.1f} N (frey, {100 * -f['fx_free_rolling_N'] / f['load_N']:.2f} % of Fz), "
         f"{tno['fx_free_rolling_N']:.1f} N (tno): the dampers' rolling resistance; held at Omega_0 the ring gives the same "
         f"({f['fx_steady_N'][f['kappa'].index(0.0)]:.1f} N).",
         "", "## Why (brush theory)", "",
         f"1. **Rigid carcass**: the blocks' tangential stiffness per unit length c_px = kt_block / pitch = "
         f"{f['kt_block_N_m'] / 1e3:.1f} kN/m / {f['pitch_m'] * 1e3:.2f} mm = {f['c_px_N_m2']:.3g} N/m^2 (Eq. 3's block, "
         f"kt = k / 3 by Eq. 4) over 2a = {f['contact_length_m'] * 1e3:.1f} mm gives C_Fk = 2 c_px a^2 = "
         f"{f['brush_rigid_N'] / 1e3:.0f} kN, twice the rigid ring's c_fk. The rigid ring shares this tread "
         "(its k_t = k_contact / 3 = c_px 2a), so the same statement reads: its contact relaxation length "
         f"sigma_c = c_fk / k_t is {rf['c_fk_N'] / (f['c_px_N_m2'] * f['contact_length_m']) * 1e3:.0f} mm, where a brush on a rigid "
         f"carcass has sigma_c = a = {a * 1e3:.0f} mm.",
         f"2. **The belt stretches in the patch** (-{100 * (1 - f['brush_belt_N'] / f['brush_rigid_N']):.0f} %). Braking, the road pulls "
         "the belt in the patch back: the tension entering the patch exceeds the one leaving it by Fx (T_0 +- Fx/2: the wound-up "
         "belt's sidewall shear is uniform round the circumference, so the free belt's tension ramps linearly). Stretched more "
         "at the front of the patch, the belt runs faster against the rim there and slower behind, which takes slip from the "
         "tips: with s the tips' shear and t the tension change from x = 0 at the leading edge, s' = kappa - t / EA, "
         "t' = -c_px s, t(0) = Fx / 2, so C_Fk = 2 EA tanh^2(lambda a), lambda = sqrt(c_px / EA) "
         f"(EA = {f['ea_N'] / 1e3:.0f} kN = 50 T_0; lambda a = {lam_a:.2f}; the strain difference Fx / EA is "
         f"{f['brush_belt_N'] / f['ea_N']:.2f} of the slip itself): {f['brush_belt_N'] / 1e3:.0f} kN."
         + (f" Without sliding (friction x 100) the flexible ring gives {nosl['c_fk_N'] / 1e3:.1f} kN, "
            f"{100 * (nosl['c_fk_N'] / f['brush_belt_N'] - 1):+.1f} % from it (tno, with sliding, at +-0.5 %: "
            f"{100 * (sec(tno, '0.005') / tno['brush_belt_N'] - 1):+.1f} %)." if nosl else "")
         + (f" With EA x 10 the closed form rises to {ea10['brush_belt_N'] / 1e3:.0f} kN and the ring to "
            f"{ea10['c_fk_tangent_N'] / 1e3:.0f} kN (tangent; {100 * (ea10['c_fk_tangent_N'] / ea10['brush_belt_N'] - 1):+.0f} %: "
            "at a stiffer belt the remaining compliances, which the closed form leaves out, show: the sidewall's "
            "tangential foundation and the blocks' rotation with the belt at the patch's ends)." if ea10 else "")
         + f" The sidewall's tangential foundation (k_t per length {kt_found:.3g} N/m^2, {f['c_px_N_m2'] / kt_found:.0f} times "
           "softer than c_px) does not hold the belt in the patch: it sets the wind-up, hence the relaxation, not the steady slope.",
         f"3. **Sliding at the trailing edge**, where the pressure falls to zero, starts at any slip: the secants fall linearly "
         f"with |kappa|, {100 * (1 - sec(f, '0.005') / (nosl['c_fk_N'] if nosl else f['c_fk_tangent_N'])):.1f} % at 0.5 % and "
         f"{100 * (1 - sec(f, '0.01') / (nosl['c_fk_N'] if nosl else f['c_fk_tangent_N'])):.1f} % at 1 % below the elastic value, "
         f"so the tangent 2 s(0.005) - s(0.01) = {f['c_fk_tangent_N'] / 1e3:.1f} kN recovers it. A brush with a parabolic "
         f"pressure would lose theta = C kappa / (3 mu Fz) = {100 * f['c_fk_tangent_N'] * 0.01 / (3 * f['load_N']):.0f} % at 1 %; "
         "the flexible ring's blocks carry a flatter pressure (peak / mean 1.2 at 100 segments in the static patch, against 1.5), "
         "so it slides less. At 5 % slip Fx reaches "
         f"{f['fx_steady_N'][f['kappa'].index(0.05)] / f['load_N']:.2f} Fz driving and "
         f"{-f['fx_steady_N'][f['kappa'].index(-0.05)] / f['load_N']:.2f} Fz braking (mu_0 = 1).",
         f"4. **To match the rigid ring** (c_fk = {rf['c_fk_N'] / 1e3:.1f} kN) by the same closed form, frey's c_px would be "
         f"{need:.3g} N/m^2, {need / f['c_px_N_m2']:.2f} of Eq. 3/4's: kt_block = k_block / {3 * f['c_px_N_m2'] / need:.1f} "
         "instead of k_block / 3. Eq. 4's third is a block in pure shear; a real block also bends and its base shears, "
         "and the measured PKX says the tread is that much softer along the road. Not changed here (the blocks are "
         "flexring_params' and tyres.py's).",
         "", "## Relaxation", "",
         f"The 63 % distance after the slip step: frey {' / '.join(f'{v:.2f}' for v in f['relaxation_63_m'].values())} m "
         f"(kappa = -0.005 / +0.005) against the rigid ring's sigma_kappa = C_Fk / C_x = {rf['sigma_kappa_m']:.3f} m; tno "
         f"{' / '.join(f'{v:.2f}' for v in tno['relaxation_63_m'].values())} m against {rt['sigma_kappa_m']:.3f} m. "
         f"Over its own C_Fk the flexible ring's distance implies C_x = "
         f"{f['c_fk_N'] / np.mean(list(f['relaxation_63_m'].values())) / 1e3:.0f} kN/m (frey) and "
         f"{tno['c_fk_N'] / np.mean(list(tno['relaxation_63_m'].values())) / 1e3:.0f} kN/m (tno), the rigid ring's series "
         f"C_x {rf['c_fk_N'] / rf['sigma_kappa_m'] / 1e3:.0f} and {rt['c_fk_N'] / rt['sigma_kappa_m'] / 1e3:.0f} kN/m: "
         "frey's longer distance is mostly its larger C_Fk; the step here turns the whole belt at the new spin at t = 0 "
         "(rolling_start), so it measures the contact and the belt's wind-up, not a rim-only step.",
         "", "## Left alone", "",
         "- Driving gives a larger |Fx| than braking at the same |kappa|: +1-2 % at 1 % (+1 % also without sliding), "
         "14 % at 2 % and 5 %, while Fz moves by about 1 % only (table above), so it is not the normal load. "
         "Not investigated (candidates: mu's pressure and speed terms, the leading edge's geometry under drive and brake).",
         "- The free-rolling Fx oscillates at the belt's wind-up mode for a few hundred ms after the start; Omega_0 and the "
         "rolling resistance are taken over the second half of the free run.",
         ]
    return L


if __name__ == "__main__":
    main()
