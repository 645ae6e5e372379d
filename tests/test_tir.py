"""jaxtyre.io.tir: MF-Tyre / MF-Swift property files in (`--tyre FILE.tir`) and out (`fitted.tir`).

The fixtures are written by hand from the facts in shared/reference/tyres.md (no sample file is
copied): `fixtures/mf62_mm_untidy.tir` is the TNO tyre in old units (mm, N, deg) with CRLF line
endings, banner and trailing comments, tabs, lower-case keys, an unquoted word and two tables;
`fixtures/mf61_plain.tir` a plain Magic Formula file without the MF-Swift sections. The
built-in `tno_205_60r15` is the shipped `jaxtyre/data/tyres/tno_205_60r15.tir`.

The property test corrupts the untidy fixture at random (deleted, duplicated or swapped lines,
truncation, garbage bytes, swapped digits, a changed character) and asserts that reading it as
a rigid ring either works or raises ValueError with one line naming the file; `test_zz_report`
prints how many corruptions were tried.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import math
import os
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import jaxtyre  # noqa: F401  (float64)
from jaxtyre.io import tir
from jaxtyre.models.rigid_ring.tir import fitted_facts, fitted_tir, tno_facts, tyre_from_tir
from jaxtyre.io.tir import parse_tir, read_tir, rigid_ring_facts
from jaxtyre.models.rigid_ring.params import PARAM_NAMES
from jaxtyre.models.rigid_ring.tyres import TNO, TNO_TIR, TnoFacts, tyre, tyre_from_facts

from helpers import cli

FIXTURES = Path(__file__).with_name("fixtures")
UNTIDY = FIXTURES / "mf62_mm_untidy.tir"
PLAIN = FIXTURES / "mf61_plain.tir"
COUNTS = collections.Counter()


def rel(a, b):
    return abs(a - b) / abs(b)


def params_rel_error(p, q):
    return max(rel(float(getattr(p, n)), float(getattr(q, n))) for n in PARAM_NAMES if float(getattr(q, n)) != 0)


# --------------------------------------------------------------------------
# the parser on an untidy file
# --------------------------------------------------------------------------


def test_untidy_fixture_is_untidy():
    data = UNTIDY.read_bytes()
    assert data.count(b"\r\n") == data.count(b"\n") > 80  # CRLF throughout
    assert b"\t" in data and b"=190.5$" in data and b"FILE_TYPE ='tir'" in data


def test_parser_sections_values_comments_tables():
    t = read_tir(UNTIDY)
    assert list(t.sections)[:4] == ["MDI_HEADER", "UNITS", "MODEL", "DIMENSION"]
    assert t.text("MDI_HEADER", "FILE_TYPE") == "tir"  # quoted, no space before the quote
    assert t.number("MDI_HEADER", "file_version") == 3.0  # keys case-insensitive, no spaces round =
    assert t.text("MODEL", "TYRESIDE") == "LEFT"  # an unquoted word, then a ! comment
    assert t.number("MODEL", "FITTYP") == 62.0
    assert t.number("DIMENSION", "RIM_RADIUS") == pytest.approx(0.1905, rel=1e-15)  # `=190.5$comment`
    assert t.has("VERTICAL", "VERTICAL_STIFFNESS")  # written lower case in the file
    assert t.text("UNITS", "FORCE") == "newton"  # a tab-indented line with a trailing comment
    shape = t.tables["SHAPE"]
    assert shape.columns == ("radial", "width") and shape.rows == [[1.0, 0.0], [1.0, 0.4], [0.9, 0.9]]
    assert t.table("SHAPE") == {"radial": [1.0, 1.0, 0.9], "width": [0.0, 0.4, 0.9]}  # normalised: no units
    # every line's text is kept, line endings included
    assert "".join(t.lines).encode() == UNTIDY.read_bytes()


def test_units_to_si_against_hand_values():
    t = read_tir(UNTIDY)
    hand = {  # (section, key): SI value worked out by hand from the file's mm, N, deg, kg, s
        ("DIMENSION", "UNLOADED_RADIUS"): 313.5e-3,
        ("DIMENSION", "WIDTH"): 0.205,
        ("DIMENSION", "ASPECT_RATIO"): 0.6,  # dimensionless
        ("MODEL", "LONGVL"): 16.7,  # 16700 mm/s
        ("OPERATING_CONDITIONS", "INFLPRES"): 220e3,  # 0.22 N/mm^2
        ("INERTIA", "IYY"): 0.736,  # 7.36e5 kg mm^2
        ("INERTIA", "BELT_IYY"): 0.4889,
        ("INERTIA", "GRAVITY"): -9.81,  # -9810 mm/s^2
        ("VERTICAL", "VERTICAL_STIFFNESS"): 209651.5,  # 209.6515 N/mm
        ("VERTICAL", "VERTICAL_DAMPING"): 50.0,  # 0.05 N s/mm
        ("VERTICAL", "BOTTOM_OFFST"): 0.010,
        ("VERTICAL", "BOTTOM_STIFF"): 2.0e6,
        ("STRUCTURAL", "LONGITUDINAL_STIFFNESS"): 381913.4,
        ("STRUCTURAL", "FREQ_LONG"): 76.63,  # 1/s: unchanged with TIME in seconds
        ("STRUCTURAL", "DAMP_RESIDUAL"): 0.002,  # a time constant, s
        ("CONTACT_PATCH", "ELLIPS_MAX_STEP"): 0.025,
        ("CONTACT_PATCH", "ELLIPS_LENGTH"): 1.4634,  # dimensionless ratio, not a length
        ("INCLINATION_ANGLE_RANGE", "CAMMIN"): -15 * math.pi / 180,
        ("LONGITUDINAL_COEFFICIENTS", "PKX3"): -0.4119,
    }
    for (s, k), v in hand.items():
        assert t.number(s, k) == pytest.approx(v, rel=1e-13), (s, k)
    assert t.table("DEFLECTION_LOAD_CURVE") == {"pen": [0.0, 0.01, 0.02], "fz": [0.0, 2096.5, 4193.0]}


def test_other_units_kn_inch_psi_ms():
    text = ("[UNITS]\nLENGTH = 'inch'\nFORCE = 'kN'\nTIME = 'millisecond'\nMASS = 'gram'\nPRESSURE = 'psi'\n"
            "[X]\nVERTICAL_STIFFNESS = 1\nFREQ_LONG = 0.1\nINFLPRES = 30\nBELT_MASS = 500\nLONGVL = 2\n")
    t = parse_tir(text, "units.tir")
    assert t.number("X", "VERTICAL_STIFFNESS") == pytest.approx(1e3 / 0.0254)  # kN/inch
    assert t.number("X", "FREQ_LONG") == pytest.approx(100.0)  # 0.1 per ms
    assert t.number("X", "INFLPRES") == pytest.approx(30 * 6894.757293168361)  # the PRESSURE unit wins
    assert t.number("X", "BELT_MASS") == pytest.approx(0.5)
    assert t.number("X", "LONGVL") == pytest.approx(0.0254 / 1e-3 * 2)


# --------------------------------------------------------------------------
# the mapping to the rigid ring, and the built-in tyre
# --------------------------------------------------------------------------


def test_builtin_tno_is_the_shipped_file():
    assert Path(TNO_TIR).parent == Path(jaxtyre.__file__).parent / "data" / "tyres"  # package data
    assert not (Path(__file__).parents[1] / "data" / "tyres").exists()  # one copy only
    data = Path(TNO_TIR).read_bytes()
    assert b"\r\n" in data and b"[UNITS]" in data
    assert TNO == tno_facts(TNO_TIR)
    # the values tyres.md section 2 gives
    assert (TNO.FREQ_LONG, TNO.FREQ_WINDUP, TNO.VERTICAL_STIFFNESS, TNO.LONGITUDINAL_STIFFNESS) == (
        76.63, 67.73, 209651.5, 381913.4)
    pyproject = (Path(__file__).parents[1] / "pyproject.toml").read_text()
    assert "data/tyres/*.tir" in pyproject


def test_untidy_mm_file_gives_the_builtin_tyre():
    f = tno_facts(UNTIDY)
    for k in TnoFacts.__dataclass_fields__:
        assert getattr(f, k) == pytest.approx(getattr(TNO, k), rel=1e-14), k
    for load in (2500.0, 4000.0, 6000.0):
        assert params_rel_error(tyre_from_tir(UNTIDY, load), tyre("tno_205_60r15", load)) < 1e-12
    # and the shipped file itself gives the built-in exactly
    assert tyre_from_tir(TNO_TIR, 4000.0) == tyre("tno_205_60r15", 4000.0)


def test_plain_magic_formula_file_names_the_missing_keys():
    with pytest.raises(ValueError) as e:
        tyre_from_tir(PLAIN, 4000.0)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{PLAIN}: line ")
    assert "a plain Magic Formula file" in msg
    for k in ("[STRUCTURAL] LONGITUDINAL_STIFFNESS", "FREQ_LONG", "FREQ_WINDUP", "DAMP_RESIDUAL",
              "[CONTACT_PATCH] Q_RA1", "ELLIPS_ORDER", "[INERTIA] BELT_MASS, BELT_IYY"):
        assert k in msg, k


# --------------------------------------------------------------------------
# malformed files: ValueError, one line, the file, the line number and the rule
# --------------------------------------------------------------------------

def _lines():
    return UNTIDY.read_bytes().decode().split("\r\n")


def _line_of(text):
    return next(i for i, s in enumerate(_lines()) if s.startswith(text)) + 1


MALFORMED = {  # name: (edit of the untidy fixture's text, rule's words, line of the error or None)
    "not a number": (lambda s: s.replace("FREQ_LONG   = 76.63", "FREQ_LONG   = 76.6x3"), "is not a number",
                     "FREQ_LONG   ="),
    "two dots": (lambda s: s.replace("= 67.73", "= 67.7.3"), "is not a number", "FREQ_WINDUP"),
    "a word where a number is needed": (lambda s: s.replace("DAMP_LONG   = 0.04881", "DAMP_LONG   = abc"),
                                        "DAMP_LONG = abc is not a number", "DAMP_LONG "),
    "misspelt key": (lambda s: s.replace("FREQ_WINDUP", "FREQ_WNDUP"), "[STRUCTURAL] FREQ_WINDUP", None),
    "missing key": (lambda s: s.replace("BELT_MASS  = 7.698\r\n", ""), "[INERTIA] BELT_MASS", None),
    "unknown unit": (lambda s: s.replace("'mm'", "'furlong'"), "unknown LENGTH unit 'furlong'", "LENGTH"),
    "short table row": (lambda s: s.replace("10.0     2096.5", "10.0"),
                        "a table row of 1 values under the 2 columns {pen fz}", "10.0"),
    "long table row": (lambda s: s.replace(" 1.0    0.4", " 1.0    0.4  7"), "a table row of 3 values", " 1.0    0.4"),
    "row without a header": (lambda s: s.replace("{radial width}\r\n", ""), "without a {...} table header",
                             " 1.0    0.0"),
    "open quote": (lambda s: s.replace("'ASCII'", "'ASCII"), "is not closed", "FILE_FORMAT"),
    "no equals sign": (lambda s: s.replace("Q_RA2          = 0.7308", "Q_RA2 0.7308"), "is not KEY = value",
                       "Q_RA2 0.7308"),
    "no value": (lambda s: s.replace("ELLIPS_ORDER   = 1.5257", "ELLIPS_ORDER   ="), "no value after =",
                 "ELLIPS_ORDER   ="),
    "two values": (lambda s: s.replace("FZMIN  = 100", "FZMIN  = 100 200"), "one value per key (found 2)", "FZMIN"),
    "duplicate key": (lambda s: s.replace("FREQ_LONG   = 76.63\r\n", "FREQ_LONG   = 76.63\r\nFREQ_LONG = 70\r\n"),
                      "FREQ_LONG given twice in [STRUCTURAL]", "FREQ_LONG = 70"),
    "duplicate section": (lambda s: s + "[SHAPE]\r\n", "[SHAPE] given twice", "[SHAPE]"),
    "broken header": (lambda s: s.replace("[CONTACT_PATCH]", "[CONTACT PATCH"), "is not a section header",
                      "[CONTACT PATCH"),
    "text before the first section": (lambda s: "FITTYP = 62\r\n" + s, "before the first [SECTION]", None),
    "negative stiffness": (lambda s: s.replace("=   209.6515", "=   -209.6515"), "must be > 0", "vertical_stiffness"),
    "infinite": (lambda s: s.replace("FNOMIN              =   4000", "FNOMIN              =   1e999"),
                 "must be finite", "FNOMIN"),
    "belt heavier than the tyre": (lambda s: s.replace("BELT_MASS  = 7.698", "BELT_MASS  = 9.8"),
                                   "BELT_MASS = 9.8 must be < MASS", "BELT_MASS"),
    "truncated": (lambda s: s[: s.index("FREQ_WINDUP") + 7], "FREQ_WI is not KEY = value", "FREQ_WI"),
    "nul byte": (lambda s: s.replace("PKX1 = 21.69", "PKX1 = 21\x00.69"), "control character", "PKX1 = 21"),
    "empty": (lambda s: "", "no [SECTION]", None),
}


@pytest.mark.parametrize("name", list(MALFORMED))
def test_malformed_file_raises_one_line(name, tmp_path):
    edit, rule, at = MALFORMED[name]
    text = UNTIDY.read_bytes().decode()
    bad = edit(text)
    assert bad != text
    path = tmp_path / "bad.tir"
    path.write_bytes(bad.encode())
    with pytest.raises(ValueError) as e:
        tyre_from_tir(path, 4000.0)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{path}: "), msg
    assert rule in msg, msg
    if at is not None:
        n = [i for i, s in enumerate(bad.split("\r\n")) if s.startswith(at)][-1] + 1  # the last such line
        assert f": line {n}: " in msg, msg
    elif name != "empty":
        assert re.search(r": line \d+", msg), msg


def test_cli_bad_tir_exits_2_with_one_line(tmp_path):
    path = tmp_path / "bad.tir"
    path.write_bytes(UNTIDY.read_bytes().replace(b"76.63", b"76,63"))
    rc, out, err = cli("modes", "--tyre", path, "--out", tmp_path / "o")
    assert rc == 2 and err.count("\n") == 1 and f"{path}: line {_line_of('FREQ_LONG')}:" in err, err
    assert not (tmp_path / "o").exists()
    rc, out, err = cli("modes", "--tyre", PLAIN, "--out", tmp_path / "o")
    assert rc == 2 and err.count("\n") == 1 and "plain Magic Formula" in err, err


# --------------------------------------------------------------------------
# random corruptions never give anything but ValueError
# --------------------------------------------------------------------------

_DIR = tempfile.mkdtemp(prefix="jaxtyre_tir_")


def _corrupt(data: bytes, ops) -> bytes:
    for kind, i, j, junk in ops:
        lines = data.split(b"\n")
        n = len(lines)
        if kind == "delete_line" and n > 1:
            del lines[i % n]
        elif kind == "duplicate_line":
            lines.insert(i % n, lines[i % n])
        elif kind == "swap_lines":
            a, b = i % n, j % n
            lines[a], lines[b] = lines[b], lines[a]
        elif kind == "truncate":
            data = data[: i % (len(data) + 1)]
            continue
        elif kind == "garbage":
            k = i % (len(data) + 1)
            data = data[:k] + junk + data[k:]
            continue
        elif kind == "swap_digits":
            digits = [m.start() for m in re.finditer(rb"\d\d", data)]
            if digits:
                k = digits[i % len(digits)]
                data = data[:k] + data[k + 1:k + 2] + data[k:k + 1] + data[k + 2:]
            continue
        elif kind == "change_byte" and data:
            k = i % len(data)
            data = data[:k] + junk[:1] + data[k + 1:]
            continue
        data = b"\n".join(lines)
    return data


_OPS = st.lists(st.tuples(st.sampled_from(["delete_line", "duplicate_line", "swap_lines", "truncate", "garbage",
                                           "swap_digits", "change_byte"]),
                          st.integers(0, 10_000), st.integers(0, 10_000),
                          st.binary(min_size=1, max_size=8)), min_size=1, max_size=3)


@settings(max_examples=250, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(_OPS)
def test_random_corruptions_raise_only_value_error(ops):
    data = _corrupt(UNTIDY.read_bytes(), ops)
    path = os.path.join(_DIR, "corrupt.tir")
    with open(path, "wb") as fh:
        fh.write(data)
    COUNTS["tried"] += 1
    try:
        p = tyre_from_tir(path, 4000.0)
    except ValueError as e:
        msg = str(e)
        assert "\n" not in msg and msg.startswith(path), msg
        COUNTS["ValueError"] += 1
        return
    COUNTS["read"] += 1
    assert all(math.isfinite(float(getattr(p, n))) for n in PARAM_NAMES)


# --------------------------------------------------------------------------
# modes and traces: the file gives the built-in
# --------------------------------------------------------------------------


def test_modes_from_the_tir_reproduce_its_frequencies(tmp_path):
    res = {}
    for name, t in (("file", TNO_TIR), ("builtin", "tno_205_60r15")):
        rc, out, err = cli("modes", "--model", "rrt10", "--tyre", t, "--load", 4000, "--out", tmp_path / name)
        assert rc == 0, err
        res[name] = json.loads((tmp_path / name / "modes.json").read_text())
    assert res["file"]["unloaded"] == res["builtin"]["unloaded"] and res["file"]["loaded"] == res["builtin"]["loaded"]
    f = {m["name"]: m["frequency_hz"] for m in res["file"]["unloaded"]}
    assert rel(f["belt fore-aft (ring x)"], TNO.FREQ_LONG) < 1e-3
    assert rel(f["belt vertical (ring z)"], TNO.FREQ_LONG) < 1e-3
    assert rel(f["belt windup (ring rotation)"], TNO.FREQ_WINDUP) < 1e-3
    COUNTS["modes"] = (f["belt fore-aft (ring x)"], f["belt vertical (ring z)"], f["belt windup (ring rotation)"])


SIM = dict(model="rrt10", load=4000.0, speed_kmh=20.0, duration=0.15, sample_rate=1000.0)


@pytest.fixture(scope="module")
def untidy_built():
    """The mm file's tyre on the cleat, built once (`jaxtyre.build`, the path `--tyre FILE.tir` takes)."""
    return jaxtyre.build(jaxtyre.Scenario(tyre=str(UNTIDY), **SIM))


