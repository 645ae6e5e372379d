"""jaxtyre.models.rigid_ring.modes, jaxtyre.modes and the `jaxtyre modes` command.

The unloaded (clamped-rim) frequencies are checked against an independent,
hand-built mass and stiffness matrix (scipy.linalg.eigh), and the TNO tyre's
against the MF-Swift property file's FREQ_LONG / FREQ_WINDUP.
"""

from __future__ import annotations

import json
import math

import jax
import numpy as np
import pytest
import scipy.linalg

import jaxtyre  # noqa: F401  (float64)
from jaxtyre.models.rigid_ring.equations import MODELS
from jaxtyre.models.rigid_ring.modes import DAMPERS, find, modes
from jaxtyre.models.rigid_ring.tyres import TYRE_NAMES, tyre

# Start JAX's backend now, outside any captured stream: a backend's one-time start-up
# warning (printed on some machines) must not count as a line of a command's stderr.
jax.devices()

FREQ_LONG = 76.63  # Hz, TNO 205/60 R15 property file: in-plane translational belt mode
FREQ_WINDUP = 67.73  # Hz, rotational belt mode
LOADS = {"frey_ps2": 5778.0, "tno_205_60r15": 4000.0, "van_225_70r15c": 5616.0}

BELT_X, BELT_Z, WINDUP = "belt fore-aft (ring x)", "belt vertical (ring z)", "belt windup (ring rotation)"


from helpers import cli  # noqa: E402  (shared: tests/helpers.py)


def rel(a, b):
    return abs(a - b) / abs(b)


# --------------------------------------------------------------------------
# the command
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tno_modes(tmp_path_factory):
    out = tmp_path_factory.mktemp("modes") / "out"
    rc, stdout, stderr = cli("modes", "--model", "rrt10", "--tyre", "tno_205_60r15", "--load", 4000, "--out", out)
    assert rc == 0, stderr
    assert [p.name for p in out.iterdir()] == ["modes.json"]
    with open(out / "modes.json") as fh:
        return json.load(fh), stdout


def test_modes_command_tno_belt_frequencies(tno_modes):
    result, _ = tno_modes
    assert result["model"] == "rrt10" and result["tyre"] == "tno_205_60r15" and result["load_N"] == 4000.0
    assert isinstance(result["wall_s"], float)
    unloaded = result["unloaded"]
    names = [m["name"] for m in unloaded]
    for label in (BELT_X, BELT_Z, WINDUP):
        assert names.count(label) == 1, (label, names)
    by_name = {m["name"]: m for m in unloaded}
    assert rel(by_name[BELT_X]["frequency_hz"], FREQ_LONG) < 0.02
    assert rel(by_name[BELT_Z]["frequency_hz"], FREQ_LONG) < 0.02
    assert rel(by_name[WINDUP]["frequency_hz"], FREQ_WINDUP) < 0.02
    for m in unloaded:
        if m["name"].startswith("belt"):
            assert 0.0 < m["damping_ratio"] < 1.0, m
        # the dominant motion carries the largest energy share; the shares sum to ~1
        share = m["energy_share"]
        assert max(share, key=share.get) == m["name"]
        assert sum(share.values()) == pytest.approx(1.0, abs=1e-3)
    freqs = [m["frequency_hz"] for m in unloaded]
    assert freqs == sorted(freqs)


def test_modes_command_prints_the_table(tno_modes):
    result, stdout = tno_modes
    lines = stdout.splitlines()
    assert any(line.startswith("unloaded") for line in lines)
    assert any(line.startswith("loaded") for line in lines)
    for cond in ("unloaded", "loaded"):
        for m in result[cond]:
            row = [line for line in lines if line.strip().startswith(m["name"])
                   and f"{m['frequency_hz']:.2f}" in line]
            assert row, f"{cond} mode {m['name']} at {m['frequency_hz']:.2f} Hz is not in the table"
            assert f"{m['damping_ratio']:.3f}" in row[0]


