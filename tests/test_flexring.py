"""The flexible ring reference model: independent facts it must reproduce.

- hand-written forces = automatic differentiation of the strains (every term);
- unloaded ring frequencies n = 0..3 = the analytic tensioned ring on an elastic foundation;
- static load-deflection = the tyre's vertical stiffness; contact length vs pressure x area;
- undamped and frictionless, the mechanical energy less the axle's work is conserved over
  the cleat, converging faster than first order in the step (10x over a factor 4);
- implicit friction: stick below the limit, slide at mu f_n above it;
- peak Fz converged in the segment count; the cleat's Fx lobes; smoother than a point contact.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtyre  # noqa: F401
from jaxtyre.models.flexring.scenario import build_flex, simulate_flex
from jaxtyre.models.flexring.integrator import make_flex_simulator
from jaxtyre.models.flexring import equations as fr
from jaxtyre.models.flexring.params import vertical_stiffness
from jaxtyre.models.flexring.static import ring_modes
from jaxtyre.models.flexring.tyres import flexring_tyre, static_facts
from jaxtyre.scenario import Scenario
from jaxtyre.models.rigid_ring.tyres import REFERENCE_LOADS, TYRE_NAMES, tyre


@pytest.fixture(scope="module")
def cleat():
    """The default flexring cleat pass (frey_ps2, 10 km/h, 5778 N, 100 segments)."""
    cols, summary, b = simulate_flex(Scenario(model="flexring"))
    return cols, summary, b


def test_hand_written_forces_equal_autodiff(cleat):
    _, _, b = cleat
    p, road = b["params"], b["road"]
    i = int(np.argmax(b["states"][:, fr.RIM_X] > 0.0))  # a state with the cleat under the tyre
    q = jnp.asarray(b["states"][i])
    qd = jax.random.normal(jax.random.PRNGKey(1), q.shape)
    tips = fr.strains(p, road, q).x_tip + 1e-4 * jax.random.normal(jax.random.PRNGKey(2), (p.n_seg, p.n_blocks))
    a = jax.jit(fr.tyre_forces)(p, road, q, qd, tips, 5e-5)
    ref = jax.jit(fr.tyre_forces_autodiff)(p, road, q, qd, tips, 5e-5)
    scale = float(jnp.max(jnp.abs(ref.Q)))
    assert float(jnp.max(jnp.abs(a.Q - ref.Q))) < 1e-9 * scale
    np.testing.assert_allclose(np.asarray(a.x_tip), np.asarray(ref.x_tip), atol=1e-12)
    assert float(jnp.sum(ref.f_n)) > 1000.0  # the contact is really in it


def test_forces_at_every_window_position_relabelled(cleat):
    """The same physical state with the nodes relabelled by k segments (node i -> i + k, the rim
    turned by k segment angles) puts the contact window elsewhere in the arrays, across the wrap
    of index 0 for some k: the forces are the relabelled ones, and equal the autodiff reference."""
    _, _, b = cleat
    p, road = b["params"], b["road"]
    i = int(np.argmax(b["states"][:, fr.RIM_X] > 0.0))
    q = np.asarray(b["states"][i])
    qd = np.asarray(jax.random.normal(jax.random.PRNGKey(3), q.shape))
    tips = np.asarray(fr.strains(p, road, jnp.asarray(q)).x_tip) + 1e-4 * np.asarray(
        jax.random.normal(jax.random.PRNGKey(4), (p.n_seg, p.n_blocks)))
    n = 2 * p.n_seg
    base = fr.tyre_forces(p, road, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(tips), 5e-5)
    scale = float(jnp.max(jnp.abs(base.Q)))
    f = jax.jit(fr.tyre_forces)
    starts = set()
    for k in (0, 17, 40, 63, 80, 99):
        def turn(v):
            v = v.copy()
            v[:n] = np.roll(v[:n].reshape(p.n_seg, 2), k, axis=0).reshape(-1)
            return v
        qk, qdk = turn(q), turn(qd)
        qk[fr.RIM_THETA] += k * p.dphi
        a = f(p, road, jnp.asarray(qk), jnp.asarray(qdk), jnp.asarray(np.roll(tips, k, axis=0)), 5e-5)
        ref = fr.tyre_forces_autodiff(p, road, jnp.asarray(qk), jnp.asarray(qdk), jnp.asarray(np.roll(tips, k, axis=0)), 5e-5)
        assert float(jnp.max(jnp.abs(a.Q - ref.Q))) < 1e-9 * scale
        assert float(jnp.max(jnp.abs(a.Q - jnp.asarray(turn(np.asarray(base.Q)))))) < 1e-9 * scale
        np.testing.assert_allclose(np.asarray(a.x_tip), np.roll(np.asarray(base.x_tip), k, axis=0), atol=1e-12)
        starts.add(int(np.asarray(fr.window(p, jnp.asarray(qk[fr.RIM_THETA])))[0]))
    w = fr.window_segments(p)
    assert any(s0 + w > p.n_seg for s0 in starts) and any(s0 + w <= p.n_seg for s0 in starts)


def test_window_tips_carry_the_table_forward(cleat):
    """The integrator carries the contact window's block tips alone (`tyre_forces_window`): along
    the cleat pass (the window moving on a segment now and then, then the same states backwards,
    so that it moves back), its forces and tips equal those computed with the full tip table."""
    _, _, b = cleat
    p, road = b["params"], b["road"]
    states = np.asarray(b["states"])
    w = fr.window_segments(p)
    i0 = int(np.argmax(states[:, fr.RIM_X] > 0.0))
    seq = list(range(i0 - 60, i0 + 90, 2)) + list(range(i0 + 90, i0, -2))
    rng = np.random.default_rng(5)
    f_tab, f_win = jax.jit(fr.tyre_forces_soa), jax.jit(fr.tyre_forces_window)
    q0 = jnp.asarray(states[seq[0]])
    table = fr.strains(p, road, q0).x_tip
    carried = fr.window_tips(p, q0[fr.RIM_THETA], table)
    starts, touching = [int(carried.start)], 0
    for i in seq:
        q = fr.to_soa(p, jnp.asarray(states[i]))
        qd = jnp.asarray(0.1 * rng.standard_normal(q.shape))
        a = f_tab(p, road, q, qd, table, 5e-5)
        c = f_win(p, road, q, qd, carried, 5e-5)
        assert float(jnp.max(jnp.abs(a.Q - c.Q))) <= 1e-12 * float(jnp.max(jnp.abs(a.Q)))
        np.testing.assert_allclose(np.asarray(c.x_tip.tips), np.asarray(fr._window_of(a.x_tip, c.x_tip.start, w)),
                                   rtol=0, atol=1e-14)  # m: rounding (the two compile apart)
        table, carried = a.x_tip, c.x_tip
        starts.append(int(carried.start))
        touching += int(jnp.sum(c.f_n > 0.0) > 0)
    shifts = set(np.diff(starts).tolist())
    assert {1, -1} <= shifts and touching > 10, (shifts, touching)


def test_shifted_window_rows():
    """`_shift_window`: the rows a window from start s holds, as the window from s + d sees them
    (cyclic in the N segments); rows new to it take the fill's."""
    n, w, nb = 50, 18, 3
    for s0 in (0, 5, 40, 49):
        old = np.arange(w * nb, dtype=float).reshape(w, nb) + 1.0
        seg_of = {(s0 + j) % n: old[j] for j in range(w)}
        fill = -np.ones((w, nb))
        for d in (-w - 3, -w, -3, -1, 0, 1, 2, w - 1, w, w + 7, n - 1, -(n - 1)):
            got = np.asarray(fr._shift_window(jnp.asarray(old), jnp.asarray(d), n, jnp.asarray(fill)))
            want = np.stack([seg_of.get((s0 + d + j) % n, fill[j]) for j in range(w)])
            np.testing.assert_array_equal(got, want, err_msg=f"start {s0}, shift {d}")


