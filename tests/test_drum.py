"""The drum rig (SAE J2730): the drum's sag, its effective road against the rotated geometry,
the flat limit, the static contact length against two intersecting circles, and bad input."""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import numpy as np
import pytest
from helpers import cli

from jaxtyre import road
from jaxtyre.road.drum import contact_ratio, on_drum, sag
from jaxtyre.scenario import Scenario
from jaxtyre.models import build
from jaxtyre.models.rigid_ring.tyres import tyre

LOAD = 5778.0


def test_sag_closed_form():
    """sag(d) = R - sqrt(R^2 - d^2), in exact decimal arithmetic; d^2/(2R) for d << R; 0 at R = inf."""
    from decimal import Decimal, getcontext

    getcontext().prec = 40
    for R in (0.85, 2.0, 50.0):
        for d in (0.0, 1e-4, 0.01, 0.1, 0.5):
            D, RR = Decimal(d), Decimal(R)
            exact = float(RR - (RR * RR - D * D).sqrt())
            assert abs(float(sag(d, R)) - exact) <= 1e-15 * exact + 1e-30
        assert float(sag(1e-3, R)) == pytest.approx(1e-6 / (2 * R), rel=1e-6)
    assert float(sag(0.3, math.inf)) == 0.0


def _rotated_cam(a_e, b_e, c_e, R, h, s_lo, s_hi, top, offset, ds=2e-5):
    """The cam's lowest point resting on a cleat of height h over arcs s_lo .. s_hi of a drum of
    radius R, by brute force in the true geometry: every surface point (the drum, the cleat's top and
    its flanks) rotated onto the circle, the cam's lowest point `offset` (m) ahead of the top, which
    lies under arc position `top`; minus the same on the bare drum."""
    s = np.arange(top - 1.2 * a_e, top + 1.2 * a_e, ds)
    z = np.where((s >= s_lo) & (s <= s_hi), h, 0.0)
    phi = (s - top) / R
    pts = [((R + z) * np.sin(phi), (R + z) * np.cos(phi) - R)]
    for edge in (s_lo, s_hi):  # the cleat's flanks, radial lines
        zz = np.linspace(0.0, h, 200)
        ph = (edge - top) / R
        pts.append(((R + zz) * np.sin(ph), (R + zz) * np.cos(ph) - R))
    bare = (R * np.sin(phi), R * np.cos(phi) - R)

    def rest(x, y):
        xi = np.abs(x - offset) / a_e
        ok = xi < 1.0
        sig = (1.0 - xi[ok] ** c_e) ** (1.0 / c_e)
        return np.max(y[ok] - b_e * (1.0 - sig))

    return max(rest(x, y) for x, y in pts) - rest(*bare)


def test_drum_cam_against_rotated_geometry():
    """One cam on the cleat on a 0.85 m drum: the envelope (sag on the arc) against the cleat rotated
    onto the drum (radial flanks, top on radius R + h): within 0.25 mm (the approximations of
    docs/drum.md; measured 0.16 mm), while the drum moves it by up to 3 mm from the flat road."""
    p = tyre("frey_ps2", LOAD)
    h, L, R = 0.0095, 0.019, 0.85
    prof = road.cleat(height=h, length=L, margin=0.7)
    o = 0.5 * float(on_drum(p, R).l_s)
    wc = np.asarray(road.cam_height(prof, p.a_e, p.b_e, p.c_e, drum_radius=R, drum_offset=o))
    flat = np.asarray(road.cam_height(prof, p.a_e, p.b_e, p.c_e))
    x = np.asarray(prof.x)
    worst, moved = 0.0, 0.0
    for xc in np.arange(-0.12, 0.121, 0.01):  # the cam's lowest point relative to the cleat's centre
        j = int(np.argmin(np.abs(x - xc)))
        ref = _rotated_cam(float(p.a_e), float(p.b_e), float(p.c_e), R, h, -L / 2, L / 2, x[j] - o, o)
        worst = max(worst, abs(wc[j] - ref))
        moved = max(moved, abs(wc[j] - flat[j]))
    assert worst < 2.5e-4, worst
    assert moved > 1e-3, moved


def test_bare_drum_is_zero_and_flat_limit_identical():
    p = tyre("frey_ps2", LOAD)
    bare = road.envelope(road.flat(margin=0.6), p.a_e, p.b_e, p.c_e, p.l_s, drum_radius=0.85)
    assert not np.any(np.asarray(bare.w)) and not np.any(np.asarray(bare.tan_beta))
    prof = road.cleat(height=0.0095, length=0.019, margin=0.6)
    a = road.envelope(prof, p.a_e, p.b_e, p.c_e, p.l_s)
    b = road.envelope(prof, p.a_e, p.b_e, p.c_e, p.l_s, drum_radius=math.inf)
    for k in ("w", "tan_beta", "dwdx"):
        assert np.array_equal(np.asarray(getattr(a, k)), np.asarray(getattr(b, k)))