def test_modes_command_loaded(tno_modes):
    result, _ = tno_modes
    loaded = result["loaded"]
    assert len(loaded) >= 5
    for m in loaded:
        assert math.isfinite(m["frequency_hz"]) and m["frequency_hz"] > 0
        assert math.isfinite(m["damping_ratio"])


@pytest.mark.parametrize("args, names", [
    (("--model", "rrt99"), ["--model", "rrt99"]),
    (("--tyre", "nope"), ["--tyre", "nope"]),
    (("--load", -1), ["--load", "-1"]),
    (("--load", "nan"), ["--load", "nan"]),
], ids=["model", "tyre", "negative-load", "nan-load"])
def test_modes_command_bad_input(args, names, tmp_path):
    out = tmp_path / "out"
    rc, stdout, stderr = cli("modes", *args, "--out", out)
    assert rc == 2
    assert len(stderr.splitlines()) == 1 and "Traceback" not in stderr
    for n in names:
        assert n in stderr
    assert not out.exists()


# --------------------------------------------------------------------------
# an analytic check, independent of the tyre derivations
# --------------------------------------------------------------------------


def _undamped(p):
    return p.replace(**{n: 0.0 for n in DAMPERS})


def analytic_unloaded(p, rigid_rotation: bool) -> list[float]:
    r"""Natural frequencies (Hz) of the clamped-rim tyre off the road, from M and K by hand.

    Vertical, coordinates $(z_b, z_t)$: $k_z$ rim to ring, $k_{vr}$ ring to tread, nothing below.
    In plane, coordinates $(x_b, \theta_b, x_t)$ (absolute; the rim is fixed): $k_x$ on $x_b$,
    $k_\theta$ on $\theta_b$, and $k_{cr}$ on the tread's deflection from the belt's bottom
    point, $u = x_t - x_b + r_{eff}\theta_b$, whose force turns the ring with the arm of the
    loaded radius $r_l$ (ring centre to tread: the modes' reference state carries 1 N, so
    $r_l = r_{free} - (1\,\mathrm{N} + m_{ring} g)/k_{vr}$): $K$ is not symmetric. With the
    rotation rigid (RRT8, RRT7) the ring turns with the clamped rim: $\theta_b \equiv 0$.
    """
    f = lambda n: float(getattr(p, n))  # noqa: E731
    kz, kvr = f("k_z"), f("k_vr")
    k_vert = np.array([[kz + kvr, -kvr], [-kvr, kvr]])
    m_vert = np.diag([f("m_ring"), f("m_tread")])
    r = f("r_eff")
    if rigid_rotation:
        g = np.array([-1.0, 1.0])
        k_in = np.diag([f("k_x"), 0.0]) + f("k_cr") * np.outer(g, g)
        m_in = np.diag([f("m_ring"), f("m_tread")])
    else:
        r_l = f("r_free") - (1.0 + f("m_ring") * 9.81) / kvr
        g = np.array([-1.0, r, 1.0])
        h = np.array([-1.0, r_l, 1.0])
        k_in = np.diag([f("k_x"), f("k_theta"), 0.0]) + f("k_cr") * np.outer(h, g)
        m_in = np.diag([f("m_ring"), f("i_ring"), f("m_tread")])
    w2 = np.concatenate([scipy.linalg.eigh(k_vert, m_vert, eigvals_only=True),
                         np.real(scipy.linalg.eigvals(k_in, m_in))])
    return sorted(float(np.sqrt(x) / (2 * np.pi)) for x in w2)


@pytest.mark.parametrize("name", TYRE_NAMES)
@pytest.mark.parametrize("model", ["rrt10", "rrt8"])
def test_unloaded_frequencies_match_hand_built_matrices(name, model):
    p = _undamped(tyre(name, LOADS[name]))
    got = [m["frequency_hz"] for m in modes(p, MODELS[model], "unloaded")]
    want = analytic_unloaded(p, rigid_rotation=(model != "rrt10"))
    assert len(got) == len(want), (got, want)
    for g, w in zip(got, want):
        assert rel(g, w) < 1e-6, (got, want)