def test_window_slices_fold_back_exactly():
    """`_fold_back` is the inverse of `_window_of` (along either axis, a window of w + 1 entries as
    the forces use, at every start, wrapped ones included): the entries at their cyclic places,
    zeros elsewhere."""
    n, m = 50, 19
    rows = np.arange(3 * n, dtype=float).reshape(3, n) + 1.0
    for s0 in range(n):
        idx = (s0 + np.arange(m)) % n
        win = np.asarray(fr._window_of(jnp.asarray(rows), s0, m, axis=1))
        np.testing.assert_array_equal(win, rows[:, idx])
        back = np.asarray(fr._fold_back(jnp.asarray(win), s0, n, axis=1))
        want = np.zeros_like(rows)
        want[:, idx] = rows[:, idx]
        np.testing.assert_array_equal(back, want)
        np.testing.assert_array_equal(np.asarray(fr._fold_back(jnp.asarray(win.T), s0, n)), want.T)


def test_banded_jacobians_equal_the_dense_ones(cleat):
    """The static equations' Jacobian and the damping matrix from the coloured tangents
    (`flexring_static.banded_jacobian`) equal `jax.jacfwd`'s, with the cleat in the contact, at
    the state as it is and relabelled so that the contact window wraps past node 0; the node
    block really is banded (`BAND` nodes), and the stiffness from the Newton Jacobian
    (`stiffness_from`) is the one differentiated directly."""
    from jaxtyre.models.flexring import static as st

    _, _, b = cleat
    p, road = b["params"], b["road"]
    n = 2 * p.n_seg
    i = int(np.argmax(b["states"][:, fr.RIM_X] > 0.0))  # the cleat under the tyre
    q0 = np.asarray(b["states"][i])
    w = fr.window_segments(p)
    wraps = []
    for k in range(p.n_seg):
        qk = q0.copy()
        qk[:n] = np.roll(q0[:n].reshape(p.n_seg, 2), k, axis=0).reshape(-1)
        qk[fr.RIM_THETA] += k * p.dphi
        s0 = int(np.asarray(fr.window(p, jnp.asarray(qk[fr.RIM_THETA])))[0])
        if k == 0 or (s0 + w > p.n_seg and not wraps[1:]):
            wraps.append(qk)
    assert len(wraps) == 2
    ps = p.replace(mu0=0.0, ct_block=0.0)
    node = np.arange(n) // 2
    d = np.abs(node[:, None] - node[None, :])
    far = np.minimum(d, p.n_seg - d) > st.BAND
    # the references compiled once (op by op, jacfwd's 200 tangents took 80 s on a slow machine)
    parts = jax.jit(lambda y, *a: st._newton_parts(p, road, y, *a))
    dense_of = jax.jit(lambda y, *a: jax.jacfwd(lambda u: st._newton_parts(p, road, u, *a)[0])(y))
    damping_of = jax.jit(lambda q, tips: -jax.jacfwd(
        lambda v: fr.tyre_forces(ps, road, q, jnp.zeros_like(q).at[:n].set(v), tips, 1.0).Q[:n])(jnp.zeros(n)))
    for q in map(jnp.asarray, wraps):
        spin = 8.0  # rad/s
        args = (q[fr.RIM_X], 5000.0, spin, q[fr.RIM_THETA])
        y = st.unknowns(p, q)
        _, J = parts(y, *args)
        dense = dense_of(y, *args)
        scale = float(jnp.max(jnp.abs(dense)))
        assert float(jnp.max(jnp.abs(J - dense))) < 1e-13 * scale
        assert float(jnp.max(jnp.abs(dense[:n, :n][far]))) == 0.0  # the band holds
        assert int(jnp.sum(dense[n, :n] != 0)) > n // 2  # the rim's row is dense
        K = np.asarray(st._stiffness(p, road, q))
        np.testing.assert_allclose(st.stiffness_from(p, np.asarray(J), spin), K, rtol=0, atol=1e-12 * np.max(np.abs(K)))
        tips = fr.strains(p, road, q).x_tip
        C = st._damping(p, road, q)
        Cd = damping_of(q, tips)
        assert float(jnp.max(jnp.abs(Cd))) > 0.0
        assert float(jnp.max(jnp.abs(C - Cd))) < 1e-13 * float(jnp.max(jnp.abs(Cd)))
        assert float(jnp.sum(fr.strains(p, road, q).delta > 0)) > 10  # blocks in contact


