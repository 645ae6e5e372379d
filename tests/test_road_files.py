"""Road files: OpenCRG (.crg: LRFI, LDFI, KRBI, KDBI) and 2-D road data files (.rdf).

Fixtures in tests/fixtures/ (written by make_fixtures.py from the format facts, untidy
on purpose); the 9.5 x 19 mm cleat files are written into a temporary folder by the same
module. Malformed files must give one `ValueError` naming the file, the line and the
rule (the CLI: exit 2, one line, nothing written); random corruptions of every valid
fixture must give nothing but `ValueError` (hypothesis).
"""

from __future__ import annotations

import os
import random

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxtyre.io import crg, rdf
from jaxtyre.road import profiles

HERE = os.path.dirname(os.path.abspath(__file__))
FIX = os.path.join(HERE, "fixtures")

import sys  # noqa: E402

sys.path.insert(0, FIX)
import make_fixtures as mk  # noqa: E402


@pytest.fixture(scope="module")
def cleat_files(tmp_path_factory):
    return mk.write_cleat_files(str(tmp_path_factory.mktemp("cleat")))


# ----------------------------------------------------------------------------- valid files

def test_lrfi_wrapped_rows_nan_and_touching_fields():
    d = crg.parse(os.path.join(FIX, "bumpy_lrfi.crg"))
    assert d.fmt == "LRFI"
    np.testing.assert_allclose(d.u, mk.BUMPY_U, atol=1e-12)
    np.testing.assert_allclose(d.v, mk.BUMPY_V, atol=1e-12)
    want = mk.bumpy_z(mk.BUMPY_U[:, None], mk.BUMPY_V[None, :])
    nearest = {(2, 0): (2, 2), (2, 1): (2, 2), (5, 9): (5, 8), (7, 4): (7, 3)}  # along v; a tie takes the lower v
    for cell, src in nearest.items():
        want[cell] = want[src]
    np.testing.assert_allclose(d.z, want, atol=1e-7)  # 7 decimals written
    p = crg.read_crg(os.path.join(FIX, "bumpy_lrfi.crg"), v=0.0)
    assert p.x0 == 0.0 and p.dx == pytest.approx(0.0005)
    # v = 0 lies midway between the sections at -0.1 and 0.1: their mean
    u = np.asarray(p.x)
    np.testing.assert_allclose(np.asarray(p.z)[::200], 0.5 * (want[:, 4] + want[:, 5]), atol=1e-7)
    assert u[-1] == pytest.approx(1.0)


def test_krbi_u_channel_slope_and_named_sections():
    d = crg.parse(os.path.join(FIX, "dip_krbi.crg"))
    u = np.array([0.0, 0.05, 0.1, 0.2, 0.35, 0.5, 0.6, 0.8, 1.0])
    np.testing.assert_allclose(d.u, u, rtol=1e-7)  # float32
    np.testing.assert_array_equal(d.v, [-0.25, 0.0, 0.25])
    dip = -0.004 * np.sin(np.pi * d.u) ** 2
    ref = 0.5 + 0.01 * d.u  # REFERENCE_LINE_START_Z + the integral of the 1 % slope
    want = ref[:, None] + dip[:, None] + np.array([-0.001, 0.0, 0.001])[None, :]
    want[4, 1] = want[4, 0]  # the NaN cell: nearest along v (a tie: the lower v)
    np.testing.assert_allclose(d.z, want, atol=2e-7)
    p = crg.read_crg(os.path.join(FIX, "dip_krbi.crg"), v=0.125)
    z = np.interp(np.asarray(p.x), d.u, 0.5 * (d.z[:, 1] + d.z[:, 2]))
    np.testing.assert_allclose(np.asarray(p.z), z, atol=1e-12)
    with pytest.raises(ValueError, match=r"crg_v = 0.3 m lies outside the long sections of .*dip_krbi.crg"):
        crg.read_crg(os.path.join(FIX, "dip_krbi.crg"), v=0.3)


