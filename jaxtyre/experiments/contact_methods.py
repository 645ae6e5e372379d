r"""Contact methods of the rigid ring against the flexible ring: the two cams, the area contact.

Tests: frey_ps2 on the fixed axle at 5778 N; RRT10 with `contact = "cams"` (the two-cam
envelope, `road.envelope`) and `contact = "area"` (`models.area_contact`), against the flexible
ring (100 segments x 5 blocks):

- the 9.5 x 19 mm cleat at 10, 20 and 40 km/h: the flexible ring is the reference set
  `data/flexring/cleat_{10,20,40}kmh_5778N.csv` (those conditions, phase-averaged over 16 belt
  phases; not simulated again);
- a 10 mm step at 10 km/h: the flexible ring simulated here (one run, belt phase 0: 1 s with the
  step at 0.75 s, the samples from 0.5 s on, as the reference set is made), the rigid ring 0.5 s
  with the step at 0.25 s.

The rigid ring runs 0.5 s with the obstacle at 0.25 s; one build per contact method serves the
three cleat speeds (`b(speed_kmh=v)`). NRMSE = RMS difference over the whole 0.5 s record / the
flexible ring's peak-to-peak there (`loss.nrmse`), after moving the flexible ring's settled lead-in
(t < 0.15 s) to the rigid ring's free-rolling state (`measurement.steady_offsets`: its rolling
resistance and the few newtons of extra Fz, as `paper-fit` compares). Peaks are as simulated.

The area contact's Jacobian: d(peak Fz)/d(theta) at the cleat, 10 km/h, for theta = the profile's
radius R, the smoothing scale eps and a scale s of the road heights (z -> s z), by reverse-mode
autodiff through the area contact and the solve, against central differences (steps h and h/10).

Writes `contact_methods.csv` (the table), `contact_methods_traces.csv`, `contact_methods.png`
(Fx, Fz of the three methods), `effective_road.png` (w and tan beta of the two rigid ring
methods over the cleat and the step), `summary.json`, and `contact_methods.md` +
`contact_methods.json` into `results_dir` (default: the repository's docs/results when it exists).
"""

from __future__ import annotations

import dataclasses
import os
import time

import numpy as np

CASES = (("cleat", 10.0), ("cleat", 20.0), ("cleat", 40.0), ("step", 10.0))
METHODS = ("cams", "area", "flexring")
TYRE, LOAD = "frey_ps2", 5778.0
STEP_HEIGHT = 0.010  # m
STEADY_S = 0.15  # s: the settled lead-in of the flexible ring's records (as paper-fit)
REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
REFERENCE_DIR = os.path.join(REPO, "data", "flexring")
COMMAND = "nice -n 10 .venv/bin/jaxtyre experiment contact-methods"

#: the command line's options for this experiment (name -> (type, help))
OPTIONS = {
    "results_dir": (str, "contact-methods: folder for contact_methods.md and .json (default the repository's "
                         "docs/results; 'none': not written)"),
}


def check_options(results_dir=None) -> dict:
    if results_dir is not None and results_dir != "none" and not os.path.isdir(results_dir):
        raise ValueError(f"--results-dir {results_dir!r} is not a folder")
    return {"results_dir": results_dir}


def _reference(speed: float) -> dict:
    from ..measurement import read_measured

    path = os.path.join(REFERENCE_DIR, f"cleat_{speed:g}kmh_{LOAD:g}N.csv")
    if not os.path.isfile(path):
        raise ValueError(f"contact-methods: the flexible ring reference {path} is missing "
                         f"(made by data/make_flexring_reference.py)")
    c = read_measured(path)
    return {"t": c["t_s"], "Fx": c["Fx_N"], "Fz": c["Fz_N"], "file": os.path.relpath(path, REPO)}


