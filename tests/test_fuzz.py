"""Property-based fuzzing of every input reader and every numeric option (issue 16, item 3).

The contract (design.md): bad input ends a command with exit status 2 and ONE line on
stderr naming the value and the rule; no traceback; nothing half-written in --out.
A simulation that runs but fails ends with exit status 3.

Three layers:

1. the readers as library functions (`paramfile.load_params_file`, `road.profiles.from_csv`,
   `measurement.read_measured`, `measurement.parse_measured_arg`, `identify.load_bounds`):
   random valid files parse and give the written values back; random corruptions of valid
   files (byte flips, truncation, NaN / inf / huge / negative numbers, duplicated or missing
   columns, unsorted rows, non-UTF-8 bytes, empty files, wrong TOML types ...) either parse or
   raise an error the CLI maps to exit 2 (`CLI_ERRORS`) with a one-line message;
2. a few corrupted files through the command line (`simulate --road`, `simulate --params`,
   `simulate --tyre FILE.toml`, `fit --measured`, `fit --bounds`);
3. every numeric option of `simulate`, `fit` and `modes` with random values (negative, zero,
   nan, inf, huge, tiny, not a number): the command runs, or exits 2 with one stderr line
   naming the flag; a value the contract forbids (non-finite, negative) must give 2.

Hypothesis runs derandomized without an example database, so every machine tries the same
cases. The draws lean on values that are rejected before any simulation, and the few valid
ones are cheap (`--model rrt7`, 0.05 s, tiny fits), so the file runs in about a minute.

Known bugs found by this file are `xfail(strict=True)` tests at the end, each with its minimal
reproducer; the property tests leave those regions out of their draws (`KNOWN BUG` comments)
so that they stay green. When a bug is fixed its xfail test passes, pytest reports the strict
XPASS as a failure: then delete the marker and widen the draw again. No bug is open now: the
`test_bug_*` tests are the reproducers of fixed ones, kept as regression tests (`_strict_bug`
and the `below` / `above` / `negative` exclusions are there for the next one). A warning
(RuntimeWarning, UserWarning) counts as a stderr line of its own, as it would on a terminal.

`test_zz_report` prints how many cases were tried per reader and per option.
"""

from __future__ import annotations

import collections
import io
import math
import os
import re
import tempfile
import warnings
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import jax
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxtyre.cli import main
from jaxtyre.identify import load_bounds
from jaxtyre.measurement import REQUIRED, TEST_OPTIONS, parse_measured_arg, read_measured
from jaxtyre.models.rigid_ring.paramfile import load_params_file, write_params_file
from jaxtyre.models.rigid_ring.params import MAY_BE_ZERO, PARAM_NAMES, QUARTER_CAR_NAMES
from jaxtyre.road.profiles import DEFAULT_DX, from_csv
from jaxtyre.models.rigid_ring.tyres import tyre

# Start JAX's backend outside any captured stream (as test_cli.py): a one-time start-up
# warning must not count as a line of a command's stderr.
jax.devices()

#: what `jaxtyre.cli.main` turns into exit status 2 (its `except` clause)
CLI_ERRORS = (ValueError, FileNotFoundError, IsADirectoryError, PermissionError)
#: exit statuses a command may end with: done, bad input, simulation failed
ALLOWED_STATUS = {0, 2, 3}
#: tried cases, per reader / option ("what" -> count), and their outcomes
COUNTS: collections.Counter = collections.Counter()
OUTCOMES: dict = collections.defaultdict(collections.Counter)

_SETTINGS = dict(deadline=None, derandomize=True, database=None, print_blob=False,
                 suppress_health_check=list(HealthCheck))


def fuzz(n: int):
    """Hypothesis settings: `n` examples, deterministic on every machine, no time limit per case."""
    return settings(max_examples=n, **_SETTINGS)


_TMP = Path(tempfile.mkdtemp(prefix="jaxtyre-fuzz-"))
_serial = iter(range(10**9))


def fresh(suffix: str = "") -> Path:
    """A new path (not created) in this module's scratch folder."""
    return _TMP / f"f{next(_serial)}{suffix}"


def write_bytes(data: bytes, suffix: str) -> Path:
    p = fresh(suffix)
    p.write_bytes(data)
    return p


def count(what: str, outcome: str) -> None:
    COUNTS[what] += 1
    OUTCOMES[what][outcome] += 1


# ----------------------------------------------------------------------------- the reader contract

def read_or_reject(fn, *args):
    """`fn(*args)`, or the message of an error the CLI maps to exit 2 (one line, not empty).

    Any other exception propagates: that is the bug this file looks for.
    """
    try:
        return "ok", fn(*args)
    except CLI_ERRORS as e:
        msg = str(e)
        assert msg.strip(), f"{type(e).__name__} without a message"
        assert len(msg.strip().splitlines()) == 1, f"message of more than one line: {msg!r}"
        return "rejected", msg


# ----------------------------------------------------------------------------- corruptions

_NUMBER = re.compile(rb"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")

#: numbers and not-numbers put in place of a number in a CSV cell
CSV_SPECIALS = [b"nan", b"NaN", b"-nan", b"inf", b"-inf", b"Infinity", b"1e999", b"-1e999", b"1e300",
                b"-1e300", b"-1", b"-0.001", b"0", b"-0", b"5e-324", b"1e-320", b"", b" ", b"abc",
                b"1,5", b'"1"', b"0x10", b"1_0", b"\xd9\xa1", b"1e", b"--1", b"1.2.3", b"\t", b"1e308", b"-1e308",
                b"1.7976931348623157e308", b"-1.7976931348623157e308"]
