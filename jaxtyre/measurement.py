"""Measured tests: reading and checking a measured CSV, and its per-test rig options.

A measured test is a CSV with a header row and at least the columns `t_s, Fx_N, Fz_N`
(the same as `trace.csv`), time strictly increasing from t >= 0, every value finite.
On the command line a test may carry its own rig options after an `@`:
`--measured data/cleat_20kmh.csv@speed=20,load=4000` (keys: the `simulate` option names).
A TYDEX file (`.tdx`, `io.tydex`) is read for `t_s, Fx_N, Fz_N` too, and the speed and load
it states are its test's options unless the `@` options give them.
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Optional

import numpy as np

from .io._lines import csv_columns
from .io.tydex import read_tydex

REQUIRED = ("t_s", "Fx_N", "Fz_N")
#: per-test options and their types (names as the simulate options)
TEST_OPTIONS = {
    "speed": float, "load": float, "rig": str, "road": str, "duration": float, "t_obstacle": float,
    "height": float, "length": float, "bevel": float, "depth": float, "width": float,
    "period": float, "count": int, "steady": float,
}


def steady_offsets(t, fx, fz, steady_s: float, load: float, where: str) -> tuple[float, float]:
    r"""The shifts `(dFx, dFz)` (N) that move a test's settled lead-in to the model's free-rolling state.

    `steady_s` (s): the samples with $t < t_s$ are the steady rolling before the obstacle. The
    rigid ring rolls there with $F_x = 0$ (it has no rolling resistance) and $F_z$ = the test's
    static load (its axle height is set for it); a rig (or the flexible ring) shows a rolling
    resistance and a few tenths of a percent more $F_z$. Adding $dF_x = -\overline{F_x}$ and
    $dF_z = \text{load} - \overline{F_z}$ (means over the lead-in) compares the response to the
    obstacle from the same steady state. Rules: $t_s$ inside the record, >= 10 samples before it.
    """
    t, fx, fz = (np.asarray(a, dtype=float) for a in (t, fx, fz))
    if not (np.isfinite(steady_s) and t[0] < steady_s < t[-1]):
        raise ValueError(f"{where}: steady = {steady_s:g} s must lie inside the record ({t[0]:g} .. {t[-1]:g} s)")
    m = t < steady_s
    if m.sum() < 10:
        raise ValueError(f"{where}: steady = {steady_s:g} s leaves {int(m.sum())} samples before it; at least 10 are needed")
    return -float(np.mean(fx[m])), float(load) - float(np.mean(fz[m]))


def is_tydex(path: str) -> bool:
    """A TYDEX measurement file (`.tdx`, any case)?"""
    return os.path.splitext(path)[1].lower() == ".tdx"


def read_measured(path: str) -> dict[str, np.ndarray]:
    """Columns of a measured CSV, or `t_s, Fx_N, Fz_N` of a TYDEX file (`io.tydex`: RUNTIME, FX,
    FZW in SI and jaxtyre's signs), as float arrays (raises ValueError with one line)."""
    if not os.path.isfile(path):
        raise ValueError(f"--measured {path!r}: no such file")
    if is_tydex(path):
        try:
            return read_tydex(path).forces()
        except ValueError as e:
            raise ValueError(f"--measured {e}") from None
    out = csv_columns(path, REQUIRED, f"--measured {path}", "the file is empty",
                      lambda absent, header: f"missing column(s) {', '.join(absent)} (needs {', '.join(REQUIRED)})")
    t = out["t_s"]
    if t.size < 10:
        raise ValueError(f"--measured {path}: {t.size} samples; at least 10 are needed")
    if t[0] < 0:
        raise ValueError(f"--measured {path}: t_s starts at {t[0]:g} s; it must start at t >= 0")
    with np.errstate(over="ignore"):  # t from 0 to -1e308 to 1e308: an infinite step is still > 0
        bad = np.nonzero(np.diff(t) <= 0)[0]
    if bad.size:
        i = int(bad[0]) + 1
        raise ValueError(f"--measured {path}: t_s = {t[i]:g} at line {i + 2} is not after {t[i - 1]:g}; time must increase strictly")
    return out


def parse_measured_arg(arg: str) -> tuple[str, dict]:
    """`"file.csv@speed=20,load=4000"` -> (`"file.csv"`, {"speed": 20.0, "load": 4000.0})."""
    path, _, rest = arg.partition("@")
    opts = {}
    if rest:
        for item in rest.split(","):
            key, eq, val = item.partition("=")
            key = key.strip().replace("-", "_")
            if not eq or key not in TEST_OPTIONS:
                raise ValueError(f"--measured {arg!r}: option {item!r} is not key=value with key one of {', '.join(TEST_OPTIONS)}")
            try:
                opts[key] = TEST_OPTIONS[key](val)
            except ValueError:
                raise ValueError(f"--measured {arg!r}: {key} = {val!r} is not a {TEST_OPTIONS[key].__name__}") from None
    return path, {**tydex_conditions(path), **opts}


def tydex_conditions(path: str) -> dict:
    """The speed (km/h) and static load (N) a TYDEX file states, as test options
    (`{"speed": .., "load": ..}`, either absent where the file does not state it); {} for a CSV."""
    if not (is_tydex(path) and os.path.isfile(path)):
        return {}

    try:
        td = read_tydex(path)
    except ValueError as e:
        raise ValueError(f"--measured {e}") from None
    return {k: v for k, v in (("speed", td.speed_kmh), ("load", td.load)) if v is not None}


@dataclasses.dataclass(frozen=True, eq=False)
class Measurement:
    r"""One measured test as arrays: time `t` (s), `Fx`, `Fz` (N, ISO 8855 on the axle), and the
    test's own conditions where they differ from the scenario it is fitted with.

    | field | unit | meaning |
    |---|---|---|
    | `t`, `Fx`, `Fz` | s, N, N | samples; `t` strictly increasing from >= 0, at least 10 |
    | `speed_kmh`, `load` | km/h, N | the test's speed and static load (None: the scenario's) |
    | `options` | - | other per-test options (`rig`, `road`, `t_obstacle`, road options) |
    | `name` | - | a label for reports |
    """

    t: np.ndarray
    Fx: np.ndarray
    Fz: np.ndarray
    speed_kmh: Optional[float] = None
    load: Optional[float] = None
    options: tuple = ()
    name: str = "measurement"

    def __post_init__(self):
        cols = {}
        for field in ("t", "Fx", "Fz"):
            a = np.asarray(getattr(self, field), dtype=float)
            if a.ndim != 1:
                raise ValueError(f"Measurement.{field} must be 1-D (shape {a.shape})")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"Measurement.{field} must be finite everywhere")
            cols[field] = a
        n = cols["t"].size
        if cols["Fx"].size != n or cols["Fz"].size != n:
            raise ValueError(f"Measurement: t, Fx, Fz must have one length (got {n}, {cols['Fx'].size}, {cols['Fz'].size})")
        if n < 10:
            raise ValueError(f"Measurement.t has {n} samples; at least 10 are needed")
        with np.errstate(over="ignore"):
            increasing = bool(np.all(np.diff(cols["t"]) > 0))
        if cols["t"][0] < 0 or not increasing:
            raise ValueError("Measurement.t must start at t >= 0 and increase strictly")
        for k, v in (("speed_kmh", self.speed_kmh), ("load", self.load)):
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"Measurement.{k} = {v!r} must be a finite number > 0")
        for field, a in cols.items():
            object.__setattr__(self, field, a)
        object.__setattr__(self, "options", tuple(sorted(dict(self.options).items())))


def read_measurement(path: str, **options) -> Measurement:
    """A measured CSV (`t_s, Fx_N, Fz_N`) as a `Measurement`; `options` as the command line's
    `@key=value` (`speed`, `load`, `rig`, `road`, `t_obstacle`, road options)."""
    for k in options:
        if k not in TEST_OPTIONS:
            raise ValueError(f"read_measurement: option {k!r} is not one of {', '.join(TEST_OPTIONS)}")
    d = read_measured(path)
    opts = {**tydex_conditions(path), **options}
    speed, load = opts.pop("speed", None), opts.pop("load", None)
    return Measurement(d["t_s"], d["Fx_N"], d["Fz_N"], speed, load, tuple(opts.items()), os.path.basename(path))