@pytest.mark.parametrize("name", ["frey_ps2", "tno_205_60r15"])
def test_ring_frequencies_match_the_analytic_ring(name):
    modes = ring_modes(flexring_tyre(name), n_max=3)
    assert [m["n"] for m in modes] == [0, 1, 2, 3]
    for m in modes:
        assert abs(m["discrete_hz"] / m["analytic_hz"] - 1.0) < 0.02, m
        assert abs(m["discrete_hz"] / m["analytic_hz"] - 1.0) < 1e-3, m  # in fact much closer


@pytest.mark.parametrize("name", TYRE_NAMES)
def test_n2_and_n3_match_the_ring_formula_by_hand(name):
    """n = 0 and 1 are calibrated (to the rigid ring's rotation and translation); n = 2 and 3
    are not: the discrete ring's lowest n = 2, 3 frequencies against the continuous tensioned
    ring on a radial + tangential foundation, its moduli taken here from the node values
    (per length: / (R dphi); EA, EI = k l0, l0 the chord; T0 = q R) and its 2 x 2 stiffness
    per n written out (u = U cos n phi, v = V sin n phi; strain (u + v')/R, curvature change
    (v' - u'')/R^2, tension and follower pressure (T0 / 2R) int (u'^2 - u^2)):
        K_uu = R k_r + EA/R + T0/R (n^2 - 1) + EI/R^3 n^4,  K_uv = EA/R n + EI/R^3 n^3,
        K_vv = R k_t + EA/R n^2 + EI/R^3 n^2,              M = rho A R.
    measured: largest error 0.019 % (frey_ps2), 0.026 % (tno), 0.037 % (van); asserted 0.1 %
    (the discretisation error of 100 segments at n = 3).
    """
    p = flexring_tyre(name)
    R, dphi = float(p.r_belt), 2 * math.pi / p.n_seg
    ds, l0 = R * dphi, 2 * R * math.sin(dphi / 2)
    rho_a, k_r, k_t = float(p.m_node) / ds, float(p.k_r) / ds, float(p.k_t) / ds
    ea, ei, t0 = float(p.k_ext) * l0, float(p.k_bend) * l0, float(p.q_press) * R
    modes = {m["n"]: m["discrete_hz"] for m in ring_modes(p, n_max=3)}
    for n in (2, 3):
        kuu = R * k_r + ea / R + t0 / R * (n * n - 1) + ei / R**3 * n**4
        kuv = ea / R * n + ei / R**3 * n**3
        kvv = R * k_t + ea / R * n * n + ei / R**3 * n * n
        w2 = np.linalg.eigvalsh(np.array([[kuu, kuv], [kuv, kvv]]) / (rho_a * R))
        f_hand = math.sqrt(w2[0]) / (2 * math.pi)
        assert modes[n] == pytest.approx(f_hand, rel=1e-3), (name, n, modes[n], f_hand)
    assert modes[1] < modes[2] < modes[3]  # the bending stiffness orders them