def test_rdf_plank_in_mm_and_polyline_in_cm():
    p = rdf.read_rdf(os.path.join(FIX, "plank_mm.rdf"))
    want = profiles.cleat(0.010, 0.050, 0.002, x_ref=0.225, margin=0.2)  # from x = 0
    z = np.asarray(p.z)
    assert p.x0 == pytest.approx(0.0, abs=1e-15) and p.x_end >= 1.25
    np.testing.assert_allclose(z[:want.n], np.asarray(want.z) + 0.0015, atol=1e-15)
    assert np.all(z[want.n:] == 0.0015)
    assert z.max() == pytest.approx(0.0115) and z[400] == pytest.approx(0.0015 + 0.008)  # the bevel's foot at 200 mm
    q = rdf.read_rdf(os.path.join(FIX, "polyline_cm.rdf"))
    x = np.array([0.0, 0.5, 0.6, 0.8, 1.0, 1.5])
    zz = np.array([0.0, 0.0, 0.018, 0.018, 0.0, 0.0])  # mean of the left (2 cm) and right (1.6 cm) tracks
    np.testing.assert_allclose(np.asarray(q.z), np.interp(np.asarray(q.x), x, zz), atol=1e-15)


def test_cleat_files_give_the_builtin_cleat_samples(cleat_files):
    u, z = mk.cleat_samples()
    for key in ("ldfi", "kdbi", "krbi"):
        p = crg.read_crg(cleat_files[key])
        assert p.x0 == pytest.approx(-mk.CLEAT_LEAD) and p.n == u.size
        np.testing.assert_allclose(np.asarray(p.z), z, atol=0 if key != "krbi" else 1e-9, rtol=0)
    for v in (-1.0, -0.3, 0.7, 1.0):  # equal long sections: any v, NaN cells filled
        np.testing.assert_array_equal(np.asarray(crg.read_crg(cleat_files["ldfi"], v=v).z), z)
    p = rdf.read_rdf(cleat_files["rdf"])  # from x = 0 (u = -lead) to 1 m past the plank
    assert p.x0 == 0.0 and p.dx == mk.DX and p.x_end >= mk.CLEAT_LEAD + 0.0095 + 1.0
    np.testing.assert_array_equal(np.asarray(p.z), z[:p.n])


def test_cleat_files_build_the_same_test_as_the_builtin_cleat(cleat_files):
    """Through `scenario.build_road`: the wheel starts at the file's first x, the built-in cleat
    is passed at t_obstacle = lead / speed; the effective roads agree sample for sample, so
    the solves are the same (the CLI runs are in the report: peaks within 1e-14)."""
    from jaxtyre.scenario import Scenario
    from jaxtyre.models.rigid_ring.roads import build_road
    from jaxtyre.models.rigid_ring.load import load_tyre

    p, _ = load_tyre("frey_ps2", 5778.0)
    speed = 10.0
    base = Scenario(road="cleat", speed_kmh=speed, duration=0.4, t_obstacle=mk.CLEAT_LEAD / (speed / 3.6))
    prof0, eff0, xs0, zs0 = build_road(base, p)
    x0 = np.asarray(eff0.x)
    for key, off in (("ldfi", 0.0), ("kdbi", 0.0), ("krbi", 0.0), ("rdf", mk.CLEAT_LEAD)):
        scn = Scenario(road=cleat_files[key], speed_kmh=speed, duration=0.4)
        prof, eff, xs, zs = build_road(scn, p)
        assert xs - off == pytest.approx(xs0, abs=1e-12) and zs == zs0 == 0.0
        x = np.asarray(eff.x) - off
        k = int(round((x[0] - x0[0]) / prof0.dx))
        n = min(x.size, x0.size - k)
        for f in ("w", "tan_beta", "dwdx"):
            a, b = np.asarray(getattr(eff, f))[:n], np.asarray(getattr(eff0, f))[k:k + n]
            single = key == "krbi"  # float32 heights: 3e-8 relative
            np.testing.assert_allclose(a, b, rtol=1e-5 if single else 0, atol=1e-8 if single else 1e-15,
                                       err_msg=f"{key} {f}")