def _flexring_step() -> dict:
    import jax

    from ..models import build
    from ..scenario import Scenario

    scn = Scenario(model="flexring", tyre=TYRE, rig="fixed-axle", road="step", road_options=(("height", STEP_HEIGHT),),
                   speed_kmh=10.0, load=LOAD, duration=1.0, t_obstacle=0.75, sample_rate=2000.0)
    tr = jax.block_until_ready(build(scn)())
    t = np.asarray(tr.t)
    keep = t >= 0.5 - 1e-9
    return {"t": t[keep] - 0.5, "Fx": np.asarray(tr.Fx)[keep], "Fz": np.asarray(tr.Fz)[keep],
            "ok": bool(tr.ok), "command": ("jaxtyre simulate --model flexring --tyre frey_ps2 --rig fixed-axle --road step "
                                           "--height 0.01 --speed 10 --load 5778 --duration 1 --t-obstacle 0.75 "
                                           "--sample-rate 2000 (samples from 0.5 s on, t shifted by -0.5 s)")}


def _jacobian_check(b) -> dict:
    """d(peak Fz)/d(R, eps, s) through the area contact and the solve, against central differences."""
    import jax
    import jax.numpy as jnp

    from ..models.rigid_ring.area_contact import SMOOTHING, area_contact, half_window, reference_depth
    from ..road import EffectiveRoad, Profile

    p, prof = b.params, b.profile
    z0 = jnp.asarray(prof.z)
    hr = float(np.ptp(np.asarray(z0)))
    R0, a = float(p.r_free), float(p.a_half)
    K = half_window(R0, float(reference_depth(R0, a)) + hr, prof.dx)

    def peak(theta):
        R, eps, s = theta[0], theta[1], theta[2]
        pr = Profile(prof.x0, prof.dx, s * z0, prof.x_ref)
        t = area_contact(pr, R, a, eps, max_half_window=K, height_range=1.01 * hr)
        eff = EffectiveRoad(x0=prof.x0, dx=prof.dx, w=t.w, tan_beta=t.tan_beta, dwdx=t.dwdx, x_ref=prof.x_ref)
        return b.solver.run(p, b.extra, eff).Fz.max()

    theta0 = jnp.array([R0, SMOOTHING, 1.0])
    t0 = time.perf_counter()
    value, grad = jax.value_and_grad(peak)(theta0)
    t_ad = time.perf_counter() - t0
    f = jax.jit(peak)
    names = ("r_free (profile radius) [N/m]", "eps (smoothing) [N/m]", "s (road height scale) [N]")
    steps = (1e-5, 2e-6, 1e-4)
    rows = []
    for i, (name, h) in enumerate(zip(names, steps)):
        cds = []
        for hh in (h, h / 10):
            e = jnp.zeros(3).at[i].set(hh)
            cds.append(float((f(theta0 + e) - f(theta0 - e)) / (2 * hh)))
        ad = float(grad[i])
        rows.append({"parameter": name, "autodiff": ad, "h": h, "central_h": cds[0], "central_h10": cds[1],
                     "rel_diff_h": abs(cds[0] - ad) / max(abs(ad), 1e-12),
                     "rel_diff_h10": abs(cds[1] - ad) / max(abs(ad), 1e-12)})
    return {"case": "cleat 10 km/h, contact area", "peak_Fz_N": float(value), "rows": rows,
            "autodiff_s": t_ad, "mode": "reverse (jax.value_and_grad through area_contact and b.solver.run)"}


