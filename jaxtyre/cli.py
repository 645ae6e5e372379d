"""`jaxtyre` command line: argument parsing and file writing only.

Bad input ends a command with exit status 2 and one line on stderr that names the
value and the rule; every output file is written to a temporary name and renamed,
and nothing is written before all input has been checked.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import sys
import time


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse's default prints the usage too)
        sys.stderr.write(f"jaxtyre: error: {message}\n")
        sys.exit(2)


def _enable_compilation_cache() -> None:
    import jax

    path = os.environ.get("JAXTYRE_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache", "jaxtyre", "xla"))
    os.makedirs(path, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


# ----------------------------------------------------------------------------- writing

def _atomic_write(path: str, text: str) -> None:
    tmp = os.path.join(os.path.dirname(path) or ".", "." + os.path.basename(path) + ".tmp")
    with open(tmp, "w", newline="") as fh:
        fh.write(text)
    os.replace(tmp, path)


def write_json(path: str, obj) -> None:
    _atomic_write(path, json.dumps(obj, indent=2, default=float) + "\n")


def write_csv(path: str, cols: dict) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = list(cols)
    w.writerow(names)
    n = len(cols[names[0]])
    for i in range(n):
        w.writerow([repr(float(cols[k][i])) for k in names])
    _atomic_write(path, buf.getvalue())


def _prepare_out(path: str) -> str:
    if os.path.exists(path) and not os.path.isdir(path):
        raise ValueError(f"--out {path!r} exists and is not a folder")
    os.makedirs(path, exist_ok=True)
    return path


# ----------------------------------------------------------------------------- arguments

def _add_scenario_args(p: argparse.ArgumentParser, need_rig=True) -> None:
    p.add_argument("--model", default="rrt10", help="rrt10, rrt8 or rrt7")
    p.add_argument("--tyre", default="frey_ps2", help="built-in tyre name or a parameter TOML file")
    p.add_argument("--params", dest="params_file", default=None, help="TOML file overriding parameters")
    p.add_argument("--load", type=float, default=5778.0, help="static vertical wheel load, N")
    if need_rig:
        p.add_argument("--rig", default="fixed-axle", help="fixed-axle or quarter-car")
        p.add_argument("--road", default="cleat", help="cleat, step, bump, rumble, or a CSV file (x_m, z_m)")
        p.add_argument("--speed", type=float, default=10.0, help="forward speed, km/h")
        p.add_argument("--duration", type=float, default=0.5, help="simulated time, s")
        p.add_argument("--t-obstacle", type=float, default=None,
                       help="time at which the wheel centre passes the obstacle centre, s (default duration/2)")
        p.add_argument("--sample-rate", type=float, default=2000.0, help="output samples per second")
        p.add_argument("--dt", type=float, default=None, help="integration step, s (default 5e-5)")
        for name, kind in (("height", float), ("length", float), ("bevel", float), ("depth", float),
                           ("width", float), ("period", float), ("count", int)):
            p.add_argument(f"--{name}", type=kind, default=None, help=f"road option ({name}, SI units)")
    p.add_argument("--out", default="out", help="output folder")


def _scenario(a):
    from .scenario import Scenario

    opts = tuple((k, getattr(a, k)) for k in ("height", "length", "bevel", "depth", "width", "period", "count")
                 if getattr(a, k, None) is not None)
    return Scenario(model=a.model, tyre=a.tyre, rig=a.rig, road=a.road, speed_kmh=a.speed, load=a.load,
                    duration=a.duration, params_file=a.params_file, road_options=opts,
                    t_obstacle=a.t_obstacle, sample_rate=a.sample_rate, dt=a.dt)


# ----------------------------------------------------------------------------- commands

def cmd_simulate(a) -> int:
    from .plots import write_trace_png
    from .scenario import simulate

    t0 = time.perf_counter()
    scn = _scenario(a)
    cols, summary, _ = simulate(scn)
    out = _prepare_out(a.out)
    summary["wall_s"] = time.perf_counter() - t0
    write_csv(os.path.join(out, "trace.csv"), cols)
    write_trace_png(os.path.join(out, "trace.png"), cols,
                    f"{a.model} {a.tyre} {a.rig} {a.road} {a.speed:g} km/h {a.load:g} N")
    summary["wall_s"] = time.perf_counter() - t0
    write_json(os.path.join(out, "summary.json"), summary)
    f = summary["features"]
    print(f"{a.model} {a.tyre}: Fz static {f['Fz_static_N']:.1f} N, max {f['Fz_max_N']:.1f} N; "
          f"Fx {f['Fx_min_N']:.1f} .. {f['Fx_max_N']:.1f} N; compile {summary['compile_s']:.2f} s, "
          f"run {summary['run_s']:.3f} s -> {out}")
    return 0 if summary["ok"] else 1


def cmd_modes(a) -> int:
    from .modes import modes
    from .models.rigid_ring import MODELS
    from .scenario import load_tyre, _positive

    t0 = time.perf_counter()
    if a.model not in MODELS:
        raise ValueError(f"--model {a.model!r} is unknown here: choose one of {', '.join(MODELS)}")
    _positive("load", a.load)
    p, _ = load_tyre(a.tyre, a.load, a.params_file)
    cfg = MODELS[a.model]
    result = {"model": a.model, "tyre": a.tyre, "load_N": a.load,
              "unloaded": modes(p, cfg, "unloaded"), "loaded": modes(p, cfg, "loaded", a.load)}
    out = _prepare_out(a.out)
    result["wall_s"] = time.perf_counter() - t0
    write_json(os.path.join(out, "modes.json"), result)
    for cond in ("unloaded", "loaded"):
        print(f"{cond} ({'clamped rim, no road' if cond == 'unloaded' else f'fixed axle at {a.load:g} N'}):")
        print(f"  {'mode':32s} {'f_n [Hz]':>9s} {'zeta':>7s}")
        for m in result[cond]:
            print(f"  {m['name']:32s} {m['frequency_hz']:9.2f} {m['damping_ratio']:7.3f}")
    return 0


def _add_modes_args(p: argparse.ArgumentParser) -> None:
    _add_scenario_args(p, need_rig=False)


#: name -> (help, add-arguments function, run function). A new command adds one line.
COMMANDS = {
    "simulate": ("simulate one test; writes trace.csv, summary.json, trace.png", _add_scenario_args, cmd_simulate),
    "modes": ("modal frequencies of the linearised model; writes modes.json", _add_modes_args, cmd_modes),
}


def main(argv=None) -> int:
    parser = _Parser(prog="jaxtyre", description="differentiable in-plane tyre simulator")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    for name, (help_text, add_args, _) in COMMANDS.items():
        add_args(sub.add_parser(name, help=help_text))
    a = parser.parse_args(argv)
    if a.command is None:
        parser.error(f"a command is required: {', '.join(COMMANDS)}")
    try:
        _enable_compilation_cache()
        return COMMANDS[a.command][2](a)
    except (ValueError, FileNotFoundError, IsADirectoryError, PermissionError) as e:
        msg = " ".join(str(e).split())
        sys.stderr.write(f"jaxtyre {a.command}: error: {msg}\n")
        return 2


if __name__ == "__main__":
    sys.exit(main())
