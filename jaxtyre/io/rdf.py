r"""2-D road data files (.rdf, TeimOrbit syntax) as a `road.Profile`.

The file is read as the MF-Tyre property files are written: `[SECTION]` headers,
`KEY = value` lines (numbers, `'quoted strings'` or words; keys in any case), `(SUB)`
sub-blocks with a `{col col ...}` header line and rows, whole-line comments starting
with `$` or `!`, trailing `$ comments`, LF or CRLF line ends.

| section | keys read |
|---|---|
| `[MDI_HEADER]` | `FILE_TYPE = 'rdf'` (required), `FILE_VERSION`, `FILE_FORMAT`, a `(COMMENTS)` sub-block |
| `[UNITS]` | `LENGTH` (required: m, meter, mm, millimeter, cm, km, inch, foot), `ANGLE` (rad, radian(s), deg, degree(s)), `FORCE`, `MASS`, `TIME` (checked, not used) |
| `[MODEL]` | `METHOD = '2D'` (required), `ROAD_TYPE` (required: `PLANK`, `POLY_LINE` or `FLAT`), `FUNCTION_NAME` |
| `[PARAMETERS]` | `OFFSET` (a height added to the road, length unit), `ROTATION_ANGLE_XY_PLANE` (must be 0: the wheel rolls along x), `MU` (read, not used: jaxtyre's friction is the tyre's); PLANK: `START`, `HEIGHT`, `LENGTH` (required), `BEVEL_EDGE_LENGTH` (default 0), `DIRECTION` (read, not used); POLY_LINE: the `(XZ_DATA)` sub-block |

- `POLY_LINE`: `(XZ_DATA)` with the header `{ x z_left z_right }` (or `{ x z }`) and
  rows of numbers; x strictly increasing, at least 2 rows. The in-plane road is the
  mean of the left and right tracks; the wheel starts at the first x, as for a CSV road.
- `PLANK`: a block of `HEIGHT` and `LENGTH` from x = `START` on, its top edges chamfered
  at 45 degrees over `BEVEL_EDGE_LENGTH`, on a flat road: exactly `road.cleat` centred at
  `START + LENGTH/2` (the same samples). The road starts at x = 0 under the wheel (so
  `START` >= 0) and runs at least 1 m past the plank, or to `min_length` when that is more.
- `FLAT`: z = `OFFSET` over `min_length` (at least 1 m).

Every malformed file raises `ValueError("FILE: line N: RULE")`.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from ..road import profiles
from ._lines import NUMBER as _NUM
from ._lines import fail as _fail

LENGTH_UNITS = {"m": 1.0, "meter": 1.0, "meters": 1.0, "metre": 1.0, "mm": 1e-3, "millimeter": 1e-3,
                "millimeters": 1e-3, "cm": 1e-2, "centimeter": 1e-2, "km": 1e3, "kilometer": 1e3,
                "inch": 0.0254, "in": 0.0254, "foot": 0.3048, "ft": 0.3048}
ANGLE_UNITS = {"rad": 1.0, "radian": 1.0, "radians": 1.0, "deg": math.pi / 180, "degree": math.pi / 180,
               "degrees": math.pi / 180}
FORCE_UNITS = {"n": 1.0, "newton": 1.0, "kn": 1e3, "kilonewton": 1e3, "lbf": 4.4482216152605,
               "pound_force": 4.4482216152605, "kgf": 9.80665, "kg_force": 9.80665, "dan": 10.0}
MASS_UNITS = {"kg": 1.0, "kilogram": 1.0, "g": 1e-3, "gram": 1e-3, "tonne": 1e3, "lbm": 0.45359237,
              "pound_mass": 0.45359237, "slug": 14.59390294}
TIME_UNITS = {"s": 1.0, "sec": 1.0, "second": 1.0, "seconds": 1.0, "ms": 1e-3, "millisecond": 1e-3,
              "min": 60.0, "minute": 60.0, "h": 3600.0, "hour": 3600.0}
UNIT_TABLES = {"LENGTH": LENGTH_UNITS, "ANGLE": ANGLE_UNITS, "FORCE": FORCE_UNITS, "MASS": MASS_UNITS,
               "TIME": TIME_UNITS}

ROAD_TYPES = ("PLANK", "POLY_LINE", "FLAT")
#: section -> allowed keys; PARAMETERS by road type
KEYS = {
    "MDI_HEADER": {"FILE_TYPE", "FILE_VERSION", "FILE_FORMAT"},
    "UNITS": set(UNIT_TABLES),
    "MODEL": {"METHOD", "ROAD_TYPE", "FUNCTION_NAME"},
}
COMMON_PARAMETERS = {"OFFSET", "ROTATION_ANGLE_XY_PLANE", "MU"}
PARAMETERS = {"PLANK": {"START", "HEIGHT", "LENGTH", "BEVEL_EDGE_LENGTH", "DIRECTION"}, "POLY_LINE": set(),
              "FLAT": set()}
MAX_LENGTH = 1000.0  # m, the farthest a PLANK may lie from the road's start
SUBBLOCKS = {"MDI_HEADER": ("COMMENTS",), "PARAMETERS": ("XZ_DATA",)}


class _Value:
    def __init__(self, text: str, quoted: bool, line: int):
        self.text, self.quoted, self.line = text, quoted, line


def _strip_comment(path, lineno, s: str) -> str:
    """The line without a trailing `$ comment` (a `$` inside quotes is text)."""
    out, q = [], False
    for ch in s:
        if ch == "'":
            q = not q
        elif ch == "$" and not q:
            break
        out.append(ch)
    if q:
        raise _fail(path, lineno, "a quoted string is not closed (missing ')")
    return "".join(out).strip()


def _parse_value(path, lineno, key, text) -> _Value:
    t = text.strip()
    if not t:
        raise _fail(path, lineno, f"{key} has no value")
    if t.startswith("'"):
        end = t.find("'", 1)
        if end < 0:
            raise _fail(path, lineno, f"{key}: the quoted string is not closed")
        if t[end + 1:].strip():
            raise _fail(path, lineno, f"{key}: text after the quoted value: {t[end + 1:].strip()[:30]!r}")
        return _Value(t[1:end].strip(), True, lineno)
    if len(t.split()) > 1:
        raise _fail(path, lineno, f"{key} = {t[:40]!r}: one value expected")
    return _Value(t, False, lineno)


class TeimOrbit:
    """Sections of a TeimOrbit file: `keys[SECTION][KEY] = _Value`, `subs[SECTION][SUB] =
    (header line, column names, [(line, text)])`, and each section's header line."""

    def __init__(self, path):
        self.path = path = Path(path)
        try:
            raw = path.read_bytes()
        except IsADirectoryError:
            raise ValueError(f"{path}: is a folder, not a road data file") from None
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            text = raw.decode("latin-1")
        self.keys: dict[str, dict] = {}
        self.subs: dict[str, dict] = {}
        self.section_line: dict[str, int] = {}
        section, sub = None, None
        lines = text.split("\n")
        for lineno, line in enumerate(lines, start=1):
            line = line.rstrip("\r")
            s = line.strip()
            if not s or s.startswith("$") or s.startswith("!"):
                continue
            s = _strip_comment(path, lineno, s)
            if not s:
                continue
            if s.startswith("["):
                if not s.endswith("]"):
                    raise _fail(path, lineno, f"section header {s[:40]!r} is not closed by ']'")
                section, sub = s[1:-1].strip().upper(), None
                if section in self.keys:
                    raise _fail(path, lineno, f"section [{section}] appears a second time (first at line "
                                              f"{self.section_line[section]})")
                self.keys[section], self.subs[section] = {}, {}
                self.section_line[section] = lineno
                continue
            if section is None:
                raise _fail(path, lineno, f"{s[:40]!r} comes before the first [SECTION]")
            if s.startswith("("):
                if not s.endswith(")"):
                    raise _fail(path, lineno, f"sub-block header {s[:40]!r} is not closed by ')'")
                sub = s[1:-1].strip().upper()
                if sub in self.subs[section]:
                    raise _fail(path, lineno, f"sub-block ({sub}) appears twice in [{section}]")
                self.subs[section][sub] = [lineno, None, []]
                continue
            if s.startswith("{"):
                if sub is None:
                    raise _fail(path, lineno, f"a table header {s[:40]!r} outside a (SUB-BLOCK)")
                if not s.endswith("}"):
                    raise _fail(path, lineno, f"table header {s[:40]!r} is not closed by '}}'")
                block = self.subs[section][sub]
                if block[1] is not None:
                    raise _fail(path, lineno, f"({sub}) has a second table header")
                block[1] = [c.lower() for c in s[1:-1].split()]
                continue
            if "=" in s and not s.startswith("'"):
                key, _, val = s.partition("=")
                key = key.strip().upper()
                if not re.fullmatch(r"[A-Z_][A-Z0-9_]*", key):
                    raise _fail(path, lineno, f"{key[:40]!r} is not a key name")
                sub = None
                if key in self.keys[section]:
                    raise _fail(path, lineno, f"[{section}] {key} given twice (first at line "
                                              f"{self.keys[section][key].line})")
                self.keys[section][key] = _parse_value(path, lineno, key, val)
                continue
            if sub is not None:
                block = self.subs[section][sub]
                if block[1] is None:
                    raise _fail(path, lineno, f"({sub}) row before its {{column header}}")
                block[2].append((lineno, s))
                continue
            raise _fail(path, lineno, f"{s[:40]!r} is neither [SECTION], KEY = value, (SUB-BLOCK) nor a table row")
        self.last_line = len(lines) - (1 if lines and lines[-1] == "" else 0)

    def check_keys(self, section: str, allowed) -> None:
        for key, v in self.keys.get(section, {}).items():
            if key not in allowed:
                raise _fail(self.path, v.line, f"[{section}] unknown key {key} (known: {', '.join(sorted(allowed))})")

    def need(self, section: str, key: str) -> _Value:
        if section not in self.keys:
            raise _fail(self.path, self.last_line, f"no [{section}] section (it must give {key})")
        if key not in self.keys[section]:
            raise _fail(self.path, self.section_line[section], f"[{section}] has no {key}")
        return self.keys[section][key]

    def number(self, section: str, key: str, default=None, rule=None) -> float:
        if default is not None and key not in self.keys.get(section, {}):
            return default
        v = self.need(section, key)
        if v.quoted or not _NUM.match(v.text):
            raise _fail(self.path, v.line, f"[{section}] {key} = {v.text[:40]!r} is not a number")
        x = float(v.text.replace("d", "e").replace("D", "e"))
        if not math.isfinite(x):
            raise _fail(self.path, v.line, f"[{section}] {key} = {v.text!r} must be finite")
        if rule == "> 0" and not x > 0:
            raise _fail(self.path, v.line, f"[{section}] {key} = {v.text} must be > 0")
        if rule == ">= 0" and not x >= 0:
            raise _fail(self.path, v.line, f"[{section}] {key} = {v.text} must be >= 0")
        return x

    def word(self, section: str, key: str) -> str:
        return self.need(section, key).text