#: TOML values put in place of a value: wrong types, non-finite, negative, huge
TOML_SPECIALS = [b'"1e5"', b"'x'", b"true", b"false", b"[1.0, 2.0]", b"[]", b"{ a = 1 }", b"1979-05-27",
                 b"07:32:00", b"1979-05-27T07:32:00Z", b"nan", b"-nan", b"inf", b"+inf", b"-inf", b"-1.0",
                 b"-1", b"0", b"0.0", b"-0.0", b"1e400", b"-1e400", b"1e308", b"5e-324", b"0x1F", b"0o17",
                 b"0b11", b"1_000", b"9223372036854775807", b"-9223372036854775808", b"[1, 'a']",
                 b"[2.0, 1.0]", b"[1.0]", b"[1.0, 2.0, 3.0]", b"[0, 1]", b"[-1, 1]", b"[nan, 1.0]",
                 b"[1.0, inf]", b"[true, false]", b"[1, 1e400]", b""]
#: integers beyond float range (and beyond Python's 4300-digit int() limit), drawn for TOML files
TOML_HUGE_INTS = [b"1" + b"0" * 400, b"-1" + b"0" * 400, b"1" + b"0" * 5000]
NON_UTF8 = [b"\xff", b"\xfe\xff", b"\xc3\x28", b"\x80", b"\xed\xa0\x80", b"\xf4\x90\x80\x80"]


@st.composite
def corrupted(draw, data: bytes, toml: bool, extra_values=()):
    """`data` with one to three random corruptions (and the names of what was done).

    `extra_values` are drawn besides the TOML / CSV specials where a number is replaced.
    """
    done = []
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(
            ["flip", "truncate", "number", "insert", "non_utf8", "nul", "empty", "dup_line", "drop_line",
             "swap_lines", "bom", "crlf"] + (["toml_value", "dup_key", "unknown_key", "table"] if toml
                                               else ["dup_column", "drop_column", "rename_column"])))
        done.append(kind)
        lines = data.split(b"\n")
        if kind == "flip" and data:
            i = draw(st.integers(0, len(data) - 1))
            data = data[:i] + bytes([draw(st.integers(0, 255))]) + data[i + 1:]
        elif kind == "truncate":
            data = data[:draw(st.integers(0, len(data)))]
        elif kind == "number":
            hits = list(_NUMBER.finditer(data))
            if hits:
                m = hits[draw(st.integers(0, len(hits) - 1))]
                new = draw(st.sampled_from((TOML_SPECIALS if toml else CSV_SPECIALS) + list(extra_values)))
                data = data[:m.start()] + new + data[m.end():]
        elif kind == "insert":
            i = draw(st.integers(0, len(data)))
            data = data[:i] + draw(st.binary(min_size=1, max_size=6)) + data[i:]
        elif kind == "non_utf8":
            i = draw(st.integers(0, len(data)))
            data = data[:i] + draw(st.sampled_from(NON_UTF8)) + data[i:]
        elif kind == "nul":
            i = draw(st.integers(0, len(data)))
            data = data[:i] + b"\x00" + data[i:]
        elif kind == "empty":
            data = draw(st.sampled_from([b"", b"\n", b"   \n\n", b"#\n", b"\xef\xbb\xbf"]))
        elif kind in ("dup_line", "drop_line", "swap_lines") and lines:
            i, j = draw(st.integers(0, len(lines) - 1)), draw(st.integers(0, len(lines) - 1))
            if kind == "dup_line":
                lines.insert(j, lines[i])
            elif kind == "drop_line":
                del lines[i]
            else:
                lines[i], lines[j] = lines[j], lines[i]
            data = b"\n".join(lines)
        elif kind == "bom":
            data = b"\xef\xbb\xbf" + data
        elif kind == "crlf":
            data = data.replace(b"\n", b"\r\n")
        elif kind == "toml_value":
            idx = [k for k, ln in enumerate(lines) if b"=" in ln]
            if idx:
                k = draw(st.sampled_from(idx))
                key = lines[k].split(b"=", 1)[0]
                lines[k] = key + b"= " + draw(st.sampled_from(TOML_SPECIALS + list(extra_values)))
                data = b"\n".join(lines)
        elif kind == "dup_key":
            idx = [k for k, ln in enumerate(lines) if b"=" in ln]
            if idx:
                lines.append(lines[draw(st.sampled_from(idx))])
                data = b"\n".join(lines)
        elif kind == "unknown_key":
            data += b"\n" + draw(st.sampled_from([b"k_zz = 1.0", b"x = 1", b'"k z" = 2.0', b"K_X = 1.0"])) + b"\n"
        elif kind == "table":
            data = draw(st.sampled_from([b"[tyre]\n", b"[quarter_car]\n", b"[other]\n", b"[tyre.sub]\n",
                                         b"[[tyre]]\n", b"[tyre]\nk_susp = 1.0\n", b"[quarter_car]\nk_x = 1.0\n"])) + data
        elif kind in ("dup_column", "drop_column", "rename_column"):
            rows = [ln.split(b",") for ln in lines]
            width = max(len(r) for r in rows)
            j = draw(st.integers(0, width - 1))
            if kind == "dup_column":
                rows = [r[:j + 1] + r[j:j + 1] + r[j + 1:] for r in rows]
            elif kind == "drop_column":
                rows = [r[:j] + r[j + 1:] for r in rows]
            else:
                hdr = next((r for r in rows if r and not r[0].lstrip().startswith(b"#")), None)
                if hdr is not None and j < len(hdr):
                    hdr[j] = draw(st.sampled_from([b"", b"x_m", b"z_m", b"t_s", b"Fx_N", b"Fz_N", b" X_M",
                                                   b"x_m ", b'"x_m"', b"x-m"]))
            data = b"\n".join(b",".join(r) for r in rows)
    return data, tuple(done)


def fmt_float(draw, v: float) -> str:
    """A text for the float `v` that reads back as the same double, in one of several spellings."""
    if v.is_integer() and abs(v) < 2**53 and draw(st.booleans()):
        return str(int(v))
    return draw(st.sampled_from([repr(v), f"{v:.17g}", f"{v:.17e}"]))


# ----------------------------------------------------------------------------- parameter TOML