@pytest.mark.parametrize("name", TYRE_NAMES)
def test_static_stiffness_matches_the_tyre(name):
    """Calibrated at the reference load (not checked here: that is the calibration target);
    away from it the ring's own load-deflection: within 3 % of the tyre's K_V over +-10 % of
    the load (measured with the seed 002 Eq. 3 blocks: -2.0 / +1.9 % frey, -1.9 / +1.8 % tno,
    -0.8 / +0.8 % van), progressive (a ring's contact patch grows with the deflection), by
    at most 15 % at half / 1.5 x the load (measured -10.7 / +8.5 % frey)."""
    load = REFERENCE_LOADS[name]
    kv = vertical_stiffness(tyre(name, load))
    p = flexring_tyre(name)
    k = {s: static_facts(p, s * load)["stiffness_N_per_m"] for s in (0.5, 0.9, 1.1, 1.5)}
    assert abs(k[0.9] / kv - 1.0) < 0.03 and abs(k[1.1] / kv - 1.0) < 0.03, k
    assert k[0.9] < kv < k[1.1]  # progressive through the calibration point
    assert k[0.5] < k[0.9] < k[1.1] < k[1.5]  # progressive
    assert 0.85 < k[0.5] / kv and k[1.5] / kv < 1.15


def test_contact_length_against_pressure_area():
    """Calibrated to the pressure-area rule at 5778 N (not checked here); at 4000 and 7000 N
    the rule, length = load / (p w) (Frey's 29 psi and rolling tread width), and the ring part
    measured with the seed 002 Eq. 3 blocks: 125 vs 109 mm (+14.4 %) and 175 vs 191 mm (-8.4 %).

    Guaranteed by the ring's shape: the rule is linear in the load, a flattened ring's patch
    grows slower (a rigid circle's chord grows like sqrt(deflection)), so the ring's patch is
    longer than the rule below the calibration load and shorter above it; its growth from 4000
    to 7000 N lies between the chord's sqrt(d7 / d4) and the rule's 7 / 4; and it is shorter
    than the chord 2 sqrt(2 r d - d^2) of the unloaded tread circle cut by the road (the belt,
    nearly inextensible, bulges beside the patch instead of flattening to the chord).
    """
    from jaxtyre.models.rigid_ring.tyres import FREY

    p = flexring_tyre("frey_ps2")
    facts = {load: static_facts(p, load) for load in (4000.0, 7000.0)}
    dev, chord = {}, {}
    for load, f in facts.items():
        rule = load / (FREY.pressure * FREY.rolling_tread_width)
        assert 2 * float(tyre("frey_ps2", load).a_half) == pytest.approx(rule, rel=1e-12)  # the tyre uses the rule
        dev[load] = f["contact_length_m"] / rule - 1.0
        d = f["deflection_m"]
        chord[load] = 2 * math.sqrt(2 * float(p.r_free) * d - d * d)
        assert f["contact_length_m"] < chord[load], (load, f, chord[load])
    assert 0.0 < dev[4000.0] < 0.15 and -0.15 < dev[7000.0] < 0.0, dev  # measured +14.4 %, -8.4 %
    growth = facts[7000.0]["contact_length_m"] / facts[4000.0]["contact_length_m"]  # measured 1.40
    assert math.sqrt(facts[7000.0]["deflection_m"] / facts[4000.0]["deflection_m"]) < growth < 7000.0 / 4000.0