def compute() -> dict:
    import jax

    from ..loss import nrmse
    from ..measurement import steady_offsets
    from ..models import build
    from ..scenario import Scenario

    base = Scenario(model="rrt10", tyre=TYRE, rig="fixed-axle", road="cleat", speed_kmh=10.0, load=LOAD,
                    duration=0.5, max_speed_kmh=40.0)
    step = dataclasses.replace(base, road="step", road_options=(("height", STEP_HEIGHT),), max_speed_kmh=None)
    built = {}
    traces = {}
    timing = {}
    for m in ("cams", "area"):
        t0 = time.perf_counter()
        built[("cleat", m)] = b = build(dataclasses.replace(base, contact=m))
        for road, v in CASES[:3]:
            traces[(road, v, m)] = jax.block_until_ready(b(speed_kmh=v))
        built[("step", m)] = bs = build(dataclasses.replace(step, contact=m))
        traces[("step", 10.0, m)] = jax.block_until_ready(bs())
        timing[m] = time.perf_counter() - t0
    refs = {(road, v): _reference(v) for road, v in CASES[:3]}
    t0 = time.perf_counter()
    refs[("step", 10.0)] = _flexring_step()
    timing["flexring_step"] = time.perf_counter() - t0
    rows = []
    for road, v in CASES:
        ref = refs[(road, v)]
        dfx, dfz = steady_offsets(ref["t"], ref["Fx"], ref["Fz"], STEADY_S, LOAD, f"flexring {road} {v:g} km/h")
        ref["offset_N"] = (dfx, dfz)
        rfx, rfz = ref["Fx"] + dfx, ref["Fz"] + dfz
        for m in METHODS:
            if m == "flexring":
                fx, fz, t = ref["Fx"], ref["Fz"], ref["t"]
            else:
                tr = traces[(road, v, m)]
                fx, fz, t = np.asarray(tr.Fx), np.asarray(tr.Fz), np.asarray(tr.t)
                if t.shape != ref["t"].shape or not np.allclose(t, ref["t"], atol=1e-9):
                    raise RuntimeError(f"contact-methods: the time grids of {m} and the flexible ring differ ({road} {v:g})")
            rows.append({"case": f"{road} {v:g} km/h", "road": road, "speed_kmh": v, "method": m,
                         "Fz_max_N": float(fz.max()), "Fx_min_N": float(fx.min()), "Fx_max_N": float(fx.max()),
                         "nrmse_Fx": None if m == "flexring" else nrmse(fx, rfx),
                         "nrmse_Fz": None if m == "flexring" else nrmse(fz, rfz)})
    roads = {}
    for road in ("cleat", "step"):
        for m in ("cams", "area"):
            r = built[(road, m)].road
            roads[(road, m)] = (np.asarray(r.x), np.asarray(r.w), np.asarray(r.tan_beta))
        roads[(road, "profile")] = (np.asarray(built[(road, "cams")].profile.x), np.asarray(built[(road, "cams")].profile.z))
    t0 = time.perf_counter()
    jac = _jacobian_check(built[("cleat", "area")])
    timing["jacobian"] = time.perf_counter() - t0
    return {"rows": rows, "traces": traces, "refs": refs, "roads": roads, "jacobian": jac, "timing_s": timing,
            "built": built}


def _road_summary(roads) -> dict:
    out = {}
    for road in ("cleat", "step"):
        for m in ("cams", "area"):
            x, w, tb = roads[(road, m)]
            moving = (np.abs(w - w[0]) > 1e-6) & (np.abs(w - w[-1]) > 1e-6)  # neither the lead-in's nor the end's
            out[f"{road}_{m}"] = {"w_max_mm": 1e3 * float(w.max()), "tan_beta_min": float(tb.min()),
                                  "tan_beta_max": float(tb.max()),
                                  "transition_length_mm": 1e3 * float(np.ptp(x[moving])) if moving.any() else 0.0}
    return out