def _param_value(name):
    hi = 5.0 if name == "mu" else 1e9
    lo = 0.0 if name in MAY_BE_ZERO else 1e-9
    return st.floats(min_value=lo, max_value=hi, allow_nan=False, allow_infinity=False)


@st.composite
def param_files(draw):
    """(TOML text, {name: value}): a random valid parameter file."""
    names = draw(st.lists(st.sampled_from(PARAM_NAMES + QUARTER_CAR_NAMES), unique=True, max_size=12))
    values = {n: draw(_param_value(n)) for n in names}
    flat, tables = [], {"tyre": [], "quarter_car": []}
    for n, v in values.items():
        line = f"{n} = {fmt_float(draw, v)}" + draw(st.sampled_from(["", "  # SI", "\t"]))
        if draw(st.booleans()):
            flat.append(line)
        else:
            tables["tyre" if n in PARAM_NAMES else "quarter_car"].append(line)
    text = "# jaxtyre fuzz\n" + "\n".join(flat) + "\n"
    for t, lines in tables.items():
        if lines or draw(st.booleans()):
            text += f"\n[{t}]\n" + "\n".join(lines) + "\n"
    return text, values


@fuzz(60)
@given(param_files())
def test_params_file_valid_round_trip(case):
    text, values = case
    how, got = read_or_reject(load_params_file, write_bytes(text.encode(), ".toml"))
    count("reader load_params_file (valid)", how)
    assert how == "ok", got
    assert got == values  # exactly the floats written


@fuzz(150)
@given(st.data())
def test_params_file_corrupted(data):
    text, _ = data.draw(param_files())
    bad, kinds = data.draw(corrupted(text.encode(), toml=True, extra_values=TOML_HUGE_INTS))
    how, got = read_or_reject(load_params_file, write_bytes(bad, ".toml"))
    count("reader load_params_file (corrupted)", how)
    if how == "ok":
        assert set(got) <= set(PARAM_NAMES + QUARTER_CAR_NAMES)
        assert all(isinstance(v, float) and math.isfinite(v) and v >= 0 for v in got.values()), got


def test_params_file_missing_and_folder():
    for p in (fresh(".toml"), _TMP):
        how, msg = read_or_reject(load_params_file, p)
        count("reader load_params_file (corrupted)", how)
        assert how == "rejected"


# ----------------------------------------------------------------------------- road CSV

@st.composite
def road_files(draw):
    """(CSV text, x, z): a random valid road file (other columns, comments, blank lines, spaces)."""
    n = draw(st.integers(2, 40))
    x0 = draw(st.floats(-10.0, 10.0, allow_nan=False))
    steps = draw(st.lists(st.floats(1e-3, 0.05), min_size=n - 1, max_size=n - 1))
    x = np.asarray([x0] + list(x0 + np.cumsum(steps)))
    if not np.all(np.diff(x) > 0):
        x = x0 + 1e-3 * np.arange(n)
    z = np.asarray(draw(st.lists(st.floats(-0.05, 0.05, allow_nan=False), min_size=n, max_size=n)))
    cols = draw(st.permutations(["x_m", "z_m"] + draw(st.lists(st.sampled_from(["y_m", "note", "t_s"]),
                                                                unique=True))))
    pad = draw(st.sampled_from(["", " ", "  "]))
    lines = [",".join(pad + c for c in cols)]
    for xi, zi in zip(x, z):
        cell = {"x_m": fmt_float(draw, float(xi)), "z_m": fmt_float(draw, float(zi)), "y_m": "0.0",
                "note": "ok", "t_s": "1"}
        lines.append(",".join(pad + cell[c] + pad for c in cols))
    for _ in range(draw(st.integers(0, 3))):
        lines.insert(draw(st.integers(0, len(lines))), draw(st.sampled_from(["# comment", "", " ", ",,"])))
    return "\n".join(lines) + draw(st.sampled_from(["", "\n"])), x, z


@fuzz(60)
@given(road_files())
def test_road_csv_valid(case):
    text, x, z = case
    how, prof = read_or_reject(from_csv, write_bytes(text.encode(), ".csv"))
    count("reader road from_csv (valid)", how)
    assert how == "ok", prof
    zg = np.asarray(prof.z)
    xg = prof.x0 + prof.dx * np.arange(zg.size)
    assert prof.x0 == x[0]
    assert prof.dx == min(DEFAULT_DX, float(np.median(np.diff(x))))
    assert xg[-1] >= x[-1] - 1e-9 * max(1.0, abs(x[-1]))
    np.testing.assert_allclose(zg, np.interp(xg, x, z), rtol=0, atol=1e-12)  # linear resampling


@fuzz(150)
@given(st.data())
def test_road_csv_corrupted(data):
    text, _, _ = data.draw(road_files())
    bad, kinds = data.draw(corrupted(text.encode(), toml=False))
    how, prof = read_or_reject(from_csv, write_bytes(bad, ".csv"))
    count("reader road from_csv (corrupted)", how)
    if how == "ok":
        assert np.all(np.isfinite(np.asarray(prof.z)))


# ----------------------------------------------------------------------------- measured CSV

@st.composite
def measured_files(draw):
    """(CSV text, {column: array}): a random valid measured test."""
    n = draw(st.integers(10, 60))
    t0 = draw(st.sampled_from([0.0, 0.0, 1e-3, 0.1]))
    dt = draw(st.sampled_from([1e-4, 5e-4, 1e-3]))
    t = t0 + dt * np.arange(n)
    big = st.floats(-1e12, 1e12, allow_nan=False)
    cols = {"t_s": t, "Fx_N": np.asarray(draw(st.lists(big, min_size=n, max_size=n))),
            "Fz_N": np.asarray(draw(st.lists(big, min_size=n, max_size=n)))}
    names = draw(st.permutations(list(REQUIRED) + draw(st.lists(st.sampled_from(["x_m", "z_axle_m", "note"]),
                                                                 unique=True))))
    lines = [",".join(names)]
    for i in range(n):
        lines.append(",".join(fmt_float(draw, float(cols[c][i])) if c in cols else "0" for c in names))
    for _ in range(draw(st.integers(0, 2))):
        lines.insert(draw(st.integers(1, len(lines))), draw(st.sampled_from(["# comment", ""])))
    return "\n".join(lines) + "\n", cols