def test_unloaded_frequencies_of_an_arbitrary_tyre():
    """Not a derived tyre: round numbers, far from any calibration, dampers left in (they must not move f_n)."""
    p = tyre("frey_ps2", 5778.0).replace(
        k_x=4.0e5, k_z=3.0e5, k_theta=2.0e4, k_vr=9.0e5, k_cr=7.0e5,
        m_ring=6.0, i_ring=0.5, m_tread=0.4, r_eff=0.3,
        c_x=300.0, c_z=200.0, c_theta=20.0, c_vr=500.0, c_cr=400.0)
    got = [m["frequency_hz"] for m in modes(p, MODELS["rrt10"], "unloaded")]
    want = analytic_unloaded(p, rigid_rotation=False)
    assert len(got) == 5
    assert max(rel(g, w) for g, w in zip(got, want)) < 1e-6
    # damping ratios from the first-order perturbation: small dampers, small positive ratios
    for m in modes(p, MODELS["rrt10"], "unloaded"):
        assert 0.0 < m["damping_ratio"] < 0.5


def test_rigid_rotation_has_no_windup_mode():
    for model in ("rrt8", "rrt7"):
        unloaded = modes(tyre("tno_205_60r15", 4000.0), MODELS[model], "unloaded")
        names = [m["name"] for m in unloaded]
        assert WINDUP not in names, (model, names)
        assert len(unloaded) == 4  # ring x, ring z, tread x, tread z
        with pytest.raises(KeyError):
            find(unloaded, "windup")
    # RRT10 has it (the test above is not vacuous)
    assert find(modes(tyre("tno_205_60r15", 4000.0), MODELS["rrt10"], "unloaded"), "windup")


@pytest.mark.parametrize("model", list(MODELS))
@pytest.mark.parametrize("name", TYRE_NAMES)
def test_loaded_modes_exist_finite_positive(name, model):
    p = tyre(name, LOADS[name])
    loaded = modes(p, MODELS[model], "loaded", LOADS[name])
    assert len(loaded) >= 4
    for m in loaded:
        assert math.isfinite(m["frequency_hz"]) and m["frequency_hz"] > 0, m
        assert math.isfinite(m["damping_ratio"]), m
    # the road adds stiffness under the tread: its vertical mode rises with contact
    unloaded = modes(p, MODELS[model], "unloaded")
    assert find(loaded, "tread vertical")["frequency_hz"] > find(unloaded, "tread vertical")["frequency_hz"]


# --------------------------------------------------------------------------
# degenerate modes: the basis is chosen by a rule, not by rounding
# --------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_degenerate_subspace_basis_is_independent_of_the_input_basis(seed):
    """Two pure motions mixed by a random unitary matrix come back as the two pure motions."""
    from jaxtyre.models.rigid_ring.modes import _aligned_basis

    rng = np.random.default_rng(seed)
    n = 6
    forms = {"a": np.array([2.0, 0, 0, 0, 0, 0]), "b": np.array([0, 0, 3.0, 0, 0, 0]),
             "c": np.array([0, 0, 0, 0, 1.0, 0])}
    pure = np.zeros((n, 2), dtype=complex)
    pure[0, 0], pure[3, 0] = 1.0, 0.4j  # motion "a" (entry 3 carries no kinetic energy)
    pure[2, 1], pure[5, 1] = 1.0, -0.2  # motion "b"
    q, _ = np.linalg.qr(rng.normal(size=(2, 2)) + 1j * rng.normal(size=(2, 2)))
    basis, labels = _aligned_basis(pure @ q, forms)
    assert sorted(labels) == ["a", "b"]
    for j, lbl in enumerate(labels):
        e = {k: float(np.sum(d * np.abs(basis[:, j]) ** 2)) for k, d in forms.items()}
        assert e[lbl] / sum(e.values()) > 1 - 1e-12, (labels, e)