def test_simulate_from_the_tir_gives_the_builtin_trace(untidy_built):
    """One compiled solve, two parameter sets: the mm file's and the built-in's."""
    b = untidy_built
    file_tr, builtin_tr = b(), b(tyre("tno_205_60r15", 4000.0))
    assert bool(file_tr.ok) and bool(builtin_tr.ok)
    for f in ("Fx", "Fz"):
        a, c = np.asarray(getattr(file_tr, f)), np.asarray(getattr(builtin_tr, f))
        assert np.max(np.abs(a - c)) <= 1e-9 * np.max(np.abs(c)), f  # facts equal to 2e-16
    COUNTS["peak_Fz"] = float(np.max(np.asarray(file_tr.Fz)))


def test_flexible_ring_from_the_tir_is_the_builtin():
    import jax

    from jaxtyre.models.flexring.tyres import flexring_tyre

    a = flexring_tyre("tno_205_60r15", 60, 3)
    for path in (TNO_TIR, UNTIDY):  # the mm file's facts equal the built-in's: its stored calibration
        b = flexring_tyre(str(path), 60, 3)
        for x, y in zip(jax.tree_util.tree_leaves(b), jax.tree_util.tree_leaves(a)):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-12)
    m = jaxtyre.get_model("flexring")
    p, qc = m.default_params(jaxtyre.Scenario(model="flexring", tyre=str(TNO_TIR), load=4000.0))
    assert qc is None and float(p.r_belt) == float(a.r_belt)