def _figures(c: dict):
    from matplotlib.figure import Figure

    colours = {"cams": "tab:blue", "area": "tab:red", "flexring": "k"}
    fig = Figure(figsize=(15, 6.5))
    ax = fig.subplots(2, len(CASES), sharex="col")
    for j, (road, v) in enumerate(CASES):
        ref = c["refs"][(road, v)]
        dfx, dfz = ref["offset_N"]
        for m in METHODS:
            if m == "flexring":
                t, fx, fz = ref["t"], ref["Fx"] + dfx, ref["Fz"] + dfz
                label = "flexible ring (lead-in shifted)"
            else:
                tr = c["traces"][(road, v, m)]
                t, fx, fz = np.asarray(tr.t), np.asarray(tr.Fx), np.asarray(tr.Fz)
                label = f"RRT10, {m}"
            ax[0, j].plot(t, fz, color=colours[m], lw=1.1, label=label)
            ax[1, j].plot(t, fx, color=colours[m], lw=1.1, label=label)
        lo, hi = (0.17, 0.42) if road == "cleat" else (0.15, 0.5)
        ax[1, j].set_xlim(lo, hi)
        ax[0, j].set_title(f"{road} {'9.5 x 19 mm' if road == 'cleat' else '10 mm'}, {v:g} km/h")
        ax[1, j].set_xlabel("t (s)")
    ax[0, 0].set_ylabel("Fz (N)")
    ax[1, 0].set_ylabel("Fx (N)")
    ax[0, 0].legend(fontsize=8)
    fig.suptitle(f"{TYRE}, fixed axle, {LOAD:g} N: contact methods of the rigid ring against the flexible ring")
    fig.tight_layout()

    fig2 = Figure(figsize=(11, 6))
    bx = fig2.subplots(2, 2, sharex="col")
    for j, road in enumerate(("cleat", "step")):
        xp, zp = c["roads"][(road, "profile")]
        keep = np.abs(xp) < 0.3
        bx[0, j].plot(xp[keep], 1e3 * zp[keep], color="0.6", lw=1, label="profile")
        for m in ("cams", "area"):
            x, w, tb = c["roads"][(road, m)]
            k = np.abs(x) < 0.3
            bx[0, j].plot(x[k], 1e3 * w[k], color=colours[m], label=f"w, {m}")
            bx[1, j].plot(x[k], tb[k], color=colours[m], label=f"tan beta, {m}")
        bx[0, j].set_title(f"{road}: effective road (x of the contact point)")
        bx[1, j].set_xlabel("x (m)")
    bx[0, 0].set_ylabel("height (mm)")
    bx[1, 0].set_ylabel("tan beta (-)")
    bx[0, 0].legend(fontsize=8)
    bx[1, 0].legend(fontsize=8)
    fig2.tight_layout()
    return fig, fig2


