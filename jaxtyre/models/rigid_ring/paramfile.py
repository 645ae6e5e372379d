"""Parameter files: TOML, SI units, names as in `params.PARAM_NAMES` / `QUARTER_CAR_NAMES`.

A file is a flat table of `name = number`; the names may also sit in an
optional `[tyre]` table (tyre names only) and `[quarter_car]` table
(quarter-car names only), merged with the flat ones. A file may hold any subset
of the names: it is a set of overrides. An optional `[geometry]` table holds the
enveloping geometry in MF-Swift's dimensionless form (`models.rigid_ring_ratios`:
`ellips_length`, `ellips_height`, `ellips_order`, `ellips_shift`, `q_ra1`, `q_ra2`); where
it is given, the cams and the contact half length are rebuilt from it at the run's load
(over the flat `a_e`, `b_e`, `c_e`, `l_s`, `a_half`).

```toml
# written by jaxtyre
k_x = 1354447.0
c_x = 1354.447
[quarter_car]
k_susp = 31675.0
```

Every error is a `ValueError` with one line naming the file, the key and value,
and the rule, for example `params.toml: k_x = -5 must be > 0`.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import tomllib

from .params import (
    PARAM_NAMES,
    QUARTER_CAR_NAMES,
    RATIO_NAMES,
    QuarterCarParams,
    TyreParams,
    _short,
    check_ratio,
    check_value,
)

_KNOWN = PARAM_NAMES + QUARTER_CAR_NAMES
_TABLES = {"tyre": PARAM_NAMES, "quarter_car": QUARTER_CAR_NAMES, "geometry": RATIO_NAMES}


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _checked(name: str, value) -> float:
    """check_value, with its message reworded as `name = value <rule>`.

    Strings and booleans are refused here (check_value would read "1e5" and True
    as numbers); numpy / JAX scalars are accepted.
    """
    if isinstance(value, (bool, str, bytes)):
        raise ValueError(f"{name} = {_short(value)} is not a number")
    if name in RATIO_NAMES:
        return check_ratio(name, value)
    try:
        return check_value(name, value)
    except ValueError as e:
        raise ValueError(str(e).removeprefix("parameter ")) from None


def _unknown(name: str, known) -> ValueError:
    return ValueError(f"unknown parameter {name!r} (known: {', '.join(known)})")


def load_params_file(path) -> dict[str, float]:
    """Read a parameter file; return {name: value} (floats), every value checked."""
    where = os.fspath(path)
    try:
        with open(where, "rb") as fh:
            data = tomllib.load(fh)
    except OSError as e:
        raise ValueError(f"{where}: cannot read ({e.strerror or e})") from None
    except UnicodeDecodeError as e:
        raise ValueError(f"{where}: not UTF-8 text ({_one_line(e)})") from None
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{where}: TOML syntax error: {_one_line(e)}") from None
    except ValueError:  # tomllib's int() of an integer of more digits than Python converts
        raise ValueError(f"{where}: not readable as TOML: an integer has more than "
                         f"{sys.get_int_max_str_digits()} digits (every parameter must be a finite float)") from None

    out: dict[str, float] = {}

    def add(name, value, known):
        if name not in known:
            raise _unknown(name, known)
        if name in out:
            raise ValueError(f"{name} is given twice (flat and in a table)")
        out[name] = _checked(name, value)

    try:
        for key, value in data.items():
            if isinstance(value, dict):
                if key not in _TABLES:
                    raise ValueError(
                        f"unknown table [{key}] (allowed: {', '.join(f'[{t}]' for t in _TABLES)})"
                    )
                for name, v in value.items():
                    if isinstance(v, dict):
                        raise ValueError(f"nested table [{key}.{name}] is not allowed")
                    add(name, v, _TABLES[key])
            else:
                add(key, value, _KNOWN)
    except ValueError as e:
        raise ValueError(f"{where}: {_one_line(e)}") from None
    return out


def apply_overrides(
    tyre: TyreParams, qc: QuarterCarParams | None, overrides: dict
) -> tuple[TyreParams, QuarterCarParams | None]:
    """Copies of `tyre` and `qc` with `overrides` ({name: value}) applied, names and values checked."""
    tyre_changes, qc_changes = {}, {}
    for name, value in overrides.items():
        if name in PARAM_NAMES:
            tyre_changes[name] = _checked(name, value)
        elif name in QUARTER_CAR_NAMES:
            if qc is None:
                raise ValueError(
                    f"{name} = {_short(value)} is a quarter-car parameter, but there is no quarter car to apply it to"
                )
            qc_changes[name] = _checked(name, value)
        elif name in RATIO_NAMES:
            continue  # the geometry: `models.rigid_ring_ratios.apply_ratios`, at the run's load
        else:
            raise _unknown(name, _KNOWN)
    new_tyre = tyre.replace(**tyre_changes) if tyre_changes else tyre
    new_qc = qc.replace(**qc_changes) if qc_changes else qc
    return new_tyre, new_qc


def write_params_file(path, tyre: TyreParams, qc: QuarterCarParams | None = None, header_comment: str = "",
                      geometry: dict | None = None, comments: dict | None = None) -> None:
    """Write `tyre` (and `qc`) as a flat TOML parameter file, atomically; `geometry` (the six
    ratios) as its `[geometry]` table; `comments` {name: text}: a TOML comment after that name's
    value on its line (`k_x = 1354447.0  # +- 3.1 %`; one line of text), nothing else changed.

    Values are written with `repr`, so `load_params_file` gives back exactly the
    same floats. The text goes to a temporary file in the same folder, which is
    then renamed over `path` (`os.replace`): a reader never sees half a file.
    """
    notes = {n: _one_line(c) for n, c in (comments or {}).items()}

    def noted(n, text):
        return f"{text}  # {notes[n]}" if notes.get(n) else text

    lines = [f"# {line}".rstrip() for line in header_comment.splitlines()]
    lines.append("# jaxtyre parameter file: SI units, names as in jaxtyre.models.rigid_ring.params")
    # repr is the shortest text that reads back as the same double, and valid
    # TOML for every finite float ("1e-05", "261347.0", "1e+16").
    target = os.fspath(path)
    if isinstance(tyre, TyreParams):
        values = {n: getattr(tyre, n) for n in PARAM_NAMES}
        if qc is not None:
            values.update({n: getattr(qc, n) for n in QUARTER_CAR_NAMES})
        try:
            lines += [noted(n, f"{n} = {_checked(n, v)!r}") for n, v in values.items()]
            if geometry:
                lines += ["", "# the enveloping geometry, dimensionless (MF-Swift's [CONTACT_PATCH] form): the cams",
                          "# and the contact half length above are rebuilt from it at the run's load", "[geometry]"]
                lines += [noted(n, f"{n} = {_checked(n, geometry[n])!r}") for n in RATIO_NAMES]
        except ValueError as e:
            raise ValueError(f"{target}: not written: {e}") from None
    else:  # another model's parameters (the flexible ring's): every field, as it is
        lines.append(f"# model parameters: {type(tyre).__name__}")
        for n, v in vars(tyre).items():
            v = int(v) if isinstance(v, int) else float(v)
            if not math.isfinite(v):
                raise ValueError(f"{target}: not written: {n} = {v!r} must be finite")
            lines.append(noted(n, f"{n} = {v!r}"))
    text = "\n".join(lines) + "\n"

    folder = os.path.dirname(os.path.abspath(target))
    fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + os.path.basename(target) + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes it 0600; a parameter file is for sharing
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
