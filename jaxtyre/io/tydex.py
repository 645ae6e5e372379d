r"""TYDEX measurement files (.tdx, TYDEX format release 1.3): reader and writer.

A file is a sequence of blocks opened by keyword lines starting with `**`:
`**HEADER` (mandatory), `**COMMENTS`, `**CONSTANTS`, `**MEASURCHANNELS`, `**MEASURDATA`,
optional model blocks (read over), and `**END` (mandatory). Lines are at most 80
characters; names (at most 8 characters) fill a 10-character field, then comes a
30-character description, then 10-character fields:

| block | after the description |
|---|---|
| `**HEADER` | the value (text): `RELEASE` (required, 1.x), `MEASID`, `SUPPLIER`, `DATE`, `CLCKTIME` ... |
| `**CONSTANTS` | unit, value (a number, or text for a unitless `-` constant) |
| `**MEASURCHANNELS` | unit, conversion factor, measured offset, physical offset (the offsets default to 0) |
| `**MEASURDATA` | one record per sample: a value per channel in the channels' order, 10 characters each, 8 to a line (a record may also stand on one longer line); `NOTAVAIL` is a missing value |

The reader takes the fixed columns where a line keeps them and falls back to the
whitespace-separated words where it does not (hand-edited files), so odd spacing is
read; a data line is cut into 10-character fields when every field holds a number (so
touching values `-24.9697855795.89382` are two), else into words.

Values. A channel's physical value is
$$ \text{physical} = (\text{raw} - \text{measured offset}) \times \text{factor} + \text{physical offset} $$
(as `shared/reference/formats.md` states it; the release 1.3 manual was not at hand
to check its wording), in the channel's unit, then converted to SI (`UNITS`: s, ms,
min, h; m, mm, cm, km; m/s, km/h, mph; N, kN, daN, lbf; rad, deg; Pa, kPa, bar, MPa,
psi; rad/s, rpm, deg/s; N m, kN m; kg, g; `-`, `1`, `%`). An unknown unit is refused.

Sign mapping to jaxtyre (`Fx_N`, `Fz_N`: ISO 8855 on the axle, x forward, z up;
`Fz_N` is the wheel load, positive). TYDEX gives the forces of its W-axis system (origin
in the contact point, x_W forward in the wheel plane, y_W to the left, z_W up: the ISO
orientation), as the forces the road exerts on the tyre; at the fixed-axle rig these
are, with the signs kept, the forces the tyre passes to the axle. So:

| TYDEX channel | jaxtyre column | mapping |
|---|---|---|
| `RUNTIME` (time) | `t_s` | t = RUNTIME (s) |
| `FX` or `FXW` (longitudinal force) | `Fx_N` | Fx = +FX (forward positive; a cleat first pushes it negative) |
| `FZW` (vertical force) | `Fz_N` | Fz = +FZW (up positive: a loaded tyre's FZW is > 0) |

A file whose mean `FZW` is negative was written with z down (or as the force on the
road) and is refused with that rule rather than silently flipped. The test's speed is
`LONGVEL` of `**CONSTANTS` (else the `LONGVEL` channel when it holds within 1 %), its
static load `FZW` of `**CONSTANTS` (the set wheel load; else `FNOMIN`).

The writer (`write_tydex`) writes a jaxtyre trace (`trace.csv`'s columns) as release 1.3:
`RUNTIME`, `DISTANCE`, `FX`, `FZW`, `FZROAD`, `LONGSLIP`, ... with factor 1 and zero
offsets in SI units, every value in the 10-character field with the most significant
digits it holds, `LONGVEL` and `FZW` (speed and load) in `**CONSTANTS`; the original
column name is the channel's description, so `trace_columns` gives the columns back.

Every malformed file raises `ValueError("FILE: line N: RULE")`.
"""

from __future__ import annotations

import io
import math
import re
from pathlib import Path

import numpy as np

from ._lines import NUMBER as _NUM
from ._lines import fail as _fail
from ._lines import number as _number_rule
from ._lines import read_bytes
from ..constants import KMH, ms_to_kmh
from .results import atomic_write