# --------------------------------------------------------------------------
# fitted.tir: the inverse of the derivation
# --------------------------------------------------------------------------

PERTURBED = dict(VERTICAL_STIFFNESS=2.3e5, LONGITUDINAL_STIFFNESS=3.5e5, FREQ_LONG=80.0, FREQ_WINDUP=64.0,
                 DAMP_LONG=0.06, DAMP_WINDUP=0.04, DAMP_RESIDUAL=0.003)
GEOMETRY = {"ellips_length": 1.3, "ellips_height": 0.9, "ellips_order": 1.8, "ellips_shift": 0.7,
            "q_ra1": 0.6, "q_ra2": 0.8}


def test_inverse_recovers_perturbed_facts():
    truth = dataclasses.replace(TNO, **PERTURBED)
    p = tyre_from_facts(truth, TNO.FNOMIN)
    f, report = fitted_facts(TNO, p)  # started from the unperturbed file
    for k, v in PERTURBED.items():
        assert rel(getattr(f, k), v) < 1e-9, k
    assert report["max_rel_error"] < 1e-9


def test_fitted_tir_round_trip_with_geometry(tmp_path):
    """The input file with the fitted quantities in its own keys, every other line byte for byte;
    reading it back gives the fitted parameters within 1e-6."""
    keys = {"ELLIPS_LENGTH": 1.3, "ELLIPS_HEIGHT": 0.9, "ELLIPS_ORDER": 1.8, "ELLIPS_SHIFT": 0.7,
            "Q_RA1": 0.6, "Q_RA2": 0.8}
    truth = dataclasses.replace(TNO, **PERTURBED, **keys)
    for load in (TNO.FNOMIN, 6000.0):
        p = tyre_from_facts(truth, load)
        data, report = fitted_tir(UNTIDY, tyre_from_facts(truth, TNO.FNOMIN), GEOMETRY)
        out = tmp_path / "fitted.tir"
        tir.write_tir(out, data)
        assert params_rel_error(tyre_from_tir(out, load), p) < 1e-6
    assert report["max_rel_error"] < 1e-9
    old, new = UNTIDY.read_bytes().split(b"\r\n"), out.read_bytes().split(b"\r\n")
    assert len(old) == len(new)
    changed = {o.split(b"=")[0].strip().upper().decode() for o, n in zip(old, new) if o != n}
    assert changed == set(PERTURBED) | set(keys) | {"VERTICAL_DAMPING"}
    back = read_tir(out)
    assert back.number("VERTICAL", "VERTICAL_STIFFNESS") == pytest.approx(2.3e5, rel=1e-12)
    assert re.search(rb"\nvertical_stiffness  =   230     \$ N/mm", out.read_bytes())  # in the file's N/mm, in place