def _units(doc: TeimOrbit) -> dict:
    if "UNITS" not in doc.keys:
        raise _fail(doc.path, doc.last_line, "no [UNITS] section (it must give at least LENGTH)")
    doc.check_keys("UNITS", KEYS["UNITS"])
    out = {}
    for name, table in UNIT_TABLES.items():
        if name not in doc.keys["UNITS"]:
            if name == "LENGTH":
                doc.need("UNITS", "LENGTH")
            out[name] = 1.0
            continue
        v = doc.keys["UNITS"][name]
        if v.text.lower() not in table:
            raise _fail(doc.path, v.line, f"[UNITS] {name} = {v.text[:30]!r} is an unknown unit (known: "
                                          f"{', '.join(table)})")
        out[name] = table[v.text.lower()]
    return out


def read_rdf(path, min_length: float = 0.0, dx: float | None = None):
    """The road of a 2-D road data file as a `road.Profile` (SI; see the module docstring).

    `min_length` (m): the least length of road past the wheel's start a PLANK or FLAT road
    is built with (a POLY_LINE road is as long as its data). Raises `ValueError` naming the
    file, line and rule.
    """
    doc = TeimOrbit(path)
    path = doc.path
    for section in doc.keys:
        if section not in ("MDI_HEADER", "UNITS", "MODEL", "PARAMETERS"):
            raise _fail(path, doc.section_line[section], f"unknown section [{section}] (known: [MDI_HEADER], "
                                                         f"[UNITS], [MODEL], [PARAMETERS])")
        for sub, (line, _, _) in doc.subs[section].items():
            if sub not in SUBBLOCKS.get(section, ()):
                raise _fail(path, line, f"unknown sub-block ({sub}) in [{section}]")
    doc.check_keys("MDI_HEADER", KEYS["MDI_HEADER"])
    ft = doc.need("MDI_HEADER", "FILE_TYPE")
    if ft.text.lower() != "rdf":
        raise _fail(path, ft.line, f"FILE_TYPE = {ft.text[:20]!r}: a road data file says 'rdf'")
    units = _units(doc)
    doc.check_keys("MODEL", KEYS["MODEL"])
    method = doc.need("MODEL", "METHOD")
    if method.text.upper() != "2D":
        raise _fail(path, method.line, f"METHOD = {method.text[:20]!r}: only '2D' road data files are read")
    rt = doc.need("MODEL", "ROAD_TYPE")
    road_type = rt.text.upper()
    if road_type not in ROAD_TYPES:
        raise _fail(path, rt.line, f"ROAD_TYPE = {rt.text[:20]!r} is not supported (jaxtyre reads "
                                   f"{', '.join(ROAD_TYPES)})")
    if "PARAMETERS" not in doc.keys:
        raise _fail(path, doc.last_line, "no [PARAMETERS] section")
    doc.check_keys("PARAMETERS", COMMON_PARAMETERS | PARAMETERS[road_type])
    L = units["LENGTH"]
    offset = doc.number("PARAMETERS", "OFFSET", 0.0) * L
    rot = doc.number("PARAMETERS", "ROTATION_ANGLE_XY_PLANE", 0.0)
    if rot != 0.0:
        raise _fail(path, doc.keys["PARAMETERS"]["ROTATION_ANGLE_XY_PLANE"].line,
                    f"ROTATION_ANGLE_XY_PLANE = {rot:g}: only 0 is supported (the wheel rolls along x)")
    doc.number("PARAMETERS", "MU", 1.0, "> 0")
    if "XZ_DATA" in doc.subs["PARAMETERS"] and road_type != "POLY_LINE":
        raise _fail(path, doc.subs["PARAMETERS"]["XZ_DATA"][0], f"(XZ_DATA) belongs to ROAD_TYPE = 'POLY_LINE', "
                                                                f"not {road_type}")
    min_length = max(float(min_length), 1.0)
    try:
        if road_type == "POLY_LINE":
            return _poly_line(doc, L, offset, dx)
        if road_type == "PLANK":
            start = doc.number("PARAMETERS", "START") * L
            if start < 0:
                raise _fail(path, doc.keys["PARAMETERS"]["START"].line,
                            f"START = {start:g} m must be >= 0: the road starts under the wheel at x = 0")
            h = doc.number("PARAMETERS", "HEIGHT", rule="> 0") * L
            length = doc.number("PARAMETERS", "LENGTH", rule="> 0") * L
            bevel = doc.number("PARAMETERS", "BEVEL_EDGE_LENGTH", 0.0, ">= 0") * L
            doc.number("PARAMETERS", "DIRECTION", 0.0)
            if start + length > MAX_LENGTH:
                raise _fail(path, doc.keys["PARAMETERS"]["START"].line,
                            f"the plank ends at x = {start + length:g} m; it must lie within {MAX_LENGTH:g} m of the start")
            d = profiles.DEFAULT_DX if dx is None else dx
            centre = start + length / 2
            end = max(min_length, start + length + 1.0)
            line = doc.keys["PARAMETERS"]["LENGTH"].line
            try:
                p = profiles.cleat(h, length, bevel, x_ref=centre, dx=d, margin=max(centre, end - centre))
            except ValueError as e:
                raise _fail(path, line, str(e)) from None
            k0 = int(round(-p.x0 / d))  # drop the samples before x = 0
            z = np.asarray(p.z)[k0:] + offset
            x0 = p.x0 + k0 * d
            return profiles.Profile(0.0 if abs(x0) < 1e-6 * d else x0, d, z, centre)  # x = 0: the wheel's start
        d = profiles.DEFAULT_DX if dx is None else dx
        n = int(math.ceil(min_length / d)) + 1
        return profiles.Profile(0.0, d, np.full(n, offset), 0.0)
    except ValueError as e:
        msg = str(e)
        raise (e if msg.startswith(f"{path}:") else ValueError(f"{path}: {msg}")) from None


