"""What the text readers (OpenCRG, RDF, TYDEX, the CSV files) share: their one-line errors and number rule.

Every malformed file is refused with a `ValueError` whose one line names the file, the line
and the rule (`FILE: line N: RULE`); the command line maps it to exit status 2.
"""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np

#: A number as these formats write it: decimal or exponent form, Fortran's `D` exponent allowed.
NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eEdD][+-]?\d+)?$")


def fail(path, line, rule) -> ValueError:
    """The error for `rule` broken at `line` (a line number, or a text such as "header") of `path`."""
    where = f"line {line}" if isinstance(line, int) else line
    return ValueError(f"{path}: {where}: {rule}")


def number(path, line, what, text, shown: int = 40, finite_hint: str = "") -> float:
    """`text` as a finite float (see `NUMBER`), else the error naming `what` and the text
    (`finite_hint` follows the rule for a non-finite value, e.g. how the format marks a gap)."""
    t = text.strip()
    if not NUMBER.match(t):
        raise fail(path, line, f"{what} = {t[:shown]!r} is not a number")
    v = float(t.replace("d", "e").replace("D", "e"))
    if not math.isfinite(v):
        raise fail(path, line, f"{what} = {t[:shown]!r} must be finite{finite_hint}")
    return v


def read_bytes(path, kind: str) -> bytes:
    """The file's bytes; a folder given for a file is refused naming `kind` ("an OpenCRG file")."""
    try:
        return Path(path).read_bytes()
    except IsADirectoryError:
        raise ValueError(f"{path}: is a folder, not {kind}") from None


def cell_text(text: str, limit: int = 40) -> str:
    """`repr` of a CSV cell for a message, shortened when long."""
    return repr(text) if len(text) <= limit else f"{text[:limit]!r}... ({len(text)} characters)"


def csv_columns(path, columns, where: str, empty: str, missing) -> dict[str, np.ndarray]:
    """The named `columns` of a CSV file as float arrays.

    Rows that are empty, blank or start with `#` are left out; the first row left is the header
    (cells stripped). Every cell of a named column must be a finite number. Errors are one line
    starting with `where` (the file, or the flag and the file): `empty` when no row is left,
    `missing(names, header)` for absent columns, else `line N: COLUMN = CELL is not a number`
    (N the file's line)."""
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        try:
            rows = [(n, r) for n, r in enumerate(reader, start=1)
                    if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
        except csv.Error as e:  # a cell longer than csv.field_size_limit(), ...
            raise ValueError(f"{where}: line {reader.line_num}: not readable as CSV ({e})") from None
        except UnicodeDecodeError as e:
            raise ValueError(f"{where}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    if not rows:
        raise ValueError(f"{where}: {empty}")
    header = [h.strip() for h in rows[0][1]]
    absent = [c for c in columns if c not in header]
    if absent:
        raise ValueError(f"{where}: {missing(absent, header)}")
    idx = {c: header.index(c) for c in columns}
    out = {c: [] for c in columns}
    for n, r in rows[1:]:
        for c in columns:
            cell = r[idx[c]].strip() if idx[c] < len(r) else ""
            try:
                v = float(cell)
            except ValueError:
                raise ValueError(f"{where}: line {n}: {c} = {cell_text(cell)} is not a number") from None
            if not math.isfinite(v):
                raise ValueError(f"{where}: line {n}: {c} = {cell_text(cell)} must be finite")
            out[c].append(v)
    return {c: np.asarray(v, dtype=float) for c, v in out.items()}