KEYWORDS = ("HEADER", "COMMENTS", "CONSTANTS", "MEASURCHANNELS", "MEASURDATA", "END")

_KMH = KMH  # m/s per km/h (1 / 3.6)
#: unit -> factor to SI (exact spelling first; then the lower-case spelling where unambiguous)
UNITS = {
    "s": 1.0, "sec": 1.0, "ms": 1e-3, "min": 60.0, "h": 3600.0,
    "m": 1.0, "mm": 1e-3, "cm": 1e-2, "km": 1e3,
    "m/s": 1.0, "km/h": _KMH, "kph": _KMH, "kmh": _KMH, "mph": 0.44704, "mm/s": 1e-3,
    "N": 1.0, "kN": 1e3, "daN": 10.0, "lbf": 4.4482216152605,
    "rad": 1.0, "deg": math.pi / 180, "grad": math.pi / 180,
    "Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "bar": 1e5, "mbar": 100.0, "psi": 6894.757293168,
    "rad/s": 1.0, "1/s": 1.0, "rpm": 2 * math.pi / 60, "1/min": 2 * math.pi / 60, "deg/s": math.pi / 180,
    "Nm": 1.0, "N*m": 1.0, "N.m": 1.0, "N m": 1.0, "kNm": 1e3, "kN*m": 1e3, "daNm": 10.0,
    "kg": 1.0, "g": 1e-3, "m/s2": 1.0, "m/s^2": 1.0, "m/s**2": 1.0, "g0": 9.80665,
    "-": 1.0, "1": 1.0, "%": 0.01, "": 1.0,
    "degC": 1.0, "K": 1.0,  # temperatures stay in their unit (no offset conversion)
}
_LOWER = {"sec": 1.0, "kn": 1e3, "n": 1.0, "kpa": 1e3, "mpa": 1e6, "nm": 1.0, "knm": 1e3, "km/h": _KMH,
          "kph": _KMH, "rpm": 2 * math.pi / 60, "deg": math.pi / 180, "rad": 1.0, "s": 1.0, "m/s": 1.0,
          "bar": 1e5, "pa": 1.0, "dan": 10.0}
NOTAVAIL = "NOTAVAIL"

TIME, FX, FZ = "RUNTIME", ("FX", "FXW"), "FZW"
#: trace.csv column -> TYDEX channel name, unit
TRACE_CHANNELS = {"t_s": ("RUNTIME", "s"), "x_m": ("DISTANCE", "m"), "Fx_N": ("FX", "N"), "Fz_N": ("FZW", "N"),
                  "Fz_road_N": ("FZROAD", "N"), "slip_ratio": ("LONGSLIP", "-")}


def unit_factor(path, line, unit: str) -> float:
    if unit in UNITS:
        return UNITS[unit]
    if unit.lower() in _LOWER:
        return _LOWER[unit.lower()]
    raise _fail(path, line, f"unit {unit[:20]!r} is unknown (known: {', '.join(u for u in UNITS if u)})")


def _known_unit(unit: str) -> bool:
    return unit in UNITS or unit.lower() in _LOWER


def _num(path, line, what, text) -> float:
    """A header number: plain decimal or exponent form (Fortran `D` allowed), finite."""
    return _number_rule(path, line, what, text, 30)


def _name_ok(path, line, name):
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,7}", name):
        raise _fail(path, line, f"name {name[:20]!r} must be 1 to 8 letters, digits or '_' (starting with a letter)")
    return name.upper()


def _fields(line: str):
    """(name, description, [fields after the description]) by the fixed columns, or None
    when the line does not keep them."""
    if len(line) < 41 or line[9:10].strip():
        return None
    name = line[:10].strip()
    if not name or len(name.split()) != 1:
        return None
    rest = line[40:]
    fields = [rest[i:i + 10].strip() for i in range(0, len(rest), 10)]
    while fields and not fields[-1]:
        fields.pop()
    return name, line[10:40].strip(), fields