@fuzz(60)
@given(measured_files())
def test_measured_csv_valid_round_trip(case):
    text, cols = case
    how, got = read_or_reject(read_measured, str(write_bytes(text.encode(), ".csv")))
    count("reader read_measured (valid)", how)
    assert how == "ok", got
    for c in REQUIRED:
        np.testing.assert_array_equal(got[c], cols[c])


@fuzz(150)
@given(st.data())
def test_measured_csv_corrupted(data):
    text, _ = data.draw(measured_files())
    bad, kinds = data.draw(corrupted(text.encode(), toml=False))
    how, got = read_or_reject(read_measured, str(write_bytes(bad, ".csv")))
    count("reader read_measured (corrupted)", how)
    if how == "ok":
        t = got["t_s"]
        assert t.size >= 10 and t[0] >= 0 and np.all(np.diff(t) > 0)
        assert all(np.all(np.isfinite(got[c])) for c in REQUIRED)


def _option_value(kind):
    if kind is float:
        return st.floats(allow_nan=False, allow_infinity=False).map(repr)
    if kind is int:
        return st.integers(-10**6, 10**6).map(str)
    return st.text(st.characters(blacklist_characters=",", blacklist_categories=("Cs",)), max_size=10)


@st.composite
def measured_args(draw):
    """("file.csv@k=v,...", path, {key: value}): a random valid `--measured` argument."""
    path = draw(st.text(st.characters(blacklist_characters="@", blacklist_categories=("Cs",)), min_size=1,
                        max_size=20))
    keys = draw(st.lists(st.sampled_from(list(TEST_OPTIONS)), unique=True, max_size=5))
    texts = {k: draw(_option_value(TEST_OPTIONS[k])) for k in keys}
    arg = path + ("@" + ",".join(f"{k.replace('_', '-') if draw(st.booleans()) else k}={v}"
                                 for k, v in texts.items()) if keys else "")
    return arg, path, {k: TEST_OPTIONS[k](v) for k, v in texts.items()}


@fuzz(150)
@given(measured_args())
def test_measured_arg_valid_round_trip(case):
    arg, path, opts = case
    how, got = read_or_reject(parse_measured_arg, arg)
    count("reader parse_measured_arg (valid)", how)
    assert how == "ok", got
    assert got == (path, opts)


@fuzz(150)
@given(st.one_of(st.text(max_size=60),
                 st.tuples(measured_args(), st.text(max_size=8), st.integers(0, 80))
                 .map(lambda t: t[0][0][:t[2]] + t[1] + t[0][0][t[2]:])))
def test_measured_arg_random(arg):
    how, got = read_or_reject(parse_measured_arg, arg)
    count("reader parse_measured_arg (random)", how)
    if how == "ok":
        path, opts = got
        assert set(opts) <= set(TEST_OPTIONS) and "@" not in path


# ----------------------------------------------------------------------------- --bounds TOML

@st.composite
def bounds_files(draw):
    names = draw(st.lists(st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True), unique=True, max_size=8))
    out, lines = {}, []
    for n in names:
        a = draw(st.floats(1e-9, 1e9))
        b = draw(st.floats(a, 1e12).filter(lambda v, a=a: v > a))
        out[n] = (a, b)
        lines.append(f"{n} = [{fmt_float(draw, a)}, {fmt_float(draw, b)}]")
    return "\n".join(lines) + "\n", out


@fuzz(60)
@given(bounds_files())
def test_bounds_valid_round_trip(case):
    text, bounds = case
    how, got = read_or_reject(load_bounds, str(write_bytes(text.encode(), ".toml")))
    count("reader load_bounds (valid)", how)
    assert how == "ok", got
    assert got == bounds


@fuzz(150)
@given(st.data())
def test_bounds_corrupted(data):
    text, _ = data.draw(bounds_files().filter(lambda c: c[1]))
    bad, kinds = data.draw(corrupted(text.encode(), toml=True, extra_values=TOML_HUGE_INTS))
    how, got = read_or_reject(load_bounds, str(write_bytes(bad, ".toml")))
    count("reader load_bounds (corrupted)", how)
    if how == "ok":
        assert all(0 < a < b and math.isfinite(b) for a, b in got.values())


# ----------------------------------------------------------------------------- the command line

#: warnings that a terminal would show as stderr lines of their own (pytest's capture hides them)
SHOWN_WARNINGS = (RuntimeWarning, UserWarning)


def cli(*args) -> tuple[int, str, str]:
    """Run `jaxtyre ARGS` in-process; (exit status, stdout, stderr), stderr with a line per warning."""
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            rc = main([str(a) for a in args])
        except SystemExit as e:  # argparse errors
            rc = e.code
    shown = "".join(f"{w.filename}:{w.lineno}: {w.category.__name__}: {' '.join(str(w.message).split())}\n"
                    for w in caught if issubclass(w.category, SHOWN_WARNINGS))
    return rc, out.getvalue(), err.getvalue() + shown


_MEMO: dict = {}

OUT_FILES = {"simulate": ("trace.csv", "summary.json", "trace.png"),
             "fit": ("fitted.toml", "history.csv", "summary.json", "fit.png"),
             "modes": ("modes.json",)}