def test_energy_is_conserved_undamped_frictionless(cleat):
    _, _, b = cleat
    p = b["params"].undamped(friction=False)
    drift = []
    for factor in (1.0, 0.25):
        sim = make_flex_simulator(p, b["rig"], 0.5, 2000.0, b["sim"].dt * factor, with_energy=True)
        outs, _ = jax.jit(sim)(p, b["road"], b["q0"], b["qd0"])
        e = np.asarray(outs.energy)
        fz = np.asarray(outs.Fz)
        assert fz.max() > 6500.0  # it did hit the cleat
        drift.append(np.max(np.abs(e - e[0])))
    # the potential energy swings by 36 J over the pass (belt entering and leaving the patch,
    # the cleat): 0.05 J is 1.4e-3 of it (measured 1.68 mJ with the default imex scheme, 0.41 mJ with
    # velocity Verlet at its 5e-5 s)
    assert drift[0] < 0.05
    # converging faster than first order in the step (16x over a factor 4 for second order, 4x for
    # first; asserted 6x). Measured with the imex scheme 1.68, 0.70 and 0.166 mJ at 1, 1/2 and 1/4 of its 1.25e-4 s
    # step (10x over the factor 4; the largest error late in the undamped ringing, t = 0.45-0.48 s);
    # with Verlet 0.41, 0.23 and 0.019 mJ at 1, 1/2, 1/4 of 5e-5 s (21x), its largest error one jump
    # as the blocks leave the cleat (t = 0.33 s), whose size depends on where in a step the event falls
    # (1.8x only between 1 and 1/2), so the order is measured over a factor 4.
    assert drift[1] < drift[0] / 6.0


