"""The flexible ring on a slip-controlled rig (rim spin prescribed): independent facts.

- holding the rim at the ring's own free-rolling spin reproduces free rolling: the same
  (small, rolling-resistance) Fx;
- Fx changes sign with the slip ratio about that point and is antisymmetric at small slip;
- without sliding (friction x 100) the slope, the slip stiffness, is brush theory on a belt
  that stretches in the patch, C_Fk = 2 EA tanh^2(lambda a), lambda = sqrt(c_px / EA)
  (docs/results/flexring_slip.md: within 0.5 % at 100 segments; 50 segments, as here, sit
  4.6 % below 100's, hence the 8 % tolerance); with friction, sliding at the trailing edge
  takes 2-3 % at 0.5 % slip; the result is far from both the rigid-carcass brush 2 c_px a^2
  and the rigid ring's c_fk.

50 segments (dt 1e-4 s) and short runs: about 20 s of CPU.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtyre  # noqa: F401  (float64)
from jaxtyre.models.flexring.integrator import RigSpec, make_flex_simulator, rolling_start
from jaxtyre.models.flexring.equations import RIM_THETA, ContactRoad
from jaxtyre.models.flexring.static import static_solve
from jaxtyre.models.flexring.tyres import flexring_tyre
from jaxtyre.models.rigid_ring.tyres import tyre

KAPPA = 0.005
FREE_S, SLIP_S = 0.25, 0.8  # s: 1.4 and 4.4 m at 20 km/h (the 63 % distance is 0.5-0.6 m)
FS = 2000.0


@pytest.fixture(scope="module")
def rig():
    p = flexring_tyre("frey_ps2", 50)
    load, V = 5778.0, 20.0 / 3.6
    road = ContactRoad(-1.0, 0.01, jnp.zeros(601))  # flat, x = -1 .. 5 m
    q0, _ = static_solve(p, road, load, spin=V / p.r_belt)
    # 50 segments: velocity Verlet's step limit is 1.45e-4 s (the belt's extension mode; flexring_slip.md), the
    # default imex scheme's longer, so 1e-4 s without the eigen-analysis that finds it; a blown-up run fails the finite check
    dt = 1e-4
    spec = RigSpec(False, V, p.m_rim, 1.0, 0.0, 0.0)
    free = make_flex_simulator(p, spec, FREE_S, FS, dt, return_states=True)
    outs, qs = jax.jit(free)(p, road, q0, rolling_start(p, q0, V, V / p.r_belt))
    t = np.arange(len(outs.Fx)) / FS
    late = t >= 0.5 * FREE_S
    omega0 = float(np.polyfit(t[late], np.asarray(qs)[late, RIM_THETA], 1)[0])
    fx_free = float(np.mean(np.asarray(outs.Fx)[late]))
    held = make_flex_simulator(p, spec._replace(spin_prescribed=True), SLIP_S, FS, dt)
    spins = jnp.asarray([(1.0 + k) * omega0 for k in (-KAPPA, 0.0, KAPPA)])
    qd0s = jax.vmap(lambda w: rolling_start(p, q0, V, w))(spins)
    run = jax.jit(lambda p_, qd: jax.vmap(lambda q: held(p_, road, q0, q)[0].Fx)(qd))  # one compile for both
    out = {}
    for name, p_ in (("fx", p), ("fx_no_sliding", p.replace(mu0=100.0 * p.mu0))):
        fx = np.asarray(run(p_, qd0s))
        assert np.all(np.isfinite(fx))
        out[name] = dict(zip((-KAPPA, 0.0, KAPPA), np.mean(fx[:, int(0.7 * fx.shape[1]):], axis=1)))
    assert np.all(np.isfinite(np.asarray(outs.Fx)))
    return {"p": p, "omega0": omega0, "V": V,
            "fx_free": fx_free, "load": load, **out}


def test_held_at_the_free_rolling_spin_it_rolls_freely(rig):
    f0 = rig["fx"][0.0]
    assert abs(rig["fx_free"]) < 0.02 * rig["load"]  # rolling resistance, not a drive or brake force
    assert abs(f0 - rig["fx_free"]) < 10.0, (f0, rig["fx_free"])  # 10 N = 0.08 % slip
    # its own effective rolling radius lies between the belt's and the free tread's radius
    r_e = rig["V"] / rig["omega0"]
    assert rig["p"].r_belt < r_e < rig["p"].r_free


def test_fx_changes_sign_with_slip_and_is_antisymmetric(rig):
    f0 = rig["fx"][0.0]
    up, down = rig["fx"][KAPPA] - f0, rig["fx"][-KAPPA] - f0
    assert up > 0.0 > down  # driving pushes the axle forward, braking back
    assert abs(up + down) < 0.03 * (up - down), (up, down)


def _secant(fx):
    return (fx[KAPPA] - fx[-KAPPA]) / (2 * KAPPA)


def test_slip_stiffness_is_brush_theory_with_the_belts_stretch(rig):
    p = rig["p"]
    # the half contact length the flexring is calibrated to (load = pressure x area; 158 mm at 100 and
    # 150 segments, shorter at this test's 50, whose coarse patch is why the tolerance is 8 %)
    a = float(tyre("frey_ps2", rig["load"]).a_half)
    c_px = float(p.kt_block) / (2 * math.pi * p.r_belt / (p.n_seg * p.n_blocks))  # N/m^2
    ea = float(p.ea)
    belt = 2 * ea * math.tanh(math.sqrt(c_px / ea) * a) ** 2
    rigid_carcass = 2 * c_px * a * a
    elastic, real = _secant(rig["fx_no_sliding"]), _secant(rig["fx"])
    print(f"C_Fk {real:.5g} N, no sliding {elastic:.5g} N, brush + belt {belt:.5g} N, brush {rigid_carcass:.5g} N")
    # without sliding the slip stiffness is the elastic brush on the stretching belt
    assert abs(elastic / belt - 1.0) < 0.08, (elastic, belt)
    # sliding at the trailing edge (where the pressure falls to zero) takes a few per cent at 0.5 % slip
    assert 0.0 < 1.0 - real / elastic < 0.06, (real, elastic)
    # both far from the rigid carcass (+30 %) and from the rigid ring's c_fk = 21.7 Fz (-35 %)
    assert real < 0.85 * rigid_carcass
    assert real > 1.2 * 21.7 * rig["load"]