def _poly_line(doc: TeimOrbit, L: float, offset: float, dx):
    path = doc.path
    if "XZ_DATA" not in doc.subs["PARAMETERS"]:
        raise _fail(path, doc.section_line["PARAMETERS"], "ROAD_TYPE = 'POLY_LINE' needs an (XZ_DATA) sub-block")
    line, cols, rows = doc.subs["PARAMETERS"]["XZ_DATA"]
    if cols is None:
        raise _fail(path, line, "(XZ_DATA) has no {x z_left z_right} header")
    if cols not in (["x", "z_left", "z_right"], ["x", "z"]):
        raise _fail(path, line, f"(XZ_DATA) columns {{{' '.join(cols)}}}: expected {{x z_left z_right}} or {{x z}}")
    if len(rows) < 2:
        raise _fail(path, rows[-1][0] if rows else line, f"(XZ_DATA) has {len(rows)} row(s); at least 2 are needed")
    xs, zs = [], []
    for lineno, text in rows:
        cells = text.split()
        if len(cells) != len(cols):
            raise _fail(path, lineno, f"(XZ_DATA) row has {len(cells)} values; the header names {len(cols)}")
        vals = []
        for name, c in zip(cols, cells):
            if not _NUM.match(c):
                raise _fail(path, lineno, f"(XZ_DATA) {name} = {c[:30]!r} is not a number")
            v = float(c.replace("d", "e").replace("D", "e"))
            if not math.isfinite(v) or abs(v) * L > 1e7:
                raise _fail(path, lineno, f"(XZ_DATA) {name} = {c[:30]!r} must be finite and within 1e7 m")
            vals.append(v * L)
        if xs and not vals[0] > xs[-1]:
            raise _fail(path, lineno, f"(XZ_DATA) x = {vals[0]:g} m is not after {xs[-1]:g} m: x must increase strictly")
        xs.append(vals[0])
        zs.append(sum(vals[1:]) / (len(vals) - 1) + offset)
    try:
        return profiles.sampled(np.array(xs), np.array(zs), dx=dx)
    except ValueError as e:
        raise _fail(path, line, str(e)) from None