def test_friction_sticks_below_the_limit_and_slides_at_it():
    p = flexring_tyre("frey_ps2")
    f_n = jnp.array([100.0, 100.0, 0.0])
    x_b = jnp.array([0.0, 0.0, 0.3])
    v_b = jnp.zeros(3)
    dt = 1e-4
    c = p.kt_block
    small = 0.5 * float(fr.friction_coefficient(p, 100.0 / p.block_area, 0.0)) * 100.0 / c
    x_old = jnp.array([small, 1.0, 0.1])  # sheared half the limit / far beyond it / no contact
    x_new, f_t = fr.friction(p, f_n, x_b, v_b, x_old, dt)
    assert float(x_new[0]) == pytest.approx(small)  # stuck: the tip stays
    assert float(f_t[0]) == pytest.approx(c * small)
    vel = (float(x_new[1]) - 1.0) / dt
    assert vel < 0  # slides back toward the base
    mu = float(fr.friction_coefficient(p, 100.0 / p.block_area, abs(vel)))
    assert float(f_t[1]) == pytest.approx(mu * 100.0, rel=1e-9)  # sliding force = mu(p, v) f_n
    assert float(x_new[2]) == 0.3 and float(f_t[2]) == 0.0


def test_cleat_pass_lobes_and_outputs(cleat):
    cols, summary, _ = cleat
    f = summary["features"]
    assert summary["segments"] == 100 and summary["ok"]
    assert f["Fz_static_N"] == pytest.approx(5778.0, rel=1e-6)
    assert f["Fz_rise_pct"] > 10.0
    assert f["Fx_min_N"] < -300.0 and f["Fx_max_N"] > 300.0
    t = cols["t_s"]
    fx = cols["Fx_N"]
    impact = (t > 0.18) & (t < 0.32)
    i_min = np.argmin(np.where(impact, fx, np.inf))
    i_max = np.argmax(np.where(impact, fx, -np.inf))
    assert t[i_min] < t[i_max]  # the negative lobe first
    assert summary["compile_s"] > 0 and summary["run_s"] > 0


def test_smoother_than_a_point_contact(cleat):
    """A point follower on the raw profile (the rigid ring without its cams) jumps at the
    cleat's edges; the flexible belt spreads the 19 mm cleat over its ~100 mm patch."""
    from jaxtyre.road.envelope import EffectiveRoad
    from jaxtyre.models import build

    cols, _, _ = cleat
    rb = build(Scenario(model="rrt10"))
    prof = rb.profile
    z = np.asarray(prof.z)
    slope = np.gradient(z, prof.dx)
    point = EffectiveRoad(prof.x0, prof.dx, jnp.asarray(z), jnp.asarray(slope), jnp.asarray(slope))
    tr = rb.solver.run(rb.params, rb.extra, point)
    fz_point = np.asarray(tr.Fz)

    def roughness(fz):
        return np.max(np.abs(np.diff(fz)))  # largest change between 0.5 ms samples

    assert roughness(cols["Fz_N"]) < 0.5 * roughness(fz_point)


def test_peak_force_converges_in_the_segment_count(cleat):
    _, s100, _ = cleat
    _, s200, _ = simulate_flex(Scenario(model="flexring", segments=200))
    a, b = s100["features"]["Fz_max_N"], s200["features"]["Fz_max_N"]
    assert abs(b / a - 1.0) < 0.02