def test_unchanged_fit_gives_the_file_byte_for_byte():
    for path in (TNO_TIR, UNTIDY):
        data, report = fitted_tir(path, tyre_from_tir(path, 4000.0))
        assert data == Path(path).read_bytes() and report["max_rel_error"] < 1e-9


def test_inverse_outside_the_image_reports_its_error():
    """5 stiffnesses and 5 dampers from 4 + 3 MF-Swift facts: a fitted set off that image
    (k_z alone changed) is written as the least-squares nearest file, and the report says so."""
    p = tyre("tno_205_60r15", 4000.0)
    _, report = fitted_facts(TNO, p.replace(k_z=1.3 * p.k_z))
    assert 1e-3 < report["max_rel_error"] < 0.3
    assert set(report["rel_error"]) == {"k_z", "k_vr", "k_x", "k_theta", "k_cr", "c_x", "c_z", "c_theta", "c_vr",
                                        "c_cr"}


def test_cli_fit_writes_fitted_tir(tmp_path, untidy_built):
    meas = tmp_path / "m.csv"
    tr = untidy_built()
    np.savetxt(meas, np.column_stack([np.asarray(tr.t), np.asarray(tr.Fx), np.asarray(tr.Fz)]), delimiter=",",
               header="t_s,Fx_N,Fz_N", comments="")
    fit_out = tmp_path / "fit"
    rc, out, err = cli("fit", "--measured", meas, "--model", "rrt10", "--tyre", TNO_TIR, "--load", 4000, "--speed", 20,
                       "--duration", 0.15, "--sample-rate", 1000, "--free", "c_theta", "--population", 4,
                       "--generations", 1, "--refine-steps", 0, "--no-progress", "--out", fit_out)
    assert rc == 0, err
    assert (fit_out / "fitted.tir").exists() and (fit_out / "fitted.toml").exists()
    s = json.loads((fit_out / "summary.json").read_text())["fitted_tir"]
    fitted = jaxtyre.models.rigid_ring.paramfile.load_params_file(fit_out / "fitted.toml")
    back = tyre_from_tir(fit_out / "fitted.tir", 4000.0)
    # c_theta alone is DAMP_WINDUP: inside the derivation's image, so the round trip is exact
    err_back = max(rel(float(getattr(back, n)), fitted[n]) for n in ("k_z", "k_vr", "k_x", "k_theta", "k_cr",
                                                                     "c_x", "c_z", "c_theta", "c_vr", "c_cr"))
    assert err_back < 1e-6 and s["max_rel_error"] < 1e-6
    assert fitted["c_theta"] != float(tyre("tno_205_60r15", 4000.0).c_theta)  # the fit moved it
    old, new = Path(TNO_TIR).read_bytes().split(b"\r\n"), (fit_out / "fitted.tir").read_bytes().split(b"\r\n")
    assert {o.split(b"=")[0].strip().decode() for o, n in zip(old, new) if o != n} <= {
        "VERTICAL_STIFFNESS", "VERTICAL_DAMPING", "LONGITUDINAL_STIFFNESS", "FREQ_LONG", "FREQ_WINDUP", "DAMP_LONG",
        "DAMP_WINDUP", "DAMP_RESIDUAL"}
    COUNTS["fit_tir_error"] = s["max_rel_error"]


def test_zz_report():
    print(f"\ntir corruptions tried: {COUNTS['tried']} (ValueError {COUNTS['ValueError']}, read {COUNTS['read']}); "
          f"modes {COUNTS.get('modes')}; fit round trip {COUNTS.get('fit_tir_error')}")
    assert COUNTS["tried"] >= 200 or COUNTS["tried"] == 0