class TydexFile:
    """A read TYDEX file: `header` {NAME: text}, `constants` {NAME: (SI value or text, unit,
    line)}, `channels` [(NAME, description, unit)], `data` {NAME: SI array}, `comments`
    (lines), `speed_kmh`, `load` (None where the file does not state them), `path`."""

    def __init__(self, path, header, comments, constants, channels, data, data_lines):
        self.path, self.header, self.comments = path, header, comments
        self.constants, self.channels, self.data, self.data_lines = constants, channels, data, data_lines
        self.speed_kmh = self._speed()
        self.load = self._load()

    def _speed(self):
        c = self.constants.get("LONGVEL")
        if c is not None:
            if not isinstance(c[0], float) or not c[0] > 0:
                raise _fail(self.path, c[2], f"CONSTANTS LONGVEL = {c[0]!r} must be a speed > 0")
            return ms_to_kmh(c[0])
        v = self.data.get("LONGVEL")
        if v is not None and np.all(np.isfinite(v)):
            m = float(np.mean(v))
            if m > 0 and float(np.max(v) - np.min(v)) <= 0.01 * m:
                return ms_to_kmh(m)
        return None

    def _load(self):
        for key in ("FZW", "FNOMIN"):
            c = self.constants.get(key)
            if c is not None:
                if not isinstance(c[0], float) or not c[0] > 0:
                    raise _fail(self.path, c[2], f"CONSTANTS {key} = {c[0]!r} must be a load > 0 (N)")
                return c[0]
        return None

    def forces(self):
        """`t_s`, `Fx_N`, `Fz_N` (s, N; jaxtyre's signs) as arrays; every rule of a measured test checked."""
        path = self.path
        names = [c[0] for c in self.channels]
        fx = next((n for n in FX if n in names), None)
        missing = [n for n, ok in ((TIME, TIME in names), ("FX (or FXW)", fx), (FZ, FZ in names)) if not ok]
        if missing:
            raise _fail(path, self.data_lines[0] - 1, f"MEASURCHANNELS lacks {', '.join(missing)} (a measured test "
                                                      f"needs RUNTIME, FX, FZW)")
        out = {}
        for col, name in (("t_s", TIME), ("Fx_N", fx), ("Fz_N", FZ)):
            a = self.data[name]
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                raise _fail(path, self.data_lines[bad[0]], f"{name} is not available (NOTAVAIL) in this record; "
                                                           f"a measured test needs it in every one")
            out[col] = a
        t = out["t_s"]
        if t.size < 10:
            raise _fail(path, self.data_lines[-1], f"{t.size} records; a measured test needs at least 10")
        if t[0] < 0:
            raise _fail(path, self.data_lines[0], f"RUNTIME starts at {t[0]:g} s; it must start at t >= 0")
        with np.errstate(over="ignore"):
            bad = np.flatnonzero(np.diff(t) <= 0)
        if bad.size:
            i = int(bad[0]) + 1
            raise _fail(path, self.data_lines[i], f"RUNTIME = {t[i]:g} s is not after {t[i - 1]:g} s; time must "
                                                  f"increase strictly")
        if float(np.mean(out["Fz_N"])) < 0:
            raise _fail(path, self.data_lines[0], "FZW is negative on average: TYDEX's W-axis has z up and gives the "
                                                  "force on the tyre, so a loaded tyre's FZW is > 0 (a file with z "
                                                  "down must be converted first)")
        return out

    def trace_columns(self) -> dict:
        """The data as trace.csv columns: a channel whose description names a column gets it back;
        RUNTIME, FX/FXW and FZW are t_s, Fx_N and Fz_N; other channels keep their TYDEX name."""
        back = {tdx: col for col, (tdx, _) in TRACE_CHANNELS.items()}
        back["FXW"] = "Fx_N"
        out = {}
        for name, desc, _ in self.channels:
            m = re.search(r"trace column (\S+)", desc)
            out[m.group(1) if m else back.get(name, name)] = self.data[name]
        return out