def test_drum_trace_tends_to_the_flat_trace():
    """rig drum with R = inf is the fixed axle bit for bit (its start and its right-hand side on the
    cleat, at states off equilibrium); the trace at R = 1e9 m is that at R = inf within 1e-9 of the
    peak (both rigs passed to one compiled solve)."""
    from jaxtyre.models.rigid_ring.equations import RRT10
    from jaxtyre.models.rigid_ring.rigs import FixedAxle

    base = Scenario(rig="drum", drum_radius=1e9, duration=0.1, t_obstacle=0.05, sample_rate=1000.0)
    b = build(base)
    p = b.params
    flat_road = road.envelope(b.profile, p.a_e, p.b_e, p.c_e, p.l_s)
    drum_inf = eqx.tree_at(lambda r: r.drum_radius, b.rig, math.inf)
    fixed = FixedAxle(b.rig.speed, b.rig.load, b.rig.x_start)
    (y_f, s_f), (y_d, s_d) = fixed.initial(p), drum_inf.initial(p)
    leaves = lambda t: [np.asarray(v) for v in jax.tree_util.tree_leaves(t)]  # noqa: E731
    assert all(np.array_equal(u, v) for u, v in zip(leaves((y_f, s_f)), leaves((y_d, s_d))))
    rng = np.random.default_rng(0)
    for t in (0.0, 0.04, 0.05, 0.06):
        y = jax.tree_util.tree_map(lambda v: v * (1.0 + 1e-3 * rng.standard_normal()) + 1e-4 * rng.standard_normal(), y_f)
        out_f = fixed.rhs(t, y, p, RRT10, flat_road, s_f)
        out_d = drum_inf.rhs(t, y, p, RRT10, flat_road, s_d)
        assert all(np.array_equal(u, v) for u, v in zip(leaves(out_f), leaves(out_d)))
    far = b.solver.run(p, b.extra, b.road, b.rig)
    inf = b.solver.run(p, b.extra, flat_road, drum_inf)
    for k in ("Fx", "Fz"):
        g, i = (np.asarray(getattr(t, k)) for t in (far, inf))
        assert np.max(np.abs(g - i)) <= 1e-9 * np.max(np.abs(i)), (k, np.max(np.abs(g - i)))
    assert np.max(np.asarray(inf.Fz)) > 1.2 * LOAD  # the cleat was passed


def _two_circle_chord(r_t, r_d, delta):
    """Half length of the common chord of circles r_t, r_d whose centres are r_t + r_d - delta apart."""
    D = r_t + r_d - delta
    x = (D * D + r_t * r_t - r_d * r_d) / (2.0 * D)
    return math.sqrt(r_t * r_t - x * x)


@pytest.mark.parametrize("name", ["frey_ps2", "tno_205_60r15"])
def test_static_contact_length_two_circles(name):
    """The drum's contact length against the exact chord of two intersecting circles at the depth that
    gives the flat patch (the first-order law's error is O(delta / R): 0.4 % at 0.85 m; within 0.6 %), and it shortens."""
    p = tyre(name, LOAD)
    r_t, a_flat = float(p.r_free), float(p.a_half)
    delta = r_t - math.sqrt(r_t * r_t - a_flat * a_flat)  # the flat chord a_flat at depth delta
    for R in (0.85, 2.0, 10.0):
        a = float(on_drum(p, R).a_half)
        assert a == pytest.approx(_two_circle_chord(r_t, R, delta), rel=0.006)
        assert a < a_flat
    if name != "frey_ps2":
        return
    b = build(Scenario(tyre=name, rig="drum", drum_radius=0.85, duration=0.1, t_obstacle=0.05))
    s = b.model.summary(b)["drum"]
    assert s["contact_length_m"] == pytest.approx(2 * _two_circle_chord(r_t, 0.85, delta), rel=0.006)
    assert s["k_contact_N_m"] == pytest.approx(float(p.k_contact) * s["contact_length_m"] / (2 * a_flat), rel=1e-12)
    # the static state on the drum carries the load through the softer contact: a lower axle
    z_drum = b.rig.initial(b.params)[1].z_axle0
    assert float(z_drum) < float(build(Scenario(tyre=name, duration=0.1, t_obstacle=0.05)).rig.initial(b.params)[1].z_axle0)
    assert float(contact_ratio(r_t, math.inf)) == 1.0


def test_flexring_contact_road_on_drum():
    """The blocks' road on a drum: the profile less R - sqrt(R^2 - (x - x_rim)^2); curvature 0 is the
    flat road exactly."""
    from jaxtyre.models.flexring.scenario import contact_road

    prof = road.cleat(height=0.0095, length=0.019, margin=0.5)
    flat = contact_road(prof, 0.004)
    drum = contact_road(prof, 0.004, drum_radius=0.85)
    x = np.linspace(-0.3, 0.3, 61)
    for x_rim in (0.0, 0.07):
        expect = np.asarray(flat(x)) - (0.85 - np.sqrt(0.85**2 - (x - x_rim) ** 2))
        assert np.allclose(np.asarray(drum(x, x_rim)), expect, atol=1e-15, rtol=0)
        assert np.array_equal(np.asarray(flat(x, x_rim)), np.asarray(flat(x)))


@pytest.mark.parametrize("args, words", [
    (["--rig", "drum"], "--drum-radius"),
    (["--rig", "drum", "--drum-radius", "0.2"], "unloaded radius"),
    (["--rig", "drum", "--drum-radius", "nan"], "number"),
    (["--rig", "drum", "--drum-radius", "-1"], "unloaded radius"),
    (["--drum-radius", "1.0"], "drum"),
])
def test_bad_drum_radius_exits_2(tmp_path, args, words):
    rc, out, err = cli("simulate", *args, "--duration", "0.1", "--out", tmp_path / "o")
    assert rc == 2, (rc, err)
    assert err.count("\n") == 1 and words in err and "Traceback" not in err, err