def test_crg_v_only_for_crg_roads(cleat_files):
    from jaxtyre.scenario import Scenario
    from jaxtyre.models.rigid_ring.roads import build_road
    from jaxtyre.models.rigid_ring.load import load_tyre

    p, _ = load_tyre("frey_ps2", 5778.0)
    with pytest.raises(ValueError, match=r"crg_v = 0.5 applies to OpenCRG roads \(.crg\) only"):
        build_road(Scenario(road=cleat_files["rdf"], crg_v=0.5), p)
    with pytest.raises(ValueError, match=r"crg_v = 1.5 m lies outside"):
        build_road(Scenario(road=cleat_files["ldfi"], crg_v=1.5), p)


# ----------------------------------------------------------------------------- malformed files

def _text(name):
    with open(os.path.join(FIX, name), "rb") as fh:
        return fh.read().decode("latin-1")


def _edit(name, old, new, count=1):
    s = _text(name)
    assert old in s, old
    return s.replace(old, new, count)


def _lines(name, keep):
    return "".join(_text(name).splitlines(keepends=True)[:keep])


CRG_BAD = [
    ("truncated", lambda: _lines("bumpy_lrfi.crg", 45), r"line 45: the last u-row is incomplete"),
    ("truncated header", lambda: _lines("bumpy_lrfi.crg", 20), r"line 20: the file ends before the data separator"),
    ("misspelt key", lambda: _edit("bumpy_lrfi.crg", "REFERENCE_LINE_INCREMENT", "REFERENCE_LINE_INCREMNT"),
     r"line 8: \$ROAD_CRG: unknown key 'REFERENCE_LINE_INCREMNT'"),
    ("missing increment", lambda: _edit("bumpy_lrfi.crg", "REFERENCE_LINE_INCREMENT = 0.1\r\n", "").replace(
        "U:reference line u,m,0.0,0.1", "U:reference line u,m"), r"no increment along u"),
    ("non-number", lambda: _edit("bumpy_lrfi.crg", "=  0.9", "=  O.9"),
     r"line 10: LONG_SECTION_V_LEFT = 'O.9' is not a number"),
    ("bad field", lambda: _edit("bumpy_lrfi.crg", " 0.0011000", " 0.00x1000"),
     r"line 39: field at column 1 = '0.00x1000' is not a number"),
    ("unknown block", lambda: _edit("bumpy_lrfi.crg", "$ROAD_CRG_OPTS", "$ROAD_CRG_OPTZ"), r"line 13: unknown block"),
    ("unknown format", lambda: _edit("bumpy_lrfi.crg", "#:LRFI", "#:LRF1"), r"line 17: .*data format 'LRF1' is unknown"),
    ("unknown unit", lambda: _edit("bumpy_lrfi.crg", "D:long section 3,m", "D:long section 3,furlong"),
     r"line 21: channel 'long section 3': unit 'furlong' is unknown"),
    ("wrong row count", lambda: _edit("bumpy_lrfi.crg", "REFERENCE_LINE_END_U=1.0", "REFERENCE_LINE_END_U=1.2"),
     r"11 u-rows of data; the header's u range gives 13"),
    ("short", lambda: _edit("bumpy_lrfi.crg", "REFERENCE_LINE_END_U=1.0", "REFERENCE_LINE_END_U=0.0"),
     r"line 7: REFERENCE_LINE_END_U = 0 is not START_U = 0 plus a whole number \(>= 1\)"),
    ("sections vs v range", lambda: _edit("bumpy_lrfi.crg", "=  0.2", "=  0.3"), r"gives 7 long sections"),
    ("modifier", lambda: _edit("bumpy_lrfi.crg", "$ROAD_CRG_OPTS\r\n", "$ROAD_CRG_MODS\r\nSCALE_Z_GRID = 2\r\n$\r\n"
                                                 "$ROAD_CRG_OPTS\r\n"), r"modifier SCALE_Z_GRID is not supported"),
]


def _binary(name, mutate):
    with open(os.path.join(FIX, name), "rb") as fh:
        raw = fh.read()
    return mutate(raw)