def read_tydex(path) -> TydexFile:
    """Read a TYDEX file (every rule checked; see the module docstring)."""
    path = Path(path)
    raw = read_bytes(path, "a TYDEX file")
    text = raw.decode("latin-1")
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    lines = [ln.rstrip("\r") for ln in lines]
    blocks: dict[str, list] = {}
    order, block_line = [], {}
    current = None
    ended = None
    for lineno, line in enumerate(lines, start=1):
        if ended is not None:
            if line.strip():
                raise _fail(path, lineno, f"text after **END (line {ended})")
            continue
        if line.startswith("**"):
            kw = line[2:].split()[0].upper() if line[2:].split() else ""
            if kw not in KEYWORDS:
                # a model block (e.g. **MODELDEFINITION): read over up to the next keyword
                if not re.fullmatch(r"[A-Z][A-Z0-9_]*", kw):
                    raise _fail(path, lineno, f"keyword line {line.strip()[:30]!r} is not **NAME")
                if not blocks:
                    raise _fail(path, lineno, f"**{kw} before **HEADER: a TYDEX file starts with **HEADER")
                current = "_model"
                continue
            if kw in blocks:
                raise _fail(path, lineno, f"**{kw} appears a second time (first at line {block_line[kw]})")
            if not blocks and kw != "HEADER":
                raise _fail(path, lineno, f"**{kw} before **HEADER: a TYDEX file starts with **HEADER")
            if order and KEYWORDS.index(kw) < KEYWORDS.index(order[-1]):
                raise _fail(path, lineno, f"**{kw} after **{order[-1]}: the blocks must come in the order "
                                          f"{', '.join('**' + k for k in KEYWORDS)}")
            blocks[kw], block_line[kw] = [], lineno
            order.append(kw)
            current = kw
            if kw == "END":
                ended = lineno
            continue
        if current is None:
            if line.strip():
                raise _fail(path, lineno, f"{line.strip()[:30]!r} before **HEADER")
            continue
        if current != "_model":
            blocks[current].append((lineno, line))
    if "HEADER" not in blocks:
        raise _fail(path, 1, "no **HEADER: not a TYDEX file")
    if ended is None:
        raise _fail(path, len(lines), "no **END: the file is truncated (TYDEX ends with **END)")
    for lineno, line in blocks["HEADER"] + blocks.get("CONSTANTS", []) + blocks.get("MEASURCHANNELS", []):
        if len(line) > 80 and line[80:].strip():
            raise _fail(path, lineno, f"line of {len(line.rstrip())} characters; TYDEX lines are at most 80")
    header = {}
    for lineno, line in blocks["HEADER"]:
        if not line.strip():
            continue
        f = _fields(line)
        if f is not None:
            name, value = f[0], line[40:].strip()
        else:
            words = line.split()
            name, value = words[0], (words[-1] if len(words) > 1 else "")
        header[_name_ok(path, lineno, name)] = (value, lineno)
    if "RELEASE" not in header:
        raise _fail(path, block_line["HEADER"], "**HEADER has no RELEASE (the TYDEX format release, e.g. 1.3)")
    rel, rel_line = header["RELEASE"]
    if not re.fullmatch(r"1\.\d+", rel):
        raise _fail(path, rel_line, f"RELEASE = {rel[:20]!r}: this reader knows TYDEX release 1.x")
    constants = {}
    for lineno, line in blocks.get("CONSTANTS", []):
        if not line.strip():
            continue
        f = _fields(line)
        if f is not None and len(f[2]) == 2:
            name, unit, value = f[0], f[2][0], f[2][1]
        else:
            words = line.split()
            if len(words) < 3:
                raise _fail(path, lineno, "a constant is NAME, description, unit, value")
            name, unit, value = words[0], words[-2], words[-1]
        name = _name_ok(path, lineno, name)
        if name in constants:
            raise _fail(path, lineno, f"constant {name} given twice (first at line {constants[name][2]})")
        if _NUM.match(value.strip()):
            v = _num(path, lineno, name, value) * unit_factor(path, lineno, unit)
        elif unit in ("-", ""):
            v = value.strip()
        else:
            raise _fail(path, lineno, f"constant {name} = {value[:20]!r} ({unit}) is not a number")
        constants[name] = (v, unit, lineno)
    channels, conv = [], []
    for lineno, line in blocks.get("MEASURCHANNELS", []):
        if not line.strip():
            continue
        f = _fields(line)
        if f is not None and 2 <= len(f[2]) <= 4 and all(_NUM.match(x) for x in f[2][1:] if x):
            name, desc, unit, nums = f[0], f[1], f[2][0], f[2][1:]
        else:
            words = line.split()
            k = len(words)
            while k > 1 and _NUM.match(words[k - 1]) and len(words) - k < 3:
                k -= 1
            if len(words) - k < 1 or k < 2:
                raise _fail(path, lineno, "a channel is NAME, description, unit, factor[, measured offset, "
                                          "physical offset]")
            name, desc, unit, nums = words[0], " ".join(words[1:k - 1]), words[k - 1], words[k:]
            if k >= 3 and not _known_unit(unit) and _known_unit(words[k - 2]):  # "kN O.001": a bad factor
                _num(path, lineno, f"{name.upper()} factor", unit)
        name = _name_ok(path, lineno, name)
        if any(c[0] == name for c in channels):
            raise _fail(path, lineno, f"channel {name} given twice")
        if not nums or not nums[0]:
            raise _fail(path, lineno, f"channel {name} has no conversion factor")
        factor = _num(path, lineno, f"{name} factor", nums[0])
        if factor == 0:
            raise _fail(path, lineno, f"channel {name}: conversion factor 0 (every value would be the offset)")
        m_off = _num(path, lineno, f"{name} measured offset", nums[1]) if len(nums) > 1 and nums[1] else 0.0
        p_off = _num(path, lineno, f"{name} physical offset", nums[2]) if len(nums) > 2 and nums[2] else 0.0
        si = unit_factor(path, lineno, unit)
        channels.append((name, desc, unit))
        conv.append((factor, m_off, p_off, si))
    data, data_lines = {}, []
    if channels:
        if "MEASURDATA" not in blocks:
            raise _fail(path, block_line.get("END", len(lines)), "MEASURCHANNELS without **MEASURDATA")
        values, data_lines = _records(path, blocks["MEASURDATA"], len(channels))
        if not data_lines:
            raise _fail(path, block_line["MEASURDATA"], "**MEASURDATA holds no record")
        for j, (name, _, _) in enumerate(channels):
            factor, m_off, p_off, si = conv[j]
            with np.errstate(over="ignore", invalid="ignore"):
                a = ((values[:, j] - m_off) * factor + p_off) * si
            bad = np.flatnonzero(np.isinf(a))
            if bad.size:
                raise _fail(path, data_lines[bad[0]], f"{name} overflows to infinity after its factor and offsets")
            data[name] = a
    elif "MEASURDATA" in blocks and any(ln.strip() for _, ln in blocks["MEASURDATA"]):
        raise _fail(path, block_line["MEASURDATA"], "**MEASURDATA without **MEASURCHANNELS")
    comments = [ln for _, ln in blocks.get("COMMENTS", [])]
    return TydexFile(path, {k: v for k, (v, _) in header.items()}, comments, constants, channels, data, data_lines)