def test_bad_discretisation_is_rejected():
    with pytest.raises(ValueError, match="segments = 20"):
        flexring_tyre("frey_ps2", n_seg=20)
    with pytest.raises(ValueError, match="built-in tyre"):
        build_flex(Scenario(model="flexring", tyre="no_such_file.toml"))


def test_simulate_command_writes_the_flexring_outputs(tmp_path):
    import json
    import os

    from helpers import cli
    from test_cli import PNG_SIGNATURE, read_trace

    out = tmp_path / "flex"
    rc, stdout, err = cli("simulate", "--model", "flexring", "--duration", "0.3", "--t-obstacle", "0.15",
                          "--out", out)
    assert rc == 0, err
    s = json.loads((out / "summary.json").read_text())
    for key in ("segments", "compile_s", "run_s"):
        assert key in s
    assert s["segments"] == 100 and s["ok"]
    header, cols = read_trace(out)
    assert header[:4] == ["t_s", "x_m", "Fx_N", "Fz_N"]
    assert np.all(np.isfinite(cols["Fz_N"])) and cols["Fz_N"].max() > 6000.0
    for png in ("trace.png", "belt.png"):
        assert (out / png).read_bytes()[:8] == PNG_SIGNATURE
    assert not [f for f in os.listdir(out) if f.endswith(".tmp")]


@pytest.mark.parametrize("args, needle", [
    (("--segments", "20"), "--segments = 20"),
    (("--segments", "400"), "--segments = 400"),
    (("--blocks", "0"), "--blocks = 0"),
    (("--dt", "1e-3"), "--dt = 0.001"),
    (("--params", "x.toml"), "--params"),
])
def test_simulate_flexring_bad_input(tmp_path, args, needle):
    from helpers import cli

    out = tmp_path / "bad"
    rc, _, err = cli("simulate", "--model", "flexring", *args, "--out", out)
    assert rc == 2
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def _static_shares(p, load):
    """Static solve at `load`: (deflection, belt centroid rise over the rim, tread compression at the
    patch centre, force-weighted mean tread compression, blocks in contact), all from the solved state."""
    from jaxtyre.models.flexring.static import static_solve
    from jaxtyre.models.flexring.tyres import flat_road

    road = flat_road()
    q, info = static_solve(p, road, load)
    X = np.asarray(q[: 2 * p.n_seg]).reshape(p.n_seg, 2)
    centroid = float(X[:, 1].mean() - q[fr.RIM_Z])  # equal node masses: the belt's mass centre
    delta = np.asarray(fr.strains(p, road, q).delta).reshape(-1)
    f_n = np.where(delta > 0, float(p.k_block) * delta * (1 + delta / float(p.h_tread)), 0.0)
    return info["deflection_m"], centroid, float(delta.max()), float((f_n * delta).sum() / f_n.sum()), int((delta > 0).sum())


@pytest.mark.parametrize("name", TYRE_NAMES)
def test_blocks_from_eq3_and_in_parallel_the_rigid_ring_contact(name):
    """Each block: seed 002 Eq. 3 by hand, c = P/100 dA/h E(S), dA = 2 pi R w / (N n_b), P = 70 %,
    h = 10 mm, E = 10^(5.33905 + 0.020477 x 65) Pa (Shore 65). Measured 2.48e5 (frey), 1.91e5 (tno),
    2.34e5 N/m (van) per block. Away from the calibration load (0.9, 1.1 x) the blocks that touch
    the road in the static solve, in parallel, against the rigid ring's k_contact (Eq. 3 over its
    own patch 2a x w): within 8 % (the ring's patch differs from the rigid ring's 2a by up to 13 %,
    test_contact_length_against_pressure_area, and the count is an integer of 30-40; measured
    -4.8 .. +5.9 %)."""
    from jaxtyre.models.rigid_ring.tyres import TREADS

    p = flexring_tyre(name)
    w = TREADS[name].width
    area = 2 * math.pi * float(p.r_belt) * w / (p.n_seg * p.n_blocks)
    assert float(p.block_area) == pytest.approx(area, rel=1e-12)
    assert float(p.h_tread) == pytest.approx(0.010)
    assert float(p.r_belt) == pytest.approx(float(tyre(name, REFERENCE_LOADS[name]).r_free) - 0.010)
    assert float(p.k_block) == pytest.approx(0.70 * area / 0.010 * 10 ** (5.33905 + 0.020477 * 65), rel=1e-9)
    assert float(p.kt_block) == pytest.approx(float(p.k_block) / 3)  # seed 002 Eq. 4
    for scale in (0.9, 1.1):
        load = scale * REFERENCE_LOADS[name]
        *_, n_in = _static_shares(p, load)
        assert abs(n_in * float(p.k_block) / float(tyre(name, load).k_contact) - 1) < 0.08, (scale, n_in)


