r"""OpenCRG (.crg) road files: the profile along one lateral position, as a `road.Profile`.

An OpenCRG file is a text header of blocks (`$CT`, `$ROAD_CRG`, `$ROAD_CRG_OPTS`,
`$ROAD_CRG_MODS`, `$ROAD_CRG_MPRO`, `$KD_DEFINITION`; each opened by a `$NAME` line and
closed by a `$` or `$!...` line; `*` in column 1 a comment line, `!` an inline comment;
block names in any case), a separator line of `$` characters, then the data: one
record per point of the reference line (a "u-row"), holding one value per data channel.

| data format | layout |
|---|---|
| `LRFI` | text, 10-character fields, 8 per 80-character line; each u-row starts a new line and wraps over as many as it needs |
| `LDFI` | text, 20-character fields, 4 per line, wrapped as LRFI |
| `KRBI` | binary big-endian float32, 20 per 80-byte record, filled without regard to rows, the last record padded with NaN |
| `KDBI` | binary big-endian float64, 10 per 80-byte record, as KRBI |

Fields are read by their columns, so touching fields (`0.0-0.0111`) are two values; a
text field starting with `*` (`*missing***`) is NaN, and so is a binary NaN.

The reference line's u grid comes from `REFERENCE_LINE_START_U`, `REFERENCE_LINE_END_U`
and `REFERENCE_LINE_INCREMENT` of `$ROAD_CRG`, or from the virtual channel
`U:reference line u,m,START,INCREMENT`, or from a data channel `D:reference line u,m`
(any strictly increasing grid). The long sections are the channels `D:long section
N,m` (or `D:long section at v = X,m`); their lateral positions v (m, left positive) come
from the `at v = X` names or else from `LONG_SECTION_V_RIGHT`, `..._LEFT`,
`..._INCREMENT` (a single long section without them lies at v = 0). The channels
`D:reference line slope,m/m` (the reference line's height is its integral along u, from
`REFERENCE_LINE_START_Z`, default 0), `D:reference line banking,m/m` (adds v times the
banking) and `D:reference line phi,rad` (the heading: it bends the line in plan but
leaves the length along u, so the in-plane profile ignores it) are understood too.

NaN cells are filled, as OpenCRG does without `$ROAD_CRG_MODS`, by the nearest valid
value of their u-row along v. A `$ROAD_CRG_MODS` block with any modifier is refused
(none is implemented: the profile would silently differ from what the file means);
`$ROAD_CRG_OPTS` (evaluation options: border modes, tolerances) and `$ROAD_CRG_MPRO`
(map projection) do not change the in-plane profile and are read over.

The profile along v is `z(u)` interpolated linearly between the two long sections
either side of v (v outside them: refused), resampled onto a uniform grid (`road.sampled`,
spacing `min(0.5 mm, increment)`; a 0.5 mm increment keeps the samples as they are).
The wheel starts at the first u (as for every road file).

Every malformed file raises `ValueError("FILE: line N: RULE")` (binary data: the byte
offset instead of the line).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from ..road import profiles
from ._lines import fail as _fail
from ._lines import number as _number_rule
from ._lines import read_bytes

#: Keys of `$ROAD_CRG` (upper case; the file's are compared case-insensitively).
ROAD_CRG_KEYS = frozenset(
    "REFERENCE_LINE_" + k for k in (
        "START_U", "END_U", "INCREMENT", "START_X", "START_Y", "END_X", "END_Y", "OFFSET_X", "OFFSET_Y",
        "START_PHI", "END_PHI", "OFFSET_PHI", "START_Z", "END_Z", "OFFSET_Z", "START_S", "END_S",
        "START_B", "END_B", "START_LON", "START_LAT", "END_LON", "END_LAT", "START_ALT", "END_ALT")
) | {"LONG_SECTION_V_RIGHT", "LONG_SECTION_V_LEFT", "LONG_SECTION_V_INCREMENT"}

#: Blocks the reader knows; any other `$NAME` block is refused (a misspelt name).
BLOCKS = ("CT", "ROAD_CRG", "ROAD_CRG_OPTS", "ROAD_CRG_MODS", "ROAD_CRG_MPRO", "ROAD_CRG_FILE", "KD_DEFINITION")

#: data format -> (kind, field width or item size, values per 80-character/byte record)
FORMATS = {"LRFI": ("text", 10, 8), "LDFI": ("text", 20, 4), "KRBI": ("binary", 4, 20), "KDBI": ("binary", 8, 10)}

MAX_ROWS = 20_000_000  # u-rows (as road.profiles.MAX_SAMPLES)


def _number(path, line, what, text) -> float:
    """A header number: plain decimal or exponent form (Fortran `D` allowed), finite."""
    return _number_rule(path, line, what, text, 40)


class _Header:
    """The parsed header: blocks as lists of (line number, text), and where the data start."""

    def __init__(self, path, raw: bytes):
        self.path = path
        self.blocks: dict[str, list] = {}
        self.block_line: dict[str, int] = {}
        pos, lineno, current = 0, 0, None
        n = len(raw)
        while True:
            if pos >= n:
                raise _fail(path, lineno, "the file ends before the data separator line ($$$$...): truncated or "
                                          "not an OpenCRG file")
            end = raw.find(b"\n", pos)
            nxt = n if end < 0 else end + 1
            line = raw[pos:(n if end < 0 else end)].decode("latin-1").rstrip("\r")
            lineno += 1
            pos = nxt
            if current == "CT":  # free text: anything but a block end or the separator
                if line.startswith("$$") and set(line.strip()) <= set("$0123456789 "):
                    raise _fail(path, lineno, "the data separator comes before the $CT block is closed by a '$' line")
                if line.startswith("$") and (line.strip() == "$" or line.startswith("$!")):
                    current = None
                elif line.startswith("$") and not line.startswith("$$"):
                    current = self._open(line, lineno)
                else:
                    self.blocks["CT"].append((lineno, line))
                continue
            if line.startswith("$$"):
                if current is not None:
                    raise _fail(path, lineno, f"the data separator comes before the ${current} block is closed "
                                              f"by a '$' line")
                self.data_offset, self.data_line = pos, lineno + 1
                break
            if line.startswith("$"):
                if line.strip() == "$" or line.startswith("$!") or line.strip().startswith("$ "):
                    if current is None and not line.startswith("$!"):
                        raise _fail(path, lineno, "a block end ('$') without an open block")
                    current = None  # ('$!****' between blocks: a decoration line)
                else:
                    current = self._open(line, lineno)
                continue
            if line.startswith("*") or not line.split("!", 1)[0].strip():
                continue  # a comment or blank line
            if current is None:
                raise _fail(path, lineno, f"{line.strip()[:40]!r} lies outside any $BLOCK")
            self.blocks[current].append((lineno, line))

    def _open(self, line: str, lineno: int) -> str:
        name = line[1:].split("!", 1)[0].strip().upper()
        if name not in BLOCKS:
            raise _fail(self.path, lineno, f"unknown block ${line[1:].split('!', 1)[0].strip()[:30]} "
                                           f"(known: {', '.join('$' + b for b in BLOCKS)})")
        if name in self.blocks:
            raise _fail(self.path, lineno, f"block ${name} appears a second time (first at line "
                                           f"{self.block_line[name]})")
        if name == "ROAD_CRG_FILE":
            raise _fail(self.path, lineno, "$ROAD_CRG_FILE (data in another file) is not supported: "
                                           "give the file that holds the data")
        self.blocks[name] = []
        self.block_line[name] = lineno
        return name

    def keywords(self, block: str, known=None) -> dict:
        """`KEY = number` lines of a block: {KEY: (value, line)}; unknown or repeated keys refused."""
        out = {}
        for lineno, line in self.blocks.get(block, ()):
            text = line.split("!", 1)[0].strip()
            if "=" not in text:
                raise _fail(self.path, lineno, f"${block}: {text[:40]!r} is not KEY = value")
            key, _, val = text.partition("=")
            key = key.strip().upper()
            if known is not None and key not in known:
                raise _fail(self.path, lineno, f"${block}: unknown key {key[:40]!r}")
            if key in out:
                raise _fail(self.path, lineno, f"${block}: {key} given twice (first at line {out[key][1]})")
            out[key] = (_number(self.path, lineno, key, val), lineno)
        return out


def _channel(path, lineno, text):
    """`name,unit[,more]` of a `U:` / `D:` line -> (name lower case, unit, extra items)."""
    items = [s.strip() for s in text.split(",")]
    if len(items) < 2 or not items[0]:
        raise _fail(path, lineno, f"channel {text[:40]!r} must be 'name,unit'")
    return items[0].lower(), items[1], items[2:]


_UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "km": 1e3}


def _unit(path, lineno, name, unit, allowed) -> float:
    if unit not in allowed:
        raise _fail(path, lineno, f"channel {name!r}: unit {unit!r} is unknown here (use {' or '.join(allowed)})")
    return allowed[unit]


class CrgData:
    """The grid of an OpenCRG file: `u` (m, strictly increasing), `v` (m, increasing),
    `z` (m, shape `(len(u), len(v))`, NaN cells filled), and the data format."""

    def __init__(self, u, v, z, fmt):
        self.u, self.v, self.z, self.fmt = u, v, z, fmt

    def profile_z(self, v: float) -> np.ndarray:
        """Heights along u at lateral position `v` (m), linear between long sections."""
        vv = self.v
        if vv.size == 1:
            return self.z[:, 0].copy()
        j = int(np.clip(np.searchsorted(vv, v, side="right") - 1, 0, vv.size - 2))
        w = (v - vv[j]) / (vv[j + 1] - vv[j])
        return (1.0 - w) * self.z[:, j] + w * self.z[:, j + 1]


def parse(path) -> CrgData:
    """Read an OpenCRG file into a `CrgData` (every rule checked; see the module docstring)."""
    path = Path(path)
    raw = read_bytes(path, "an OpenCRG file")
    hdr = _Header(path, raw)
    if "KD_DEFINITION" not in hdr.blocks:
        raise _fail(path, hdr.data_line - 1, "no $KD_DEFINITION block before the data (is this an OpenCRG file?)")
    # --- the data layout
    fmt, fmt_line, virtual_u, channels = None, None, None, []
    for lineno, line in hdr.blocks["KD_DEFINITION"]:
        text = line.split("!", 1)[0].strip()
        tag = text[:2].upper()
        if tag == "#:":
            if fmt is not None:
                raise _fail(path, lineno, f"$KD_DEFINITION: a second data format (first {fmt} at line {fmt_line})")
            fmt, fmt_line = text[2:].strip().upper(), lineno
            if fmt not in FORMATS:
                raise _fail(path, lineno, f"$KD_DEFINITION: data format {text[2:].strip()[:20]!r} is unknown "
                                          f"(one of {', '.join(FORMATS)})")
        elif tag == "U:":
            name, unit, extra = _channel(path, lineno, text[2:])
            if name != "reference line u":
                raise _fail(path, lineno, f"$KD_DEFINITION: virtual channel {name[:40]!r} is unknown "
                                          f"(only 'reference line u')")
            scale = _unit(path, lineno, name, unit, _UNITS)
            nums = [_number(path, lineno, f"'{name}' item {k + 3}", s) * scale for k, s in enumerate(extra) if s]
            virtual_u = (nums, lineno)
        elif tag == "D:":
            channels.append((lineno,) + _channel(path, lineno, text[2:]))
        else:
            raise _fail(path, lineno, f"$KD_DEFINITION: {text[:40]!r} is neither '#:FORMAT', 'U:...' nor 'D:...'")
    kd_line = hdr.block_line["KD_DEFINITION"]
    if fmt is None:
        raise _fail(path, kd_line, "$KD_DEFINITION: no data format line (#:LRFI, #:LDFI, #:KRBI or #:KDBI)")
    if not channels:
        raise _fail(path, kd_line, "$KD_DEFINITION: no data channel (D:...)")
    road = hdr.keywords("ROAD_CRG", ROAD_CRG_KEYS)
    mods = hdr.keywords("ROAD_CRG_MODS")
    if mods:
        key, (_, lineno) = next(iter(mods.items()))
        raise _fail(path, lineno, f"$ROAD_CRG_MODS: modifier {key} is not supported (jaxtyre applies no "
                                  f"modifiers; write the modified grid instead)")
    hdr.keywords("ROAD_CRG_OPTS")  # checked for syntax; no option changes the in-plane profile
    # --- channels: u, long sections, slope, banking, phi
    u_col = slope_col = bank_col = None
    sections = []  # (column, v or None, scale, line)
    for col, (lineno, name, unit, extra) in enumerate(channels):
        m = re.fullmatch(r"long section(?:\s+(\d+)|\s+at\s+v\s*=\s*(\S+))?", name)
        if name == "reference line u":
            if u_col is not None or virtual_u is not None:
                raise _fail(path, lineno, "the reference line's u is defined twice")
            u_col, u_scale = col, _unit(path, lineno, name, unit, _UNITS)
        elif name == "reference line slope":
            slope_col = col
            _unit(path, lineno, name, unit, {"m/m": 1.0, "-": 1.0})
        elif name == "reference line banking":
            bank_col = col
            _unit(path, lineno, name, unit, {"m/m": 1.0, "-": 1.0})
        elif name == "reference line phi":
            _unit(path, lineno, name, unit, {"rad": 1.0})
        elif m:
            scale = _unit(path, lineno, name, unit, _UNITS)
            v = _number(path, lineno, "v", m.group(2)) if m.group(2) else None
            sections.append((col, v, scale, lineno))
        else:
            raise _fail(path, lineno, f"$KD_DEFINITION: channel {name[:40]!r} is unknown (long section N, "
                                      f"reference line u / slope / banking / phi)")
    if not sections:
        raise _fail(path, kd_line, "$KD_DEFINITION: no long section channel (D:long section N,m)")
    # lateral positions
    given = [s[1] is not None for s in sections]
    if any(given) and not all(given):
        raise _fail(path, sections[given.index(False) if any(given) else 0][3],
                    "some long sections name their v ('at v = X') and others do not")
    rkey = {k: v for k, (v, _) in road.items()}
    if all(given):
        v = np.array([s[1] for s in sections])
    elif "LONG_SECTION_V_RIGHT" in rkey and "LONG_SECTION_V_LEFT" in rkey:
        vr, vl = rkey["LONG_SECTION_V_RIGHT"], rkey["LONG_SECTION_V_LEFT"]
        line = road["LONG_SECTION_V_LEFT"][1]
        if len(sections) == 1:
            if vr != vl:
                raise _fail(path, line, f"one long section but LONG_SECTION_V_RIGHT = {vr:g} != _LEFT = {vl:g}")
            v = np.array([vr])
        else:
            inc = rkey.get("LONG_SECTION_V_INCREMENT", (vl - vr) / (len(sections) - 1))
            if not inc > 0 or not vl > vr:
                raise _fail(path, line, f"LONG_SECTION_V_RIGHT = {vr:g} .. _LEFT = {vl:g} with increment {inc:g}: "
                                        f"need right < left and increment > 0")
            count = (vl - vr) / inc + 1
            if abs(count - len(sections)) > 1e-6 * count:
                raise _fail(path, line, f"LONG_SECTION_V_RIGHT = {vr:g} .. _LEFT = {vl:g} by {inc:g} gives "
                                        f"{count:.6g} long sections; $KD_DEFINITION has {len(sections)}")
            v = vr + inc * np.arange(len(sections))
    elif len(sections) == 1:
        v = np.array([0.0])
    else:
        raise _fail(path, sections[0][3], f"{len(sections)} long sections without lateral positions: give "
                                          f"LONG_SECTION_V_RIGHT, _LEFT (and _INCREMENT) or 'at v = X' names")
    if v.size > 1 and not np.all(np.diff(v) > 0):
        raise _fail(path, sections[0][3], "the long sections' v must increase strictly (right to left)")
    # --- the data
    nc = len(channels)
    kind, width, per_rec = FORMATS[fmt]
    n_rows = None
    if u_col is None:
        start = end = inc = None
        if virtual_u is not None:
            nums = virtual_u[0]
            start = nums[0] if len(nums) > 0 else None
            inc = nums[1] if len(nums) > 1 else None
        line_u = road.get("REFERENCE_LINE_START_U", (0, virtual_u[1] if virtual_u else kd_line))[1]
        start = rkey.get("REFERENCE_LINE_START_U", start if start is not None else 0.0)
        inc = rkey.get("REFERENCE_LINE_INCREMENT", inc)
        end = rkey.get("REFERENCE_LINE_END_U")
        if inc is None:
            raise _fail(path, line_u, "no increment along u: give REFERENCE_LINE_INCREMENT (or "
                                      "U:reference line u,m,START,INCREMENT)")
        if not inc > 0:
            raise _fail(path, road.get("REFERENCE_LINE_INCREMENT", (0, line_u))[1],
                        f"REFERENCE_LINE_INCREMENT = {inc:g} must be > 0")
        if end is not None:
            k = (end - start) / inc
            if not (k >= 1 - 1e-6 and abs(k - round(k)) <= 1e-6 * max(1.0, k)):
                raise _fail(path, road["REFERENCE_LINE_END_U"][1],
                            f"REFERENCE_LINE_END_U = {end:g} is not START_U = {start:g} plus a whole number "
                            f"(>= 1) of increments {inc:g}")
            n_rows = int(round(k)) + 1
            if n_rows > MAX_ROWS:
                raise _fail(path, road["REFERENCE_LINE_END_U"][1], f"{n_rows} u-rows; at most {MAX_ROWS}")
    data = (_text_rows if kind == "text" else _binary_rows)(path, raw, hdr, nc, width, per_rec, n_rows)
    if data.shape[0] < 2:
        raise _fail(path, hdr.data_line, f"{data.shape[0]} u-row(s) of data; at least 2 are needed")
    if u_col is None:
        if n_rows is None:
            n_rows = data.shape[0]
        u = start + inc * np.arange(n_rows, dtype=np.float64)
    else:
        u = data[:, u_col] * u_scale
        bad = np.flatnonzero(~np.isfinite(u))
        if bad.size:
            raise _fail(path, f"u-row {bad[0] + 1}", "the reference line u is missing (NaN)")
        steps = np.diff(u)
        bad = np.flatnonzero(steps <= 0)
        if bad.size:
            raise _fail(path, f"u-row {bad[0] + 2}", f"u = {u[bad[0] + 1]:g} m is not after {u[bad[0]]:g} m: "
                                                     f"u must increase strictly")
    z = np.stack([data[:, c] * s for c, _, s, _ in sections], axis=1)
    z = _fill_nan(path, z)
    ref = np.zeros(u.size)
    if slope_col is not None:
        s = data[:, slope_col]
        bad = np.flatnonzero(~np.isfinite(s))
        if bad.size:
            raise _fail(path, f"u-row {bad[0] + 1}", "the reference line slope is missing (NaN)")
        ref = np.concatenate([[0.0], np.cumsum(0.5 * (s[1:] + s[:-1]) * np.diff(u))])
    ref = ref + rkey.get("REFERENCE_LINE_START_Z", 0.0)
    z = z + ref[:, None]
    if bank_col is not None:
        b = data[:, bank_col]
        bad = np.flatnonzero(~np.isfinite(b))
        if bad.size:
            raise _fail(path, f"u-row {bad[0] + 1}", "the reference line banking is missing (NaN)")
        z = z + b[:, None] * v[None, :]
    if not np.all(np.isfinite(z)) or np.max(np.abs(z)) > 1e6:
        raise _fail(path, hdr.data_line, "heights beyond 1e6 m (not a road)")
    return CrgData(u, v, z, fmt)


def _fill_nan(path, z):
    """NaN cells -> the nearest valid value of their u-row along v (the lower v on a tie)."""
    bad = ~np.isfinite(z)
    if not bad.any():
        return z
    empty = np.flatnonzero(bad.all(axis=1))
    if empty.size:
        raise _fail(path, f"u-row {empty[0] + 1}", "every long section is missing (NaN): nothing to fill it from")
    nv = z.shape[1]
    idx = np.arange(nv)
    out = z.copy()
    for i in np.flatnonzero(bad.any(axis=1)):
        good = idx[~bad[i]]
        nearest = good[np.argmin(np.abs(idx[:, None] - good[None, :]), axis=1)]
        out[i] = z[i, nearest]
    return out


def _text_field(path, lineno, col, text):
    t = text.strip()
    if t.startswith("*"):
        return math.nan
    if not t:
        raise _fail(path, lineno, f"field at column {col + 1} is blank (a missing value is written '*...')")
    return _number_rule(path, lineno, f"field at column {col + 1}", t, shown=len(t),
                        finite_hint=" (a missing value is '*...')")


def _text_rows(path, raw, hdr, nc, width, per_line, n_rows):
    text = raw[hdr.data_offset:].decode("latin-1")
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    lines = [ln.rstrip("\r") for ln in lines]
    while lines and not lines[-1].strip():
        lines.pop()
    per_row = -(-nc // per_line)
    first = hdr.data_line
    for k, ln in enumerate(lines):
        if len(ln.rstrip()) > 80:
            raise _fail(path, first + k, f"data record of {len(ln.rstrip())} characters; at most 80")
        if not ln.strip():
            raise _fail(path, first + k, "blank line inside the data")
    if len(lines) % per_row:
        raise _fail(path, first + len(lines) - 1, f"the last u-row is incomplete: {nc} values need {per_row} "
                                                  f"line(s) per u-row, the data have {len(lines)} lines (truncated?)")
    rows = len(lines) // per_row
    if n_rows is not None and rows != n_rows:
        raise _fail(path, first + len(lines) - 1, f"{rows} u-rows of data; the header's u range gives {n_rows}")
    out = np.empty((rows, nc))
    for r in range(rows):
        for c in range(nc):
            k = r * per_row + c // per_line
            a = (c % per_line) * width
            ln = lines[k]
            out[r, c] = _text_field(path, first + k, a, ln[a:a + width])
        last = r * per_row + per_row - 1  # the last line holds nothing beyond its fields
        tail = lines[last][(nc - (per_row - 1) * per_line) * width:]
        if tail.strip():
            raise _fail(path, first + last, f"text after the u-row's {nc} values: {tail.strip()[:20]!r}")
    return out


def _binary_rows(path, raw, hdr, nc, size, per_rec, n_rows):
    body = raw[hdr.data_offset:]
    rec = 80
    if len(body) % rec:
        raise _fail(path, f"byte {hdr.data_offset + len(body) - len(body) % rec}",
                    f"the binary data are {len(body)} bytes, not whole 80-byte records (truncated?)")
    vals = np.frombuffer(body, dtype=">f4" if size == 4 else ">f8").astype(np.float64)
    if n_rows is None:
        rows = vals.size // nc
        while rows > 0 and np.all(np.isnan(vals[(rows - 1) * nc:rows * nc])):
            rows -= 1  # whole padding rows
    else:
        rows = n_rows
        if vals.size < rows * nc:
            raise _fail(path, f"byte {hdr.data_offset + len(body)}", f"{vals.size} values; the header's u range "
                                                                     f"needs {rows} u-rows of {nc} (truncated?)")
    tail = vals[rows * nc:]
    if tail.size >= per_rec or not np.all(np.isnan(tail)):
        bad = int(np.flatnonzero(~np.isnan(tail))[0]) if (~np.isnan(tail)).any() else 0
        raise _fail(path, f"byte {hdr.data_offset + (rows * nc + bad) * size}",
                    f"{tail.size} values after the {rows} u-rows of {nc}; only NaN padding of the last record may follow")
    data = vals[:rows * nc].reshape(rows, nc)
    if np.isinf(data).any():
        i = int(np.flatnonzero(np.isinf(data.ravel()))[0])
        raise _fail(path, f"byte {hdr.data_offset + i * size}", "an infinite value (a missing one is NaN)")
    return data


def read_crg(path, v: float = 0.0, dx: float | None = None):
    """The profile of an OpenCRG file along lateral position `v` (m) as a `road.Profile`.

    Resampled by `road.sampled` onto a uniform grid from the first u (default spacing
    `min(0.5 mm, increment)`). Raises `ValueError` naming the file, line and rule.
    """
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"crg_v = {v!r} must be a finite number (m)")
    d = parse(path)
    lo, hi = float(d.v[0]), float(d.v[-1])
    if not lo - 1e-12 <= v <= hi + 1e-12:
        raise ValueError(f"crg_v = {v:g} m lies outside the long sections of {path} ({lo:g} .. {hi:g} m)")
    try:
        return profiles.sampled(d.u, d.profile_z(float(v)), dx=dx)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None