def _markdown(summary: dict) -> str:
    s = summary
    lines = [
        "# Contact methods: the two cams, the area contact and the flexible ring",
        "",
        f"Regenerate: `{COMMAND}` (this run: {s['wall_s']:.0f} s on 2 shared cores, compiled code from the "
        "persistent cache; a cold run, compiling everything, measured 139 s; writes this page and "
        "contact_methods.json beside it, and the figures into out/contact-methods). The method: "
        "[area_contact.md](../area_contact.md).",
        "",
        f"{TYRE}, fixed axle, {LOAD:g} N, RRT10. The cleat (9.5 x 19 mm): the flexible ring is the reference set "
        "`data/flexring/cleat_*kmh_5778N.csv` (phase-averaged over 16 belt phases); the 10 mm step: the flexible ring "
        "simulated (one run, belt phase 0). NRMSE against the flexible ring over the 0.5 s record, over its "
        "peak-to-peak, its settled lead-in (t < 0.15 s) moved to the rigid ring's free-rolling state (Fx, Fz shifted "
        "by " + "; ".join(f"{k}: {v[0]:+.1f} N, {v[1]:+.1f} N" for k, v in s["flexring_offsets_N"].items()) + ").",
        "",
        "| case | method | Fz max (N) | Fx min (N) | Fx max (N) | NRMSE Fx | NRMSE Fz |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in s["table"]:
        nx = "" if r["nrmse_Fx"] is None else f"{100 * r['nrmse_Fx']:.1f} %"
        nz = "" if r["nrmse_Fz"] is None else f"{100 * r['nrmse_Fz']:.1f} %"
        lines.append(f"| {r['case']} | {r['method']} | {r['Fz_max_N']:.1f} | {r['Fx_min_N']:.1f} | {r['Fx_max_N']:.1f} "
                     f"| {nx} | {nz} |")
    er = s["effective_road"]
    lines += ["", "## The effective roads", "",
              "| road | method | w max (mm) | tan beta min | tan beta max | length where w is neither its start nor its end value (mm) |",
              "|---|---|---|---|---|---|"]
    for k, v in er.items():
        road, m = k.split("_")
        lines.append(f"| {road} | {m} | {v['w_max_mm']:.3f} | {v['tan_beta_min']:.4f} | {v['tan_beta_max']:.4f} | "
                     f"{v['transition_length_mm']:.1f} |")
    j = s["jacobian"]
    lines += ["", "## The area contact's Jacobian", "",
              f"d(peak Fz)/d(theta), {j['case']} (peak Fz {j['peak_Fz_N']:.2f} N), {j['mode']}, against central "
              "differences with steps h and h/10:", "",
              "| theta | autodiff | central, h | rel. diff | central, h/10 | rel. diff |", "|---|---|---|---|---|---|"]
    for r in j["rows"]:
        lines.append(f"| {r['parameter']} | {r['autodiff']:.6g} | {r['central_h']:.6g} (h = {r['h']:g}) | "
                     f"{r['rel_diff_h']:.1e} | {r['central_h10']:.6g} | {r['rel_diff_h10']:.1e} |")
    lines += ["", "Wall times (s): " + ", ".join(f"{k} {v:.1f}" for k, v in s["timing_s"].items()) + "."]
    return "\n".join(lines) + "\n"


def run(out_dir: str, results_dir: str | None = None) -> dict:
    """Compute, then write the table, the traces, the figures and summary.json (and the results page)."""
    from ..io.results import write_csv, write_json, write_table
    from ..plots import save

    t0 = time.perf_counter()
    c = compute()
    rows = c["rows"]
    summary = {
        "experiment": "contact-methods", "command": COMMAND,
        "conditions": {"tyre": TYRE, "load_N": LOAD, "rig": "fixed-axle", "model": "rrt10",
                       "cleat_mm": [9.5, 19.0], "step_mm": 1e3 * STEP_HEIGHT,
                       "speeds_kmh": [v for _, v in CASES], "duration_s": 0.5, "obstacle_at_s": 0.25},
        "reference": {f"{road} {v:g} km/h": c["refs"][(road, v)].get("file", c["refs"][(road, v)].get("command"))
                      for road, v in CASES},
        "flexring_offsets_N": {f"{road} {v:g}": list(c["refs"][(road, v)]["offset_N"]) for road, v in CASES},
        "table": rows,
        "effective_road": _road_summary(c["roads"]),
        "jacobian": c["jacobian"],
        "timing_s": c["timing_s"],
    }
    header = list(rows[0])
    write_table(os.path.join(out_dir, "contact_methods.csv"), header, [[r[k] if r[k] is not None else "" for k in header]
                                                                       for r in rows])
    cols = {"t_s": np.asarray(c["traces"][("cleat", 10.0, "cams")].t)}
    for road, v in CASES:
        ref = c["refs"][(road, v)]
        for m in METHODS:
            if m == "flexring":
                fx, fz = ref["Fx"], ref["Fz"]
            else:
                tr = c["traces"][(road, v, m)]
                fx, fz = np.asarray(tr.Fx), np.asarray(tr.Fz)
            cols[f"{road}_{v:g}kmh_{m}_Fx_N"] = fx
            cols[f"{road}_{v:g}kmh_{m}_Fz_N"] = fz
    write_csv(os.path.join(out_dir, "contact_methods_traces.csv"), cols)
    fig, fig2 = _figures(c)
    save(fig, os.path.join(out_dir, "contact_methods.png"))
    save(fig2, os.path.join(out_dir, "effective_road.png"))
    summary["verdict"] = {r["case"] + " " + r["method"]: {"Fz_max_N": round(r["Fz_max_N"], 1),
                                                          "nrmse_Fz": None if r["nrmse_Fz"] is None else round(r["nrmse_Fz"], 4)}
                          for r in rows if r["case"] == "cleat 10 km/h"}
    summary["wall_s"] = time.perf_counter() - t0
    write_json(os.path.join(out_dir, "summary.json"), summary)
    if results_dir is None:
        results_dir = os.path.join(REPO, "docs", "results")
        results_dir = results_dir if os.path.isdir(results_dir) else "none"
    if results_dir != "none":
        from ..io.results import atomic_write

        atomic_write(os.path.join(results_dir, "contact_methods.md"), _markdown(summary))
        write_json(os.path.join(results_dir, "contact_methods.json"),
                   {k: v for k, v in summary.items() if k != "verdict"})
    return summary


run.check_options = check_options