def run_contract(args: list, names: tuple = ()) -> tuple[int, str]:
    """Run a command with a fresh --out and check the contract; (status, stderr).

    Status in {0, 2, 3}; no traceback; not 0: at most one stderr line; 2: exactly one line,
    naming one of `names` (flags or files), and --out not created (or left empty); 0: the
    command's files are there and no temporary file is left. A repeated command line is not
    run again (the cases that run a simulation are the slow ones).
    """
    key = tuple(args)
    if key in _MEMO:
        return _MEMO[key]
    out = fresh()
    rc, _, err = cli(*args, "--out", out)
    lines = err.strip().splitlines()
    where = f"jaxtyre {' '.join(map(str, args))}"
    assert "Traceback" not in err, f"{where}: traceback\n{err}"
    assert rc in ALLOWED_STATUS, f"{where}: exit status {rc}; stderr {err!r}"
    if rc != 0:
        assert len(lines) <= 1, f"{where}: {len(lines)} stderr lines: {err!r}"
    if rc == 2:
        assert len(lines) == 1 and lines[0].startswith("jaxtyre"), f"{where}: stderr {err!r}"
        msg = lines[0].replace("_", "-").lower()
        if names:
            assert any(n.replace("_", "-").lower() in msg for n in names), f"{where}: {lines[0]!r} names none of {names}"
        assert not out.exists() or not any(out.iterdir()), f"{where}: left {sorted(os.listdir(out))} in --out"
    if rc == 0:
        assert "Warning: " not in err, f"{where}: a warning on stderr: {err!r}"
        have = set(os.listdir(out))
        assert set(OUT_FILES[args[0]]) <= have, f"{where}: wrote only {sorted(have)}"
        assert not [f for f in have if f.endswith(".tmp")], f"{where}: temporary files left: {sorted(have)}"
    _MEMO[key] = (rc, err)
    return rc, err


def status_name(rc: int) -> str:
    return {0: "ran", 2: "exit 2", 3: "exit 3 (simulation failed)"}.get(rc, f"exit {rc}")


SIM = ["simulate", "--model", "rrt7", "--duration", "0.05"]