CRG_BAD_BINARY = [
    ("truncated", lambda r: r[:-30], r"not whole 80-byte records \(truncated\?\)"),
    ("unsorted u", lambda r: r.replace(np.array([0.2], ">f4").tobytes(), np.array([0.02], ">f4").tobytes()),
     r"u-row 4: u = 0.02 m is not after 0.1 m: u must increase strictly"),
    ("misspelt block", lambda r: r.replace(b"$KD_DEFINITION", b"$KD_DEFINITON"), r"line 7: unknown block \$KD_DEFINITON"),
    ("infinite", lambda r: r.replace(np.array([0.5], ">f4").tobytes(), np.array([np.inf], ">f4").tobytes(), 1),
     r"byte \d+: an infinite value"),
]


@pytest.mark.parametrize("what,make,rule", CRG_BAD, ids=[c[0] for c in CRG_BAD])
def test_crg_text_refused(tmp_path, what, make, rule):
    path = tmp_path / "bad.crg"
    path.write_bytes(make().encode("latin-1"))
    with pytest.raises(ValueError, match=rule) as e:
        crg.read_crg(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}: ") and "\n" not in msg


@pytest.mark.parametrize("what,make,rule", CRG_BAD_BINARY, ids=[c[0] for c in CRG_BAD_BINARY])
def test_crg_binary_refused(tmp_path, what, make, rule):
    path = tmp_path / "bad.crg"
    path.write_bytes(_binary("dip_krbi.crg", make))
    with pytest.raises(ValueError, match=rule) as e:
        crg.read_crg(path)
    assert str(e.value).startswith(f"{path}: ")


RDF_BAD = [
    ("truncated", lambda: _lines("polyline_cm.rdf", 13), r"line 13: \(XZ_DATA\) has 1 row\(s\); at least 2"),
    ("no units", lambda: _edit("polyline_cm.rdf", "[UNITS]\nLENGTH = 'cm'\nANGLE = 'radians'\n", ""),
     r"line 16: no \[UNITS\] section"),
    ("unknown unit", lambda: _edit("plank_mm.rdf", "'mm'", "'furlong'"), r"line 11: \[UNITS\] LENGTH = 'furlong' is an unknown unit"),
    ("misspelt key", lambda: _edit("plank_mm.rdf", "HEIGHT      =", "HIEGHT      ="), r"line 22: \[PARAMETERS\] unknown key HIEGHT"),
    ("missing key", lambda: _edit("plank_mm.rdf", "LENGTH      =   50.0     $ along x\r\n", ""),
     r"line 17: \[PARAMETERS\] has no LENGTH"),
    ("non-number", lambda: _edit("plank_mm.rdf", "=   10.0", "=   ten"), r"line 22: \[PARAMETERS\] HEIGHT = 'ten' is not a number"),
    ("unsorted", lambda: _edit("polyline_cm.rdf", "  80      2.0", "  55      2.0"),
     r"line 17: \(XZ_DATA\) x = 0.55 m is not after 0.6 m"),
    ("short row", lambda: _edit("polyline_cm.rdf", "  80      2.0      1.6", "  80      2.0"),
     r"line 17: \(XZ_DATA\) row has 2 values; the header names 3"),
    ("road type", lambda: _edit("plank_mm.rdf", "'PLANK'", "'SINE'"), r"line 16: ROAD_TYPE = 'SINE' is not supported"),
    ("method", lambda: _edit("plank_mm.rdf", "'2D'", "'3D'"), r"line 15: METHOD = '3D': only '2D'"),
    ("file type", lambda: _edit("plank_mm.rdf", "'rdf'", "'tir'"), r"line 4: FILE_TYPE = 'tir'"),
    ("open quote", lambda: _edit("plank_mm.rdf", "'ASCII'", "'ASCII"), r"line 6: a quoted string is not closed"),
    ("bevel too long", lambda: _edit("plank_mm.rdf", "BEVEL_EDGE_LENGTH = 2", "BEVEL_EDGE_LENGTH = 30"),
     r"line 23: cleat: bevel = 0.03 m must be < length/2"),
]


@pytest.mark.parametrize("what,make,rule", RDF_BAD, ids=[c[0] for c in RDF_BAD])
def test_rdf_refused(tmp_path, what, make, rule):
    path = tmp_path / "bad.rdf"
    path.write_bytes(make().encode("utf-8"))
    with pytest.raises(ValueError, match=rule) as e:
        rdf.read_rdf(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}: line ") and "\n" not in msg


