"""The drum rig (SAE J2730) against the drum radius: peak forces and contact length, flat road limit.

    nice -n 10 .venv/bin/python scripts/drum_convergence.py            # rigid ring + flexring
    nice -n 10 .venv/bin/python scripts/drum_convergence.py --no-flex  # the rigid ring only

RRT10, frey_ps2, 5778 N, 10 km/h over the 9.5 x 19 mm cleat, fixed axle above a drum of radius
R (m) and on the flat road (R = inf). Writes docs/results/drum.json and docs/results/drum.md.
The rigid ring's radii share one compiled solve (the rig and the effective road are its
arguments); at 0.85 m the change from the flat road is split into its two causes (the shorter
patch alone, the drum's sag alone) and the simpler sag about each cam's own lowest point is
shown beside the model's (the drum's top under the contact point).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time

import equinox as eqx
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

import jaxtyre.cpu  # noqa: E402

jaxtyre.cpu.configure()  # the command line's settings (jaxtyre/cpu.py), before JAX starts

from jaxtyre import road  # noqa: E402
from jaxtyre.road.drum import contact_ratio, on_drum
from jaxtyre.models.rigid_ring.roads import drum_envelope  # noqa: E402
from jaxtyre.scenario import Scenario
from jaxtyre.models import build
from jaxtyre.trace import trace_columns, trace_features  # noqa: E402

RADII = (0.85, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, math.inf)
FLEX_RADII = (0.85, 2.0, 10.0, math.inf)
BASE = Scenario(model="rrt10", tyre="frey_ps2", load=5778.0, speed_kmh=10.0, road="cleat")


def _features(tr, rig="drum"):
    f = trace_features(trace_columns(tr, rig))
    return {k: f[k] for k in ("Fz_max_N", "Fx_min_N", "Fx_max_N", "t_Fz_max_s")}


def _span(eff) -> float:
    """Length (m) of road over which the effective height is not 0: how far the cams reach."""
    w = np.asarray(eff.w)
    x = np.asarray(eff.x)[w != 0]
    return float(x.max() - x.min()) if x.size else 0.0


def rigid_ring() -> dict:
    # built on the flat road (R = inf): its cams reach farthest, so the quiet lead-in the build skips
    # (`scenario.quiet_until`) ends before any radius's effective road leaves 0
    b = build(dataclasses.replace(BASE, rig="drum", drum_radius=math.inf))
    p, run = b.params, b.solver.run

    def rig_at(radius):
        return eqx.tree_at(lambda r: r.drum_radius, b.rig, radius)

    def solve(eff, radius):
        return _features(run(p, b.extra, eff, rig_at(radius)))

    rows = []
    for R in RADII:
        t0 = time.perf_counter()
        eff = drum_envelope(b.profile, p, R)
        q = on_drum(p, R)
        row = {"radius_m": R if math.isfinite(R) else None, "contact_length_mm": 2e3 * float(q.a_half),
               "k_contact_N_mm": 1e-3 * float(q.k_contact), "l_s_mm": 1e3 * float(q.l_s),
               "w_max_mm": 1e3 * float(np.max(np.asarray(eff.w))), "tan_beta_max": float(np.max(np.asarray(eff.tan_beta))),
               "enveloped_length_mm": 1e3 * _span(eff), **solve(eff, R)}
        z_axle = float(rig_at(R).initial(p)[1].z_axle0)
        row["axle_height_mm"] = 1e3 * z_axle
        row["wall_s"] = time.perf_counter() - t0
        rows.append(row)
        print(f"R = {R:g} m: Fz max {row['Fz_max_N']:.1f} N, Fx {row['Fx_min_N']:.1f} .. {row['Fx_max_N']:.1f} N, "
              f"2a {row['contact_length_mm']:.1f} mm, w max {row['w_max_mm']:.3f} mm", flush=True)
    flat = rows[-1]
    for row in rows:
        for k in ("Fz_max_N", "Fx_min_N", "Fx_max_N", "contact_length_mm", "w_max_mm"):
            row[k.replace("_N", "").replace("_mm", "") + "_change_pct"] = 100.0 * (row[k] / flat[k] - 1.0)
    # at the smallest drum: the two causes apart, and the simpler sag about each cam's own lowest point
    R = RADII[0]
    q = on_drum(p, R)
    parts = {
        "shorter patch only (k_contact, l_s of the drum; no sag)":
            solve(road.envelope(b.profile, q.a_e, q.b_e, q.c_e, float(q.l_s)), R),
        "sag only (the flat patch's k_contact and l_s)":
            solve(road.envelope(b.profile, p.a_e, p.b_e, p.c_e, p.l_s, drum_radius=R), math.inf),
        "both (the drum rig)": {k: rows[0][k] for k in ("Fz_max_N", "Fx_min_N", "Fx_max_N", "t_Fz_max_s")},
        "both, sag about each cam's own lowest point (the simpler form)":
            solve(road.envelope(b.profile, q.a_e, q.b_e, q.c_e, float(q.l_s), drum_radius=R, drum_centred=True), R),
    }
    centred = road.envelope(b.profile, q.a_e, q.b_e, q.c_e, float(q.l_s), drum_radius=R, drum_centred=True)
    exact = drum_envelope(b.profile, p, R)
    return {"rows": rows, "split_at_radius_m": R, "split": parts,
            "centred_form_w_max_mm": 1e3 * float(np.max(np.asarray(centred.w))),
            "centred_form_max_w_error_mm": 1e3 * float(np.max(np.abs(np.asarray(centred.w) - np.asarray(exact.w)))),
            "contact_ratio_at_split": float(contact_ratio(float(p.r_free), R)),
            "tyre": {"r_free_m": float(p.r_free), "a_half_flat_m": float(p.a_half), "a_e_m": float(p.a_e),
                     "b_e_m": float(p.b_e), "c_e": float(p.c_e), "l_s_flat_m": float(p.l_s)}}


def flexring(radii) -> dict:
    import jax

    from jaxtyre.models.flexring.scenario import build_flex
    from jaxtyre.models.flexring.integrator import to_trace
    from jaxtyre.trace import sample_times

    base = dataclasses.replace(BASE, model="flexring")
    rows, run0 = [], None
    for R in radii:
        t0 = time.perf_counter()
        scn = dataclasses.replace(base, rig="drum", drum_radius=R) if math.isfinite(R) else base
        fb = build_flex(scn)
        if run0 is None or fb["sim"].dt != run0[1]:
            run0 = (fb["run"], fb["sim"].dt)
        outs, _ = jax.block_until_ready(run0[0](fb["params"], fb["road"], fb["q0"], fb["qd0"]))
        ts = np.asarray(sample_times(scn.duration, scn.sample_rate))
        tr = to_trace(outs, ts, fb["q0"])
        row = {"radius_m": R if math.isfinite(R) else None, "contact_length_mm": 1e3 * fb["contact_length_m"],
               "deflection_mm": 1e3 * fb["static"]["deflection_m"], "static_residual_N": fb["static"]["residual_N"],
               "dt_s": float(fb["sim"].dt), **_features(tr), "ok": bool(tr.ok), "wall_s": time.perf_counter() - t0}
        rows.append(row)
        print(f"flexring R = {R:g} m: Fz max {row['Fz_max_N']:.1f} N, Fx {row['Fx_min_N']:.1f} .. "
              f"{row['Fx_max_N']:.1f} N, contact {row['contact_length_mm']:.1f} mm, deflection "
              f"{row['deflection_mm']:.2f} mm ({row['wall_s']:.0f} s)", flush=True)
    flat = rows[-1] if rows and rows[-1]["radius_m"] is None else None
    if flat is not None:
        r_t = None
        for row in rows:
            for k in ("Fz_max_N", "Fx_min_N", "contact_length_mm"):
                row[k.replace("_N", "").replace("_mm", "") + "_change_pct"] = 100.0 * (row[k] / flat[k] - 1.0)
            if row["radius_m"] is not None:  # the two-circle law's ratio at the tyre's unloaded radius
                from jaxtyre.models.rigid_ring.tyres import tyre

                r_t = float(tyre(BASE.tyre, BASE.load).r_free) if r_t is None else r_t
                row["two_circle_ratio"] = float(contact_ratio(r_t, row["radius_m"]))
                row["measured_ratio"] = row["contact_length_mm"] / flat["contact_length_mm"]
    return {"rows": rows}


def _fmt_r(r):
    return "flat" if r is None else f"{r:g}"


def write_md(path: str, res: dict, command: str) -> None:
    rr = res["rigid_ring"]
    L = ["# The drum rig (SAE J2730): convergence to the flat road", "",
         f"Regenerate: `{command}` (about {res['wall_s'] / 60:.0f} min on 2 shared cores; JSON beside this page).",
         "", "RRT10, frey_ps2, 5778 N, 10 km/h, the 9.5 x 19 mm cleat on a drum of radius R (fixed axle above the "
         "drum's centre; `--rig drum --drum-radius R`). Contact length 2a = 2 a_flat / sqrt(1 + R_t/R) "
         "(`road.drum`, R_t the unloaded radius); k_contact and l_s follow it; w max the effective road's peak.", "",
         "## Rigid ring (RRT10)", "",
         "| R (m) | Fz max (N) | Fx min (N) | Fx max (N) | 2a (mm) | k_contact (N/mm) | l_s (mm) | w max (mm) "
         "| enveloped length (mm) | Fz max vs flat | Fx min vs flat |",
         "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rr["rows"]:
        L.append(f"| {_fmt_r(r['radius_m'])} | {r['Fz_max_N']:.1f} | {r['Fx_min_N']:.1f} | {r['Fx_max_N']:.1f} | "
                 f"{r['contact_length_mm']:.2f} | {r['k_contact_N_mm']:.0f} | {r['l_s_mm']:.2f} | {r['w_max_mm']:.3f} | "
                 f"{r['enveloped_length_mm']:.1f} | {r['Fz_max_change_pct']:+.2f} % | {r['Fx_min_change_pct']:+.2f} % |")
    L += ["", f"### At R = {rr['split_at_radius_m']:g} m (a {2 * rr['split_at_radius_m']:g} m drum): the two causes apart", "",
          "| case | Fz max (N) | Fx min (N) | Fx max (N) |", "|---|---|---|---|"]
    for name, f in rr["split"].items():
        L.append(f"| {name} | {f['Fz_max_N']:.1f} | {f['Fx_min_N']:.1f} | {f['Fx_max_N']:.1f} |")
    flat = rr["rows"][-1]
    L.append(f"| flat road | {flat['Fz_max_N']:.1f} | {flat['Fx_min_N']:.1f} | {flat['Fx_max_N']:.1f} |")
    L += ["", f"The simpler sag (about each cam's own lowest point instead of the drum's top) differs from the "
          f"model's effective road by up to {rr['centred_form_max_w_error_mm']:.2f} mm at this radius (peak "
          f"{rr['centred_form_w_max_mm']:.3f} mm against {rr['rows'][0]['w_max_mm']:.3f} mm): see "
          f"[drum.md](../drum.md)."]
    fr = res.get("flexring")
    if fr and fr["rows"]:
        L += ["", "## Flexible ring (100 segments x 5 blocks)", "",
              "| R (m) | Fz max (N) | Fx min (N) | Fx max (N) | static contact (mm) | deflection (mm) "
              "| contact / flat | two-circle law |", "|---|---|---|---|---|---|---|---|"]
        for r in fr["rows"]:
            ratio = f"{r['measured_ratio']:.4f}" if "measured_ratio" in r else "1"
            law = f"{r['two_circle_ratio']:.4f}" if "two_circle_ratio" in r else "1"
            L.append(f"| {_fmt_r(r['radius_m'])} | {r['Fz_max_N']:.1f} | {r['Fx_min_N']:.1f} | {r['Fx_max_N']:.1f} | "
                     f"{r['contact_length_mm']:.1f} | {r['deflection_mm']:.2f} | {ratio} | {law} |")
        L += ["", "The flexible ring's static patch shortens with the drum as the two-circle law says, a little "
              "more (its belt is not a rigid circle: at 0.85 m the ratio is that of a rigid tyre of about 0.44 m "
              "radius), and it deflects more under the same load (the softer contact). Its peak forces here are "
              "single runs at one segment phase: they scatter with the phase of the 100 segments against the "
              "cleat by more than the drum moves them (Fx max from 565 to 951 N between neighbouring radii), so "
              "the table does not resolve the drum's effect on the flexible ring's peaks; the phase average "
              "(16 runs a radius, as the reference data's) is left to do."]
    L += ["", res["explanation"], ""]
    with open(path, "w") as f:
        f.write("\n".join(L))


EXPLANATION = """## Why the drum raises the peak