def _base_road_csv() -> bytes:
    x = np.arange(0.0, 0.4001, 0.005)
    z = np.where(np.abs(x - 0.2) < 0.02, 0.005 * np.cos((x - 0.2) / 0.02 * np.pi / 2) ** 2, 0.0)
    return ("x_m,z_m\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(x, z))).encode()


def _base_params_toml() -> bytes:
    p = tyre("frey_ps2", 5778.0)
    return (f"# overrides\nk_z = {1.1 * float(p.k_z)!r}\nc_vr = {1.1 * float(p.c_vr)!r}\n"
            f"[tyre]\nk_vr = {1.1 * float(p.k_vr)!r}\n").encode()


def _base_tyre_toml() -> bytes:
    p = fresh(".toml")
    write_params_file(p, tyre("frey_ps2", 5778.0))
    return p.read_bytes()


def _base_measured_csv() -> bytes:
    t = np.arange(101) / 2000.0
    fz = 5778.0 + 300.0 * np.exp(-(((t - 0.025) / 0.004) ** 2))
    fx = -200.0 * np.exp(-(((t - 0.022) / 0.003) ** 2)) + 200.0 * np.exp(-(((t - 0.028) / 0.003) ** 2))
    return ("t_s,x_m,Fx_N,Fz_N\n" + "".join(f"{float(a)!r},0.0,{float(b)!r},{float(c)!r}\n" for a, b, c in zip(t, fx, fz))).encode()


BASE_MEASURED = None


def base_measured() -> Path:
    global BASE_MEASURED
    if BASE_MEASURED is None:
        BASE_MEASURED = write_bytes(_base_measured_csv(), ".csv")
    return BASE_MEASURED


#: the cheapest fit: one free parameter, a population of 2, no generation, no refinement
FIT = ["fit", "--model", "rrt7", "--free", "k_z", "--population", "2", "--generations", "0",
       "--refine-steps", "0", "--no-progress"]


def fit_args(*extra, measured=None):
    return FIT + ["--measured", str(measured or base_measured())] + list(extra)


@fuzz(8)
@given(corrupted(_base_road_csv(), toml=False))
def test_cli_simulate_road_file(case):
    bad, kinds = case
    path = write_bytes(bad, ".csv")
    rc, _ = run_contract(SIM + ["--road", str(path)], names=("--road", path.name))
    count("cli simulate --road FILE.csv", status_name(rc))


@fuzz(8)
@given(corrupted(_base_params_toml(), toml=True, extra_values=TOML_HUGE_INTS))
def test_cli_simulate_params_file(case):
    bad, kinds = case
    path = write_bytes(bad, ".toml")
    rc, _ = run_contract(SIM + ["--params", str(path)], names=(path.name,))
    count("cli simulate --params FILE.toml", status_name(rc))


@fuzz(6)
@given(corrupted(_base_tyre_toml(), toml=True, extra_values=TOML_HUGE_INTS))
def test_cli_simulate_tyre_file(case):
    bad, kinds = case
    path = write_bytes(bad, ".toml")
    rc, _ = run_contract(SIM + ["--tyre", str(path)], names=("--tyre", path.name))
    count("cli simulate --tyre FILE.toml", status_name(rc))


@fuzz(4)
@given(corrupted(_base_measured_csv(), toml=False))
def test_cli_fit_measured_file(case):
    bad, kinds = case
    path = write_bytes(bad, ".csv")
    rc, _ = run_contract(fit_args(measured=path), names=("--measured", path.name))
    count("cli fit --measured FILE.csv", status_name(rc))


@fuzz(4)
@given(corrupted(b"k_z = [100000.0, 1000000.0]\n", toml=True, extra_values=TOML_HUGE_INTS))
def test_cli_fit_bounds_file(case):
    bad, kinds = case
    path = write_bytes(bad, ".toml")
    rc, _ = run_contract(fit_args("--bounds", path), names=("--bounds", path.name))
    count("cli fit --bounds FILE.toml", status_name(rc))


# ----------------------------------------------------------------------------- numeric options

NOT_NUMBERS = ["", " ", "abc", "1,5", "0x10", "1e", "--", "1.2.3", "½", "١"]
FLOAT_SPECIALS = ["nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e999", "-1e999", "0", "-0", "-0.0",
                  "-1", "-1e-300", "1e300", "-1e300", "1.7976931348623157e308", "5e-324", "2.2250738585072014e-308",
                  "1e-320", "1e30"] + NOT_NUMBERS
INT_SPECIALS = ["0", "-0", "-1", "-2", "-9223372036854775809", "1.5", "1e3", "nan", "inf", "-inf", "0x10",
                "9" * 5000] + NOT_NUMBERS

# Per option: (command line before the value, int or float, cheap valid values, extra draws).
# Extra draws are regions the contract decides (negative, huge, tiny) restricted where a
# valid value would be slow (long runs) or hits a known bug (KNOWN BUG comments).
NEG = st.floats(max_value=-0.0, allow_nan=False)
HUGE = st.floats(min_value=1e6, allow_nan=False)  # includes inf
TINY = st.floats(min_value=0.0, max_value=1e-6)
INF = st.just(math.inf)
RUMBLE = SIM + ["--road", "rumble"]
FLEX = ["simulate", "--model", "flexring", "--duration", "0.02"]


def without(args, flag):
    """`args` less `flag` and its value."""
    i = args.index(flag)
    return args[:i] + args[i + 2:]


def _with(args, flag, value):
    i = args.index(flag)
    return args[:i + 1] + [value] + args[i + 2:]


def _number(text):
    try:
        return float(text)
    except ValueError:
        return None


def below(limit):
    """Exclusion: a positive number below `limit`."""
    return lambda t: (v := _number(t)) is not None and 0 < v < limit


def above(limit):
    """Exclusion: a finite number at or above `limit`."""
    return lambda t: (v := _number(t)) is not None and math.isfinite(v) and v >= limit


def negative(t):
    return (v := _number(t)) is not None and v < 0


def out_of_int64(t):
    try:
        return not -2**63 <= int(t) < 2**63
    except ValueError:
        return False


FIT_REFINE = _with(FIT, "--refine-steps", "1")
# Per option: (command line before the value, int or float, cheap valid values, extra draws,
# exclusion). Extra draws are the regions the contract decides (negative, huge, tiny),
# restricted where a valid value would be slow (long runs, new compiles); the exclusion
# leaves out values that hit a known bug (see the KNOWN BUG comments and the xfail tests).
OPTIONS = {
    # simulate
    "speed": (SIM, float, ["10", "0"], [NEG, HUGE, TINY], None),
    "load": (SIM, float, ["5778", "4000"], [NEG, HUGE], None),
    "duration": (without(SIM, "--duration"), float, ["0.05", "0.001"], [NEG, HUGE, st.floats(0.0, 2e-4)],
                 None),
    "dt": (SIM, float, ["1e-4", "5e-5"], [NEG, HUGE, st.floats(0.0, 1e-9)], None),  # 1e-8 would run 5e6 steps
    "sample-rate": (SIM, float, ["2000", "1000"], [NEG, HUGE, TINY], None),
    "t-obstacle": (SIM, float, ["0.025"], [NEG, HUGE, TINY], None),
    "height": (SIM, float, ["0.0095", "0.02"], [NEG, HUGE, TINY], None),
    # HUGE starts at 1e6 m: a grid too long to build (a length of 1e3 .. 1e4 m would build one slowly)
    "length": (SIM, float, ["0.03"], [NEG, HUGE, TINY], None),
    "bevel": (SIM, float, ["0.001"], [NEG, HUGE, TINY], None),
    "depth": (RUMBLE, float, ["0.01"], [NEG, HUGE, TINY], None),
    "width": (RUMBLE, float, ["0.16"], [NEG, HUGE, TINY], None),
    # HUGE periods and counts of 1e7 and more: grids too long to build (as for --length)
    "period": (RUMBLE, float, ["0.4"], [NEG, HUGE, TINY], None),
    "count": (RUMBLE, int, ["1", "3"], [st.integers(max_value=0), st.integers(min_value=10**7)], None),
    # in-range --segments / --blocks are not drawn: one flexring compile costs ~25 s
    "segments": (FLEX, int, [], [st.integers(max_value=49), st.integers(min_value=361)], None),
    "blocks": (FLEX, int, [], [st.integers(max_value=0), st.integers(min_value=21)], None),
    # modes
    "modes load": (["modes", "--model", "rrt7"], float, ["5778", "1000"], [NEG, HUGE], None),
    # fit
    # a valid population other than 2 compiles a new evaluator (slow): not drawn
    "population": (without(FIT, "--population"), int, ["2"],
                   [st.integers(max_value=1), st.integers(min_value=10**6 + 1)], None),
    "generations": (without(FIT, "--generations"), int, ["0"], [st.integers(max_value=-1)], None),
    "refine-steps": (without(FIT, "--refine-steps"), int, ["0", "1"], [st.integers(max_value=-1)], None),
    "refine-patience": (FIT_REFINE, int, ["0", "10"], [st.integers(max_value=10**6 + 10)], None),
    "seed": (FIT, int, ["0", "7"], [st.integers(-2**70, 2**70)], None),
    "lr": (FIT_REFINE, float, ["3e-3"], [NEG, HUGE], None),
}
#: options whose value may be negative
SIGNED: set = set()
#: options whose forbidden values (non-finite, negative) are not yet rejected (known bugs)
UNCHECKED: set = set()
EXAMPLES = {"population": 5, "generations": 4, "refine-steps": 3, "refine-patience": 3, "seed": 4, "lr": 3,
            "segments": 10, "blocks": 10}


@st.composite
def option_values(draw, name):
    _, kind, valid, extra, exclude = OPTIONS[name]
    specials = INT_SPECIALS if kind is int else FLOAT_SPECIALS
    choices = [st.sampled_from(specials)] + [s.map(repr if kind is float else str) for s in extra]
    if valid:
        choices.append(st.sampled_from(valid))
    value = st.one_of(*choices)
    return draw(value.filter(lambda t: not exclude(t)) if exclude else value)


def _forbidden(name: str, kind, text: str) -> bool:
    """True where the contract says exit 2: not a number, non-finite, or negative (unsigned options)."""
    try:
        v = int(text) if kind is int else float(text)
    except ValueError:
        return True
    if kind is float and not math.isfinite(v):
        return True
    return v < 0 and name not in SIGNED and not (kind is float and v == 0)


def _option_test(name: str):
    base, kind, _, _, _ = OPTIONS[name]
    flag = name.split()[-1]

    @fuzz(EXAMPLES.get(name, 8))
    @given(value=option_values(name), joined=st.booleans())
    def test(value, joined):
        args = list(base) + ([f"--{flag}={value}"] if joined else [f"--{flag}", value])
        if base[0] == "fit":
            args += ["--measured", str(base_measured())]
        rc, err = run_contract(args, names=(flag,))
        count(f"option {base[0]} --{flag}", status_name(rc))
        if _forbidden(name, kind, value) and name not in UNCHECKED:
            assert rc == 2, f"jaxtyre {' '.join(args)}: exit {rc} for a forbidden value"

    test.__name__ = f"test_option_{name.replace(' ', '_').replace('-', '_')}"
    return test


for _name in OPTIONS:
    _t = _option_test(_name)
    globals()[_t.__name__] = _t
del _name, _t


# ----------------------------------------------------------------------------- known bugs (reproducers)

def _contract_holds(args, names=()):
    """True when `args` keeps the contract (run_contract's checks), False on the first breach."""
    _MEMO.pop(tuple(args), None)
    try:
        run_contract(args, names)
    except AssertionError:
        return False
    return True


def _strict_bug(reason):
    return pytest.mark.xfail(strict=True, reason=reason)


def test_bug_sample_rate_overflow():
    """Fixed (a strict xfail before): OverflowError traceback: jaxtyre simulate --model rrt7 --duration 10
    --sample-rate 1e308 (scenario.check_step: int(round(duration * sample_rate)) of inf)"""
    assert _contract_holds(["simulate", "--model", "rrt7", "--duration", "10", "--sample-rate", "1e308"])


def test_bug_cleat_huge_length():
    """Fixed (a strict xfail before): OverflowError traceback: jaxtyre simulate --model rrt7 --duration
    0.05 --length 1e308 (road.profiles._symmetric_grid: int(ceil(inf)))"""
    assert _contract_holds(SIM + ["--length", "1e308"], ("length",))


def test_bug_rumble_huge_period():
    """Fixed (a strict xfail before): OverflowError traceback: jaxtyre simulate --model rrt7 --duration
    0.05 --road rumble --period 1e308 (road.profiles._symmetric_grid: int(ceil(inf)))"""
    assert _contract_holds(RUMBLE + ["--period", "1e308"], ("period",))


def test_bug_rumble_tiny_depth():
    """Fixed (a strict xfail before): two stderr lines (numpy RuntimeWarning + error) and a message naming
    z, not --depth: jaxtyre simulate --model rrt7 --duration 0.05 --road rumble --depth 1e-320"""
    assert _contract_holds(RUMBLE + ["--depth", "1e-320"], ("depth",))


def test_bug_modes_tiny_load():
    """Fixed (a strict xfail before): message names neither --load nor its value ('Array must not contain
    infs or NaNs'): jaxtyre modes --model rrt7 --load 1e-300"""
    assert _contract_holds(["modes", "--model", "rrt7", "--load", "1e-300"], ("load",))


def test_bug_road_csv_span_overflow():
    r"""Fixed (a strict xfail before): OverflowError traceback: a road file whose x spans more than ~1e305
    m, printf 'x_m,z_m\n-1e308,0\n1e308,0\n' > r.csv; jaxtyre simulate --model rrt7 --road r.csv
    (road.profiles.sampled: int(ceil(inf)))"""
    path = write_bytes(b"x_m,z_m\n-1e308,0\n1e308,0\n", ".csv")
    how, _ = read_or_reject(from_csv, path)
    assert how == "rejected"
    assert _contract_holds(SIM + ["--road", str(path)], ("--road", path.name))


def test_bug_road_csv_huge_field():
    """Fixed (a strict xfail before): csv.Error traceback: a cell over 131072 characters, python -c
    "print('x_m,z_m'); print('0,' + '1'*200000); print('1,0')" > r.csv; jaxtyre simulate --model rrt7
    --road r.csv"""
    path = write_bytes(b"x_m,z_m\n0," + b"1" * 200_000 + b"\n1,0\n", ".csv")
    assert read_or_reject(from_csv, path)[0] == "rejected"


def test_bug_measured_csv_huge_field():
    """Fixed (a strict xfail before): csv.Error traceback: a cell over 131072 characters in a measured
    file, jaxtyre fit --measured m.csv (m.csv: t_s,Fx_N,Fz_N then a row with a 200000-digit Fx_N)"""
    rows = b"t_s,Fx_N,Fz_N\n" + b"".join(b"%d,0,5000\n" % i for i in range(12))
    path = write_bytes(rows.replace(b"1,0,5000", b"1," + b"1" * 200_000 + b",5000", 1), ".csv")
    assert read_or_reject(read_measured, str(path))[0] == "rejected"


def test_bug_toml_huge_integer_params():
    """Fixed (a strict xfail before): OverflowError traceback: an integer beyond float range in a parameter
    file, python -c "print('k_z = 1' + '0'*400)" > p.toml; jaxtyre simulate --params p.toml
    (paramfile/params.check_value: float(int))"""
    path = write_bytes(b"k_z = 1" + b"0" * 400 + b"\n", ".toml")
    assert read_or_reject(load_params_file, path)[0] == "rejected"
    assert _contract_holds(SIM + ["--params", str(path)], (path.name,))


def test_bug_toml_huge_integer_bounds():
    """Fixed (a strict xfail before): OverflowError traceback: an integer beyond float range in a bounds
    file, python -c "print('k_z = [1, 1' + '0'*400 + ']')" > b.toml; jaxtyre fit ... --bounds b.toml
    (identify.load_bounds: float(int))"""
    path = write_bytes(b"k_z = [1, 1" + b"0" * 400 + b"]\n", ".toml")
    assert read_or_reject(load_bounds, str(path))[0] == "rejected"


def test_bug_measured_non_utf8_names_no_file():
    r"""Fixed (a strict xfail before): message names no file or flag ('utf-8' codec can't decode byte 0xff
    ...): printf 't_s,Fx_N,Fz_N\n0,0,1\xff\n' > m.csv; jaxtyre fit --measured m.csv
    (measurement.read_measured opens without catching UnicodeDecodeError)"""
    rows = b"t_s,Fx_N,Fz_N\n" + b"".join(b"%d,0,5000\n" % i for i in range(12)) + b"\xff\n"
    path = write_bytes(rows, ".csv")
    assert _contract_holds(fit_args(measured=path), ("--measured", path.name))


def test_bug_bounds_non_utf8_names_no_file():
    r"""Fixed (a strict xfail before): message names no file or flag: printf 'k_z = [1, 2]\n\xff\n' >
    b.toml; jaxtyre fit ... --bounds b.toml (identify.load_bounds does not catch UnicodeDecodeError)"""
    path = write_bytes(b"k_z = [100000.0, 1000000.0]\n\xff\n", ".toml")
    assert _contract_holds(fit_args("--bounds", path), ("--bounds", path.name))


def test_bug_fit_huge_population():
    """Fixed (a strict xfail before): MemoryError traceback: jaxtyre fit --model rrt7 --measured m.csv
    --population 1000000000000 --generations 0 --refine-steps 0 (no upper limit; numpy cannot allocate 7
    TiB)"""
    args = _with(fit_args(), "--population", "1000000000000")
    assert _contract_holds(args, ("population",))


def test_bug_fit_seed_out_of_int64():
    """Fixed (a strict xfail before): OverflowError traceback: jaxtyre fit --model rrt7 --measured m.csv
    --seed 18446744073709551616 (jax.random.PRNGKey of a seed beyond int64)"""
    assert _contract_holds(fit_args("--seed", str(2**64)), ("seed",))


def test_bug_fit_negative_seed_with_refinement():
    """Fixed (a strict xfail before): message does not name --seed ('expected non-negative integer'), given
    only after the search: jaxtyre fit --model rrt7 --measured m.csv --refine-steps 1 --seed -5 (numpy
    default_rng(seed + k) in fit.run_fit)"""
    args = _with(fit_args("--seed", "-5"), "--refine-steps", "1")
    assert _contract_holds(args, ("seed",))


def test_bug_fit_negative_refine_patience():
    """Fixed (a strict xfail before): --refine-patience -1 is checked only after the search, which has
    already written checkpoint.npz into --out: jaxtyre fit --model rrt7 --measured m.csv --generations 1
    --refine-steps 1 --refine-patience -1 --out D; ls D"""
    args = _with(_with(fit_args("--refine-patience", "-1"), "--refine-steps", "1"), "--generations", "1")
    assert _contract_holds(args, ("refine-patience",))


def test_bug_fit_lr_not_checked():
    """Fixed (a strict xfail before): --lr is never checked: jaxtyre fit --model rrt7 --measured m.csv
    --refine-steps 1 --lr nan (also -1, inf) exits 0"""
    for v in ("nan", "inf", "-1"):
        args = _with(fit_args("--lr", v), "--refine-steps", "1")
        rc, _ = run_contract(args, ("lr",))
        assert rc == 2, f"--lr {v}: exit {rc}"


def test_bug_road_grid_message_names_no_flag():
    """Fixed (a strict xfail before): message names neither --length nor its value ('cleat: the grid would
    have 2000002727 samples (> 20000000); dx = 0.0005 m is too small'): jaxtyre simulate --model rrt7
    --duration 0.05 --length 1e6 (likewise --road rumble --period 1e6 and --road rumble --count
    10000000)"""
    assert _contract_holds(SIM + ["--length", "1e6"], ("length",))
    assert _contract_holds(RUMBLE + ["--period", "1e6"], ("period",))
    assert _contract_holds(RUMBLE + ["--count", "10000000"], ("count",))


def test_bug_light_load_message():
    """Fixed (a strict xfail before): message names neither --load nor its value ('the tyre's fastest mode
    (|lambda| = 2.168e+14 1/s) needs a step of 9.22e-15 s ...'): jaxtyre simulate --model rrt7
    --duration 0.05 --load 1e-6; likewise jaxtyre modes --model rrt7 --load 1e-6"""
    assert _contract_holds(SIM + ["--load", "1e-6"], ("load",))
    assert _contract_holds(["modes", "--model", "rrt7", "--load", "1e-6"], ("load",))


def test_bug_double_dash_value():
    """Fixed (a strict xfail before): TypeError traceback: jaxtyre simulate --model rrt7 --duration 0.05
    --t-obstacle=-- (argparse gives [] for the value '--'; scenario.build_road compares it with 0);
    likewise jaxtyre fit ... --refine-steps 1 --lr=-- (optax multiplies by the list)"""
    assert _contract_holds(SIM + ["--t-obstacle=--"], ("t-obstacle",))
    assert _contract_holds(FIT_REFINE + ["--lr=--", "--measured", str(base_measured())], ("lr",))


# ----------------------------------------------------------------------------- the tally

def test_zz_report(capsys):
    """How many cases each reader and option was tried with (runs last: file order)."""
    width = max((len(k) for k in COUNTS), default=10)
    lines = [f"fuzz cases tried ({sum(COUNTS.values())} in all):"]
    for what in sorted(COUNTS):
        detail = ", ".join(f"{k} {v}" for k, v in sorted(OUTCOMES[what].items()))
        lines.append(f"  {what:{width}s} {COUNTS[what]:5d}  ({detail})")
    with capsys.disabled():
        print("\n" + "\n".join(lines))
    assert COUNTS