def hand_built_unloaded(p, rigid_rotation: bool):
    r"""(frequency Hz, first-order damping ratio, group) of each unloaded mode from M, C, K by hand.

    The same coordinates as `analytic_unloaded`; the dampers act where the springs do
    ($c_z, c_{vr}$ vertical; $c_x, c_\theta, c_{cr}$ in plane). For an undamped mode
    $\phi$ the first-order damping ratio is $\zeta = \phi^T C \phi / (2\omega\,\phi^T M \phi)$.
    """
    f = lambda n: float(getattr(p, n))  # noqa: E731
    groups = {}
    kv = lambda a, b: np.array([[a + b, -b], [-b, b]])  # noqa: E731
    groups["vertical"] = (kv(f("k_z"), f("k_vr")), kv(f("c_z"), f("c_vr")), np.diag([f("m_ring"), f("m_tread")]))
    r = f("r_eff")
    if rigid_rotation:
        g = h = np.array([-1.0, 1.0])
        groups["in-plane"] = (np.diag([f("k_x"), 0.0]) + f("k_cr") * np.outer(g, g),
                              np.diag([f("c_x"), 0.0]) + f("c_cr") * np.outer(g, g),
                              np.diag([f("m_ring"), f("m_tread")]))
    else:  # the moment arm: the loaded radius of the 1 N reference state (see analytic_unloaded)
        r_l = f("r_free") - (1.0 + f("m_ring") * 9.81) / f("k_vr")
        g, h = np.array([-1.0, r, 1.0]), np.array([-1.0, r_l, 1.0])
        groups["in-plane"] = (np.diag([f("k_x"), f("k_theta"), 0.0]) + f("k_cr") * np.outer(h, g),
                              np.diag([f("c_x"), f("c_theta"), 0.0]) + f("c_cr") * np.outer(h, g),
                              np.diag([f("m_ring"), f("i_ring"), f("m_tread")]))
    out = []
    for name, (k, c, m) in groups.items():
        # K may be non-symmetric: right and left eigenvectors; first-order damping
        # zeta = psi^T C phi / (2 w psi^T M phi)
        w2, psi, phi = scipy.linalg.eig(k, m, left=True, right=True)
        for j in range(len(w2)):
            w = math.sqrt(w2[j].real)
            v, u = np.real(phi[:, j]), np.real(psi[:, j])
            out.append((w / (2 * math.pi), float(u @ c @ v / (2 * w * (u @ m @ v))), name))
    return sorted(out)


def test_tno_degenerate_belt_modes_are_labelled_once_each():
    """The TNO tyre's belt fore-aft and vertical modes coincide (76.63 Hz): one of each, with the
    damping ratios of the two hand-built (in-plane, vertical) systems, in either order of the input basis."""
    p = tyre("tno_205_60r15", 4000.0)
    unloaded = modes(p, MODELS["rrt10"], "unloaded")
    bx, bz = find(unloaded, "fore-aft (ring"), find(unloaded, "vertical (ring")
    assert bx["frequency_hz"] == bz["frequency_hz"]
    assert "belt vertical (ring z)" not in bx["energy_share"]  # pure in-plane
    assert set(bz["energy_share"]) == {BELT_Z, "tread vertical"}  # pure vertical
    want = hand_built_unloaded(p, rigid_rotation=False)
    assert len(want) == len(unloaded)
    degenerate = {name: (fr, z) for fr, z, name in want if rel(fr, FREQ_LONG) < 1e-6}
    assert set(degenerate) == {"vertical", "in-plane"}
    assert rel(bx["damping_ratio"], degenerate["in-plane"][1]) < 1e-6
    assert rel(bz["damping_ratio"], degenerate["vertical"][1]) < 1e-6


@pytest.mark.parametrize("name", TYRE_NAMES)
def test_unloaded_damping_ratios_match_hand_built_matrices(name):
    p = tyre(name, LOADS[name])
    # paired by frequency to 1e-6 Hz, then damping: degenerate pairs match whatever their rounding
    got = sorted((round(m["frequency_hz"], 6), m["damping_ratio"]) for m in modes(p, MODELS["rrt10"], "unloaded"))
    want = sorted((round(fr, 6), z, g) for fr, z, g in hand_built_unloaded(p, rigid_rotation=False))
    for (fg, zg), (fw, zw, _) in zip(got, want):
        assert rel(fg, fw) < 1e-6 and rel(zg, zw) < 1e-6, (got, want)