def test_van_split_against_its_flexible_ring():
    """The van's k_z : k_vr split (`tyres._van`) was derived from the belt's translation mode; two
    independent facts of the flexible ring built for the van (calibrated to nothing but the
    190 N/mm total and the pressure-area contact length):

    - its clamped-rim n = 1 eigenfrequency (the discrete ring's stiffness matrix) = the rigid
      ring's unloaded belt vertical mode (its 2-DOF solved here by numpy), 65.3 Hz;
    - its static deflection shares at 0.9 and 1.1 x the load against the rigid ring's
      load / k_i over their sum: the belt's centroid (the flexible ring's counterpart of the rigid
      ring) rises by 22 % of the deflection against k_z's 16 % (measured +5.7 / +5.8 % points:
      the centroid also takes the n = 1 part of the flattening), the rest is the flattening
      (flexring 75 %, rigid ring 81 %) and the tread (force-weighted mean compression 0.81 mm
      against 0.76 mm: +6 %). Asserted: the sidewall shares within 8 % points, the residual above
      70 % in both, the tread within 12 %. Frey's ratio (the old split) gave the sidewall 86 %.
    """
    name = "van_225_70r15c"
    p = flexring_tyre(name)
    n1 = {m["n"]: m["discrete_hz"] for m in ring_modes(p, n_max=1)}[1]
    for scale in (0.9, 1.1):
        load = scale * REFERENCE_LOADS[name]
        tp = tyre(name, load)
        k = np.array([[tp.k_z + tp.k_vr, -tp.k_vr], [-tp.k_vr, tp.k_vr]])
        m = np.array([tp.m_ring, tp.m_tread])
        f_rigid = math.sqrt(np.linalg.eigvalsh(k / np.sqrt(np.outer(m, m)))[0]) / (2 * math.pi)
        if scale == 0.9:
            tp_ref = tyre(name, REFERENCE_LOADS[name])
            k = np.array([[tp_ref.k_z + tp_ref.k_vr, -tp_ref.k_vr], [-tp_ref.k_vr, tp_ref.k_vr]])
            m = np.array([tp_ref.m_ring, tp_ref.m_tread])
            f_ref = math.sqrt(np.linalg.eigvalsh(k / np.sqrt(np.outer(m, m)))[0]) / (2 * math.pi)
            assert n1 == pytest.approx(f_ref, rel=2e-3), (n1, f_ref)
            assert 60.0 < n1 < 100.0
        assert abs(f_rigid / n1 - 1) < 0.01  # the tread mass moves with the load (measured < 0.1 %)
        d, centroid, _, tread_mean, _ = _static_shares(p, load)
        rigid = np.array([load / tp.k_z, load / tp.k_vr, load / tp.k_contact])
        rigid_share = rigid / rigid.sum()
        assert abs(centroid / d - rigid_share[0]) < 0.08, (scale, centroid / d, rigid_share)
        assert (d - centroid - tread_mean) / d > 0.70 and rigid_share[1] > 0.70
        assert abs(tread_mean / rigid[2] - 1) < 0.12, (tread_mean, rigid[2])
