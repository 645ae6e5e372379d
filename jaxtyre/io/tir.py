r"""MF-Tyre / MF-Swift property files (.tir, TeimOrbit syntax): read, map to the rigid ring, write back.

A property file (MF 5.2 / PAC2002, 6.1, 6.2) is read line by line and every line's text is
kept, so that `TirFile.replaced` can write a few values back in place and leave every other
byte as it was (comments, order, spacing, line endings, tables).

Syntax accepted (`../shared/reference/formats.md`):

- `[SECTION]` headers (`[CONTACT_PATCH]`), `(SUB_BLOCK)` headers (`(XZ_DATA)`), and
  `KEY = value` lines; section names and keys case-insensitive (stored upper case);
- comments: whole lines starting with `$` (`$-----`) or `!`, and trailing ones after a value
  (outside quotes); blank lines; banner comments before the first section;
- values: a number in any float form (`5.6519e+005`, `-0.1`, `3`), a quoted string
  (`'meter'`, `"x"`), or one unquoted word (`LEFT`);
- tables: a `{col col ...}` header line, then rows of exactly that many numbers;
- LF or CRLF line endings; UTF-8, else ISO-8859-1 text.

`[UNITS]` (`LENGTH`, `FORCE`, `ANGLE`, `MASS`, `TIME`, optionally `PRESSURE`) convert every
value whose dimension is known (`DIMENSIONS`; the `*_COEFFICIENTS` sections and `[SHAPE]` are
dimensionless) to SI: `TirFile.number(section, key)` is in SI. A key whose dimension this
module does not know is returned as written (no key the rigid ring needs is among them).

Every malformed input raises `ValueError` with one line naming the file, the line and the
rule, `tyre.tir: line 42: VERTICAL_STIFFNESS = 2x09 is not a number`; the command line maps it
to exit status 2.

The rigid ring reads the facts of `tyres.TnoFacts` (the field names are the .tir keys, the
section of each in `FACT_SECTIONS`) and derives its parameters as `tyres` does for the built-in
`tno_205_60r15` (whose facts are the shipped file `jaxtyre/data/tyres/tno_205_60r15.tir`).
`fitted_tir` is the inverse: fitted rigid ring parameters -> the MF-Swift quantities, in
the input file's own keys.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from typing import Optional

from .results import atomic_path

# --------------------------------------------------------------------------
# units
# --------------------------------------------------------------------------

#: SI value of one unit, per [UNITS] key (names lower case, without quotes).
UNITS = {
    "LENGTH": {"meter": 1.0, "metre": 1.0, "m": 1.0, "meters": 1.0, "metres": 1.0,
               "millimeter": 1e-3, "millimetre": 1e-3, "mm": 1e-3, "millimeters": 1e-3,
               "centimeter": 1e-2, "centimetre": 1e-2, "cm": 1e-2, "kilometer": 1e3, "km": 1e3,
               "inch": 0.0254, "in": 0.0254, "inches": 0.0254, "foot": 0.3048, "feet": 0.3048, "ft": 0.3048},
    "FORCE": {"newton": 1.0, "n": 1.0, "newtons": 1.0, "kilonewton": 1e3, "kn": 1e3, "kilo_newton": 1e3,
              "pound_force": 4.4482216152605, "lbf": 4.4482216152605,
              "kilogram_force": 9.80665, "kgf": 9.80665},
    "MASS": {"kg": 1.0, "kilogram": 1.0, "kilograms": 1.0, "gram": 1e-3, "g": 1e-3, "grams": 1e-3,
             "tonne": 1e3, "t": 1e3, "pound_mass": 0.45359237, "lbm": 0.45359237, "lb": 0.45359237},
    "ANGLE": {"radian": 1.0, "radians": 1.0, "rad": 1.0,
              "degree": math.pi / 180, "degrees": math.pi / 180, "deg": math.pi / 180},
    "TIME": {"second": 1.0, "seconds": 1.0, "sec": 1.0, "s": 1.0, "millisecond": 1e-3, "ms": 1e-3,
             "minute": 60.0, "min": 60.0, "hour": 3600.0, "h": 3600.0},
    "PRESSURE": {"pascal": 1.0, "pa": 1.0, "kilopascal": 1e3, "kpa": 1e3, "bar": 1e5, "megapascal": 1e6,
                 "mpa": 1e6, "psi": 6894.757293168361},
}
_BASE = {"L": "LENGTH", "F": "FORCE", "M": "MASS", "A": "ANGLE", "T": "TIME", "P": "PRESSURE"}

#: Dimension of each key that carries one (L length, F force, M mass, A angle, T time,
#: P pressure: the [UNITS] PRESSURE if given, else F/L^2). Keys not listed in a section
#: that is not dimensionless are returned as written.
DIMENSIONS = {
    # [MODEL]
    "LONGVL": "L/T", "VXLOW": "L/T",
    # [DIMENSION]
    "UNLOADED_RADIUS": "L", "WIDTH": "L", "RIM_RADIUS": "L", "RIM_WIDTH": "L", "ASPECT_RATIO": "",
    # [OPERATING_CONDITIONS]
    "INFLPRES": "P", "NOMPRES": "P",
    # [INERTIA]
    "MASS": "M", "IXX": "M*L^2", "IYY": "M*L^2", "BELT_MASS": "M", "BELT_IXX": "M*L^2", "BELT_IYY": "M*L^2",
    "GRAVITY": "L/T^2",
    # [VERTICAL]
    "FNOMIN": "F", "VERTICAL_STIFFNESS": "F/L", "VERTICAL_DAMPING": "F*T/L", "MC_CONTOUR_A": "", "MC_CONTOUR_B": "",
    "BREFF": "", "DREFF": "", "FREFF": "", "Q_RE0": "", "Q_V1": "", "Q_V2": "", "Q_FZ2": "", "Q_FCX": "",
    "Q_FCY": "", "Q_FCY2": "", "Q_CAM": "", "Q_CAM1": "", "Q_CAM2": "", "Q_CAM3": "", "Q_FYS1": "", "Q_FYS2": "",
    "Q_FYS3": "", "PFZ1": "", "BOTTOM_OFFST": "L", "BOTTOM_STIFF": "F/L",
    # [STRUCTURAL]
    "LONGITUDINAL_STIFFNESS": "F/L", "LATERAL_STIFFNESS": "F/L", "YAW_STIFFNESS": "F*L/A",
    "FREQ_LONG": "1/T", "FREQ_LAT": "1/T", "FREQ_YAW": "1/T", "FREQ_WINDUP": "1/T",
    "DAMP_LONG": "", "DAMP_LAT": "", "DAMP_YAW": "", "DAMP_WINDUP": "",
    "DAMP_RESIDUAL": "T", "DAMP_VLOW": "T",  # "proportional to stiffness": time constants (s)
    "Q_BVX": "", "Q_BVT": "", "PCFX1": "", "PCFX2": "", "PCFX3": "", "PCFY1": "", "PCFY2": "", "PCFY3": "",
    "PCMZ1": "",
    # [CONTACT_PATCH]
    "Q_RA1": "", "Q_RA2": "", "Q_RB1": "", "Q_RB2": "", "ELLIPS_SHIFT": "", "ELLIPS_LENGTH": "",
    "ELLIPS_HEIGHT": "", "ELLIPS_ORDER": "", "ELLIPS_MAX_STEP": "L", "ELLIPS_NWIDTH": "", "ELLIPS_NLENGTH": "",
    "ENV_C1": "", "ENV_C2": "",
    # ranges
    "FZMIN": "F", "FZMAX": "F", "KPUMIN": "", "KPUMAX": "", "ALPMIN": "A", "ALPMAX": "A",
    "CAMMIN": "A", "CAMMAX": "A", "PRESMIN": "P", "PRESMAX": "P",
}
#: Table columns by name (the [SHAPE] columns are normalised: dimensionless).
COLUMN_DIMENSIONS = {"pen": "L", "fz": "F", "radial": "", "width": "", "x": "L", "y": "L", "z": "L",
                     "z_left": "L", "z_right": "L"}


def _dimensionless_section(section: str) -> bool:
    return section.endswith("_COEFFICIENTS") or section in ("SHAPE", "MDI_HEADER", "UNITS")


# --------------------------------------------------------------------------
# the parsed file
# --------------------------------------------------------------------------


@dataclass
class Entry:
    """One `KEY = value` line: `raw` the value's text, `value` a float (as written, file units)
    or a str, `line` 1-based, `span` the value's (start, end) in the line's text."""

    section: str
    key: str
    raw: str
    value: object
    line: int
    span: tuple


@dataclass
class Table:
    """A `{...}` table: column names (lower case) and rows of floats (file units)."""

    section: str
    columns: tuple
    rows: list
    line: int


@dataclass
class TirFile:
    """A parsed property file; `lines` the text of every line with its line ending."""

    path: str
    lines: list
    entries: dict = field(default_factory=dict)  # (SECTION, KEY) -> Entry
    sections: dict = field(default_factory=dict)  # SECTION -> header line
    tables: dict = field(default_factory=dict)  # SECTION -> Table
    factors: dict = field(default_factory=dict)  # LENGTH ... -> SI per file unit
    encoding: str = "utf-8"  # of the bytes read (ISO-8859-1 where they are not UTF-8)

    def error(self, line: Optional[int], rule: str) -> ValueError:
        return _error(self.path, line, rule)

    def has(self, section: str, key: str) -> bool:
        return (section.upper(), key.upper()) in self.entries

    def entry(self, section: str, key: str) -> Entry:
        s, k = section.upper(), key.upper()
        if (s, k) not in self.entries:
            where = self.sections.get(s)
            raise self.error(where if where else len(self.lines),
                             f"[{s}] has no {k}" if where else f"no [{s}] section (needed for {k})")
        return self.entries[(s, k)]

    def factor(self, section: str, key: str) -> float:
        """SI value of one file unit of `key` (1 where the key is dimensionless or unknown)."""
        s, k = section.upper(), key.upper()
        if _dimensionless_section(s):
            return 1.0
        dim = DIMENSIONS.get(k)
        return 1.0 if dim is None else _dim_factor(dim, self.factors)

    def number(self, section: str, key: str) -> float:
        """The value of [section] key in SI; a ValueError naming the line if it is not a finite number."""
        e = self.entry(section, key)
        if not isinstance(e.value, float):
            raise self.error(e.line, f"{e.key} = {e.raw} is not a number")
        v = e.value * self.factor(section, key)
        if not math.isfinite(v):
            raise self.error(e.line, f"{e.key} = {e.raw} must be finite")
        return v

    def text(self, section: str, key: str) -> str:
        return str(self.entry(section, key).value)

    def table(self, section: str) -> dict:
        """{column: list of SI floats} of the table in `section`."""
        t = self.tables.get(section.upper())
        if t is None:
            raise self.error(self.sections.get(section.upper(), len(self.lines)), f"[{section.upper()}] has no table")
        out = {}
        for j, c in enumerate(t.columns):
            dim = COLUMN_DIMENSIONS.get(c)
            f = 1.0 if dim is None or _dimensionless_section(t.section) else _dim_factor(dim, self.factors)
            out[c] = [r[j] * f for r in t.rows]
        return out

    def replaced(self, values: dict) -> str:
        """The file's text with {(section, key): SI value} written in place (in the file's units,
        12 significant digits: it reads back within 5e-13, far inside the derivation's own solver
        tolerances); every other byte as read."""
        lines = list(self.lines)
        for (s, k), v in values.items():
            e = self.entry(s, k)
            v = float(v)
            if not math.isfinite(v):
                raise self.error(e.line, f"{e.key} = {v!r}: a written value must be finite")
            if isinstance(e.value, float) and math.isclose(v, self.number(s, k), rel_tol=1e-12, abs_tol=1e-300):
                continue  # unchanged: the text as written
            text = lines[e.line - 1]
            lines[e.line - 1] = text[: e.span[0]] + f"{v / self.factor(s, k):.12g}" + text[e.span[1]:]
        return "".join(lines)


def _error(path, line, rule) -> ValueError:
    where = os.fspath(path)
    return ValueError(f"{where}: line {line}: {rule}" if line else f"{where}: {rule}")


def _dim_factor(dim: str, factors: dict) -> float:
    if dim == "":
        return 1.0
    if dim == "P" and "PRESSURE" not in factors:
        dim = "F/L^2"
    num, _, den = dim.partition("/")
    out = 1.0
    for part, sign in ((num, 1), (den, -1)):
        for tok in filter(None, part.split("*")):
            base, _, exp = tok.partition("^")
            if base == "1":
                continue
            out *= factors.get(_BASE[base], 1.0) ** (sign * int(exp or 1))
    return out


# --------------------------------------------------------------------------
# the parser
# --------------------------------------------------------------------------

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_.+\-]*")


def _split_comment(s: str) -> str:
    """`s` without a trailing `$` / `!` comment (outside quotes); raises on an open quote."""
    quote = None
    for i, ch in enumerate(s):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch in "$!":
            return s[:i]
    if quote:
        raise _Rule(f"a string opened with {quote} is not closed on this line")
    return s


class _Rule(Exception):
    """A broken rule on the line being parsed (turned into the file's ValueError)."""


def _value(body: str, start: int):
    """(raw, value, span) of the value text `body[start:]` (comment removed)."""
    seg = body[start:]
    lead = len(seg) - len(seg.lstrip())
    seg = seg.strip()
    a = start + lead
    if not seg:
        raise _Rule("no value after =")
    if seg[0] in "'\"":
        end = seg.find(seg[0], 1)
        if end < 0:
            raise _Rule(f"a string opened with {seg[0]} is not closed")
        if seg[end + 1:].strip():
            raise _Rule(f"text after the string {seg[:end + 1]}: one value per key")
        return seg[:end + 1], seg[1:end], (a, a + end + 1)
    if len(seg.split()) > 1:
        raise _Rule(f"{_short(seg)}: one value per key (found {len(seg.split())})")
    m = _NUMBER.fullmatch(seg)
    if m:
        try:
            v = float(seg)
        except (ValueError, OverflowError):
            raise _Rule(f"{seg} is not a number") from None
        return seg, v, (a, a + len(seg))
    if seg[0] in "+-.0123456789":
        raise _Rule(f"{_short(seg)} is not a number")
    if _WORD.fullmatch(seg):
        return seg, seg, (a, a + len(seg))
    raise _Rule(f"{_short(seg)} is not one number, string or word")


def _short(s: str, n: int = 40) -> str:
    s = s.encode("unicode_escape").decode("ascii")
    return s if len(s) <= n else s[: n - 3] + "..."


def _decode(data: bytes) -> tuple[str, str]:
    try:
        return data.decode("utf-8"), "utf-8"
    except UnicodeDecodeError:
        return data.decode("latin-1"), "latin-1"


def parse_tir(text: str, path: str = "<text>", encoding: str = "utf-8") -> TirFile:
    """Parse the text of a property file (see the module docstring); `path` names it in errors."""
    raw_lines = text.split("\n")
    lines = [s + "\n" for s in raw_lines[:-1]] + ([raw_lines[-1]] if raw_lines[-1] else [])
    tir = TirFile(path=os.fspath(path), lines=lines, encoding=encoding)
    section: Optional[str] = None
    table: Optional[Table] = None
    for n, full in enumerate(lines, start=1):
        body = full.rstrip("\n").removesuffix("\r")
        try:
            if "\x00" in body or "\r" in body:
                raise _Rule("a control character (NUL or a lone CR) inside a line")
            stripped = body.strip()
            if not stripped or stripped[0] in "$!":
                continue
            code = _split_comment(body)
            s = code.strip()
            if not s:
                continue
            if s[0] == "[" or s[0] == "(":
                close = "]" if s[0] == "[" else ")"
                if not s.endswith(close) or not _NAME.fullmatch(s[1:-1].strip()):
                    raise _Rule(f"{_short(s)} is not a section header [NAME] or (NAME)")
                name = s[1:-1].strip().upper()
                if s[0] == "(" and section is None:
                    raise _Rule(f"sub-block ({name}) before the first section")
                if name in tir.sections:
                    raise _Rule(f"[{name}] given twice (first on line {tir.sections[name]})")
                tir.sections[name] = n
                section, table = name, None
                continue
            if section is None:
                raise _Rule(f"{_short(s)} before the first [SECTION] (only comments may come first)")
            if s[0] == "{":
                if not s.endswith("}"):
                    raise _Rule(f"{_short(s)}: a table header must be {{col col ...}}")
                cols = tuple(c.lower() for c in s[1:-1].split())
                if not cols or not all(_NAME.fullmatch(c) for c in cols):
                    raise _Rule(f"{_short(s)}: a table header needs column names")
                if section in tir.tables:
                    raise _Rule(f"[{section}] has a second table (first on line {tir.tables[section].line})")
                table = Table(section, cols, [], n)
                tir.tables[section] = table
                continue
            if s[0] in "+-.0123456789":
                if table is None:
                    raise _Rule(f"a row of numbers in [{section}] without a {{...}} table header")
                parts = s.split()
                vals = []
                for p in parts:
                    if not _NUMBER.fullmatch(p):
                        raise _Rule(f"table row value {_short(p)} is not a number")
                    v = float(p)
                    if not math.isfinite(v):
                        raise _Rule(f"table row value {_short(p)} must be finite")
                    vals.append(v)
                if len(vals) != len(table.columns):
                    raise _Rule(f"a table row of {len(vals)} values under the {len(table.columns)} columns "
                                f"{{{' '.join(table.columns)}}} of line {table.line}")
                table.rows.append(vals)
                continue
            key, eq, _ = code.partition("=")
            key = key.strip()
            if not eq:
                raise _Rule(f"{_short(s)} is not KEY = value")
            if not _NAME.fullmatch(key):
                raise _Rule(f"{_short(key)} is not a key name (letters, digits, _)")
            if table is not None and table.rows:
                raise _Rule(f"{key.upper()} = ... after the rows of the table of line {table.line}")
            raw, value, span = _value(code, code.index("=") + 1)
            k = key.upper()
            if (section, k) in tir.entries:
                raise _Rule(f"{k} given twice in [{section}] (first on line {tir.entries[(section, k)].line})")
            tir.entries[(section, k)] = Entry(section, k, raw, value, n, span)
        except _Rule as r:
            raise _error(path, n, str(r)) from None
    if not tir.sections:
        raise _error(path, None, "no [SECTION] in the file: not a property file")
    _read_units(tir)
    return tir


def _read_units(tir: TirFile) -> None:
    for (s, k), e in tir.entries.items():
        if s != "UNITS":
            continue
        if k not in UNITS:
            continue  # a unit this reader has no use for (a key it never converts)
        name = str(e.value).strip().lower()
        if name not in UNITS[k]:
            raise tir.error(e.line, f"unknown {k} unit {e.raw} (known: {', '.join(sorted(UNITS[k]))})")
        tir.factors[k] = UNITS[k][name]


def read_tir(path) -> TirFile:
    """Read and parse the property file at `path`."""
    where = os.fspath(path)
    try:
        with open(where, "rb") as fh:
            data = fh.read()
    except OSError as e:
        raise _error(where, None, f"cannot read ({e.strerror or e})") from None
    text, encoding = _decode(data)
    return parse_tir(text, where, encoding)


def is_tir(name) -> bool:
    """Whether `name` names a property file (by its extension, .tir, any case)."""
    return isinstance(name, (str, os.PathLike)) and os.fspath(name).lower().endswith(".tir")


# --------------------------------------------------------------------------
# rigid ring facts
# --------------------------------------------------------------------------

#: The section of each fact `tyres.TnoFacts` takes (its field names are the .tir keys).
FACT_SECTIONS = {
    "UNLOADED_RADIUS": "DIMENSION", "WIDTH": "DIMENSION", "RIM_RADIUS": "DIMENSION",
    "FNOMIN": "VERTICAL", "VERTICAL_STIFFNESS": "VERTICAL", "VERTICAL_DAMPING": "VERTICAL",
    "MASS": "INERTIA", "IYY": "INERTIA", "BELT_MASS": "INERTIA", "BELT_IYY": "INERTIA",
    "LONGITUDINAL_STIFFNESS": "STRUCTURAL", "FREQ_LONG": "STRUCTURAL", "FREQ_WINDUP": "STRUCTURAL",
    "DAMP_LONG": "STRUCTURAL", "DAMP_WINDUP": "STRUCTURAL", "DAMP_RESIDUAL": "STRUCTURAL",
    "Q_RA1": "CONTACT_PATCH", "Q_RA2": "CONTACT_PATCH", "ELLIPS_SHIFT": "CONTACT_PATCH",
    "ELLIPS_LENGTH": "CONTACT_PATCH", "ELLIPS_HEIGHT": "CONTACT_PATCH", "ELLIPS_ORDER": "CONTACT_PATCH",
    "PDX1": "LONGITUDINAL_COEFFICIENTS", "PKX1": "LONGITUDINAL_COEFFICIENTS",
    "PKX2": "LONGITUDINAL_COEFFICIENTS", "PKX3": "LONGITUDINAL_COEFFICIENTS",
}
#: Facts that may be zero (the rest must be > 0); PKX2, PKX3 may have any sign.
_MAY_BE_ZERO = {"VERTICAL_DAMPING", "DAMP_LONG", "DAMP_WINDUP", "DAMP_RESIDUAL", "Q_RA1", "Q_RA2"}
_ANY_SIGN = {"PKX2", "PKX3"}
#: Upper ends no tyre reaches: a value beyond one is a typing error, not a tyre.
_AT_MOST = {"DAMP_LONG": 1.0, "DAMP_WINDUP": 1.0, "ELLIPS_ORDER": 100.0}


def rigid_ring_facts(tir: TirFile, fields=tuple(FACT_SECTIONS)) -> dict:
    """{fact: SI float} for the rigid ring (`FACT_SECTIONS`), each checked; a file without
    them gets one line naming every missing key (a plain Magic Formula file has no
    [STRUCTURAL] / [CONTACT_PATCH] section and cannot parameterise a rigid ring)."""
    missing = [k for k in fields if not tir.has(FACT_SECTIONS[k], k)]
    if missing:
        by = {}
        for k in missing:
            by.setdefault(FACT_SECTIONS[k], []).append(k)
        gone = [s for s in ("STRUCTURAL", "CONTACT_PATCH") if s not in tir.sections]
        why = (f" (a plain Magic Formula file: no {' or '.join(f'[{s}]' for s in gone)} section, so no MF-Swift "
               "rigid ring)" if gone else "")
        raise tir.error(f"{len(tir.lines)} (end of file)", "a rigid ring needs the MF-Swift keys; missing "
                        + "; ".join(f"[{s}] {', '.join(ks)}" for s, ks in by.items()) + why)
    out = {}
    for k in fields:
        v = tir.number(FACT_SECTIONS[k], k)
        e = tir.entry(FACT_SECTIONS[k], k)
        if k in _ANY_SIGN:
            pass
        elif k in _MAY_BE_ZERO:
            if v < 0:
                raise tir.error(e.line, f"{k} = {e.raw} must be >= 0")
        elif not v > 0:
            raise tir.error(e.line, f"{k} = {e.raw} must be > 0")
        if k in _AT_MOST and v > _AT_MOST[k]:
            raise tir.error(e.line, f"{k} = {e.raw} must be <= {_AT_MOST[k]:g}")
        out[k] = v
    checks = [("BELT_MASS", "MASS", "the belt is part of the tyre"), ("BELT_IYY", "IYY", "the belt is part of the tyre"),
              ("RIM_RADIUS", "UNLOADED_RADIUS", "the rim sits inside the tyre")]
    for small, big, why in checks:
        if small in out and big in out and not out[small] < out[big]:
            e = tir.entry(FACT_SECTIONS[small], small)
            raise tir.error(e.line, f"{small} = {e.raw} must be < {big} ({why})")
    if "ELLIPS_ORDER" in out and not out["ELLIPS_ORDER"] > 1.0:
        e = tir.entry("CONTACT_PATCH", "ELLIPS_ORDER")
        raise tir.error(e.line, f"ELLIPS_ORDER = {e.raw} must be > 1 (a superellipse of order <= 1 has corners)")
    if "ELLIPS_LENGTH" in out and out["ELLIPS_LENGTH"] > 3.0:
        e = tir.entry("CONTACT_PATCH", "ELLIPS_LENGTH")
        raise tir.error(e.line, f"ELLIPS_LENGTH = {e.raw} must be <= 3 unloaded radii")
    return out


# --------------------------------------------------------------------------
# fitted parameters back into the file (the inverse of the derivation)
# --------------------------------------------------------------------------


def write_tir(path, data: bytes) -> None:
    """Write `data` to `path` atomically (a temporary file beside it, then a rename)."""
    with atomic_path(os.fspath(path)) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