On the drum the surface falls away from its top by sag(d) = R - sqrt(R^2 - d^2) (d^2 / 2R: 1.5 mm
at 5 cm from the top of a 0.85 m drum). Two things follow.

1. **A shorter patch.** Two convex surfaces touch over a shorter chord, a_drum^2 = a_flat^2 R / (R_t + R)
   (R_t the unloaded radius): 133.5 mm instead of 157.9 mm on the 1.7 m drum. Fewer tread blocks carry the
   load (k_contact falls with 2a: the static axle sits lower) and the tandem cams sit closer
   (l_s = ELLIPS_SHIFT a). The closer cams see the same height difference over a shorter base, a steeper
   effective slope tan(beta) = (w_f - w_r) / l_s: this is what swings Fx further.
2. **Less enveloping.** Ahead of and behind the cleat the drum drops away under the cams, so they lift off
   the surface later (the enveloped length shrinks) and, with the cleat at the drum's top, the surface
   around it lies lower than a flat road would: the cleat stands out more, the effective road's peak is
   higher, and the tyre is pressed further by the same cleat: a higher peak Fz.

Split at 0.85 m (the second table): the peak Fz rises 145 N, 76 N of it with the shorter patch
alone and 103 N with the sag alone (not additive: the sag acts through the patch's cams); the
peak braking Fx (Fx min) grows 13 % with the shorter patch alone, the sag alone leaves it (-0.6 %),
and together +9.4 %. Both effects vanish as 1/R: the changes fall 2.4-fold from 20 m to 50 m
(1/R: 2.5-fold)."""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--no-flex", action="store_true", help="the rigid ring only")
    ap.add_argument("--flex-radii", default=",".join("inf" if math.isinf(r) else f"{r:g}" for r in FLEX_RADII),
                    help="flexring drum radii, m (inf: the flat road, last)")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(HERE), "docs", "results"))
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    res = {"scenario": {"model": "rrt10", "tyre": BASE.tyre, "load_N": BASE.load, "speed_kmh": BASE.speed_kmh,
                        "road": "cleat 9.5 x 19 mm", "duration_s": BASE.duration}}
    res["rigid_ring"] = rigid_ring()
    if not a.no_flex:
        res["flexring"] = flexring([float(s) for s in a.flex_radii.split(",")])
    res["wall_s"] = time.perf_counter() - t0
    res["explanation"] = EXPLANATION
    command = "nice -n 10 .venv/bin/python scripts/drum_convergence.py" + (" --no-flex" if a.no_flex else "")
    res["command"] = command
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, "drum.json"), "w") as f:
        json.dump(res, f, indent=1, default=lambda v: None)
    write_md(os.path.join(a.out, "drum.md"), res, command)
    print(f"wrote {a.out}/drum.md and drum.json ({res['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