@pytest.mark.parametrize("ext,make", [(".crg", CRG_BAD[2][1]), (".rdf", RDF_BAD[3][1])])
def test_cli_bad_road_file_exit_2_one_line_nothing_written(tmp_path, capsys, ext, make):
    from jaxtyre.cli import main

    path = tmp_path / f"bad{ext}"
    path.write_bytes(make().encode("latin-1"))
    out = tmp_path / "out"
    assert main(["simulate", "--road", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"jaxtyre simulate: error: {path}: line ") and "unknown key" in err
    assert not out.exists() or not any(out.iterdir())
    assert main(["simulate", "--road", "cleat", "--crg-v", "0.5", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--crg-v = 0.5 applies to OpenCRG roads (.crg) only" in err and err.count("\n") == 1


# ----------------------------------------------------------------------------- corruptions (hypothesis)

def corrupt(raw: bytes, seed: int, k: int) -> bytes:
    """`k` random edits of `raw`: truncate, delete, insert, replace a byte or a digit, drop,
    repeat or swap lines."""
    rng = random.Random(seed)
    b = bytearray(raw)
    junk = [b"", b" ", b"\r\n", b"\n", b"$", b"*", b"!", b"=", b"'", b"[", b"]", b"(", b"{", b"}", b"-", b"e",
            b"nan", b"inf", b"1e999", b"NOTAVAIL", b"**", b"\x00", b"\xff", b"9" * 12, b"-0.0-0.0"]
    for _ in range(k):
        if not b:
            break
        op = rng.randrange(8)
        i = rng.randrange(len(b))
        if op == 0:
            b = b[:i]
        elif op == 1:
            del b[i:i + rng.randrange(1, 40)]
        elif op == 2:
            b[i:i] = rng.choice(junk)
        elif op == 3:
            b[i] = rng.randrange(256)
        elif op == 4:
            digits = [j for j, c in enumerate(b) if 48 <= c <= 57]
            if digits:
                b[rng.choice(digits)] = rng.choice(b"0123456789.-+eE ")
        else:
            lines = bytes(b).split(b"\n")
            a, c = rng.randrange(len(lines)), rng.randrange(len(lines))
            if op == 5:
                del lines[a]
            elif op == 6:
                lines.insert(a, lines[c])
            else:
                lines[a], lines[c] = lines[c], lines[a]
            b = bytearray(b"\n".join(lines))
    return bytes(b)


COUNTS: dict = {}


def _never_but_value_error(reader, name, tmp_path, seed, k):
    with open(os.path.join(FIX, name), "rb") as fh:
        raw = fh.read()
    path = tmp_path / f"c{os.path.splitext(name)[1]}"
    path.write_bytes(corrupt(raw, seed, k))
    COUNTS[name] = COUNTS.get(name, 0) + 1
    try:
        reader(path)
    except ValueError as e:
        msg = str(e)
        assert msg.startswith(f"{path}: ") and "\n" not in msg, msg


SEEDS = st.integers(0, 2**32 - 1)
EDITS = st.integers(1, 4)
FUZZ = settings(max_examples=150, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@pytest.mark.parametrize("name", ["bumpy_lrfi.crg", "dip_krbi.crg"])
@FUZZ
@given(seed=SEEDS, k=EDITS)
def test_crg_corruptions_give_only_value_errors(tmp_path, name, seed, k):
    _never_but_value_error(crg.read_crg, name, tmp_path, seed, k)


@pytest.mark.parametrize("name", ["plank_mm.rdf", "polyline_cm.rdf"])
@FUZZ
@given(seed=SEEDS, k=EDITS)
def test_rdf_corruptions_give_only_value_errors(tmp_path, name, seed, k):
    _never_but_value_error(rdf.read_rdf, name, tmp_path, seed, k)


def test_corruption_counts():
    """The corrupted files tried per fixture (printed with -s; 150 each when the fuzz tests ran)."""
    print("corruptions tried:", COUNTS)
    assert all(n >= 150 for n in COUNTS.values())