def _split_data_line(line: str):
    """A data line's values as text: its words when each is a number (or NOTAVAIL), else its
    10-character fields (touching values: `-24.9697855795.89382`)."""
    ok = lambda f: f and (f.upper() == NOTAVAIL or _NUM.match(f))  # noqa: E731
    words = line.split()
    if all(ok(w) for w in words):
        return words
    s = line.rstrip()
    width = -(-len(s) // 10) * 10
    fields = [s.ljust(width)[i:i + 10].strip() for i in range(0, width, 10)]
    if all(ok(f) for f in fields):
        return fields
    return words


def _records(path, rows, nc):
    out, lines, pending, first = [], [], [], None
    for lineno, line in rows:
        if not line.strip():
            if pending:
                raise _fail(path, lineno, f"blank line inside a record ({len(pending)} of {nc} values so far)")
            continue
        items = _split_data_line(line)
        vals = []
        for k, it in enumerate(items):
            if it.upper() == NOTAVAIL:
                vals.append(math.nan)
            else:
                vals.append(_num(path, lineno, f"value {len(pending) + k + 1} of the record", it))
        if first is None:
            first = lineno
        pending += vals
        if len(pending) > nc:
            raise _fail(path, lineno, f"the record holds {len(pending)} values; MEASURCHANNELS names {nc} "
                                      f"(a record must end at a line end)")
        if len(pending) == nc:
            out.append(pending)
            lines.append(first)
            pending, first = [], None
    if pending:
        raise _fail(path, rows[-1][0], f"the last record is incomplete: {len(pending)} of {nc} values (truncated?)")
    return np.array(out, dtype=np.float64).reshape(len(out), nc), lines


def format10(v: float) -> str:
    """`v` in at most 10 characters, as close as they can hold it (`float` reads it back)."""
    v = float(v)
    if not math.isfinite(v):
        return NOTAVAIL
    r = repr(v)
    if len(r) <= 10:
        return r
    cands = []
    for p in range(16, 0, -1):
        g = f"{v:.{p}g}"
        if "e" in g:  # a shorter exponent: 1.5e-05 -> 1.5e-5
            m, e = g.split("e")
            g = f"{m}e{int(e)}"
        if len(g) <= 10:
            cands.append(g)
            break
    for q in range(10, -1, -1):
        f = f"{v:.{q}f}"
        if len(f) <= 10:
            cands.append(f)
            break
    return min(cands, key=lambda c: abs(float(c) - v))


def _line(name: str, desc: str, fields) -> str:
    s = f"{name:<10s}{desc[:30]:<30s}" + "".join(f"{f:>10s}" for f in fields)
    return s.rstrip()


def tydex_text(cols: dict, speed_kmh=None, load=None, measid="jaxtyre", comments=()) -> str:
    """A trace's columns (`{trace.csv name: array}`) as the text of a TYDEX file (LF lines)."""
    names = list(cols)
    used = set()
    chans = []
    for col in names:
        tdx, unit = TRACE_CHANNELS.get(col, (None, None))
        if tdx is None:
            base, _, suffix = col.rpartition("_")
            unit = {"m": "m", "N": "N", "s": "s", "ms2": "m/s2", "rad": "rad", "rads": "rad/s", "Nm": "Nm"}.get(suffix)
            if unit is None:
                base, unit = col, "-"
            tdx = re.sub(r"[^A-Z0-9]", "", base.upper())[:8] or "CHANNEL"
            if not tdx[0].isalpha():
                tdx = ("C" + tdx)[:8]
        k = 1
        while tdx in used:
            tdx = f"{tdx[:7 - len(str(k))]}_{k}"
            k += 1
        used.add(tdx)
        chans.append((tdx, col, unit))
    out = io.StringIO()
    w = lambda s: out.write(s + "\n")  # noqa: E731
    w("**HEADER")
    w(_line("RELEASE", "Release of TYDEX-Format", ["1.3"]))
    w(_line("MEASID", "Measurement ID", [measid[:10]]))
    w(_line("SUPPLIER", "Data supplier", ["jaxtyre"]))
    w("**COMMENTS")
    for c in comments:
        w(str(c)[:80])
    w("**CONSTANTS")
    if speed_kmh is not None:
        w(_line("LONGVEL", "Longitudinal velocity", ["km/h", format10(speed_kmh)]))
    if load is not None:
        w(_line("FZW", "Static wheel load (set value)", ["N", format10(load)]))
    w("**MEASURCHANNELS")
    for tdx, col, unit in chans:
        w(_line(tdx, f"trace column {col}", [unit, "1", "0", "0"]))
    w("**MEASURDATA")
    n = len(cols[names[0]]) if names else 0
    arrays = [np.asarray(cols[c], dtype=float) for c in names]
    for i in range(n):
        fields = [format10(a[i]) for a in arrays]
        for k in range(0, len(fields), 8):
            w("".join(f"{f:>10s}" for f in fields[k:k + 8]))
    w("**END")
    return out.getvalue()


def write_tydex(path, cols: dict, speed_kmh=None, load=None, measid="jaxtyre", comments=()) -> None:
    """Write `cols` as a TYDEX file at `path` (a temporary file renamed onto it)."""
    atomic_write(str(path), tydex_text(cols, speed_kmh, load, measid, comments))
