"""The flexible ring batch (`jaxtyre.models.flexring.batch`): many runs of one build at once.

- every member of a batch over loads, speeds and belt phases is the single run of its own
  build (same start, step and trace; batched arithmetic may differ in the last bits only);
- a batch over loads carries each member's own static load on the flat lead-in (the fixed
  axle is set where the member's load is carried);
- shared leaves enter once, differing ones are stacked.

Small and fast: 50 segments (the fewest a tyre takes), 0.05 s; no timing assertions.
"""

from __future__ import annotations

import numpy as np
import pytest

import jaxtyre as jt
from jaxtyre.models.flexring.batch import build_batch, stack_members

SEG = 50
DUR = 0.05


@pytest.fixture(scope="module")
def built():
    # the cleat at the end of the run: the first 30 ms roll on the flat lead-in at 30 km/h
    return jt.build(jt.Scenario(model="flexring", segments=SEG, duration=DUR, t_obstacle=DUR, speed_kmh=30.0))


@pytest.fixture(scope="module")
def batch(built):
    fb = build_batch(built, loads=[5778.0, 4000.0, 5000.0], thetas=[0.0, 0.0, 0.3 * built.params.dphi])
    return fb, fb()


def _single(b, load, theta):
    """The single run of `b`'s compiled solve from the start a build at `load` with the belt turned by
    `theta` has (the rig carrying `load`, `static_solve(..., theta=)`)."""
    import equinox as eqx

    from jaxtyre.models.flexring.integrator import rolling_start
    from jaxtyre.models.flexring.model import FlexStart
    from jaxtyre.models.flexring.static import static_solve

    p, V = b.params, b.scenario.speed
    rig = eqx.tree_at(lambda r: r.load, b.rig, load)
    q0, _ = static_solve(p, b.road, load, x_r=float(rig.x_start), spin=V / p.r_belt, z_road=float(rig.z_road0),
                         theta=theta)
    return b.solver.solve(p, rig, b.road, FlexStart(q0, rolling_start(p, q0, V, V / p.r_belt)))[0]


def _same(one, m, what):
    assert bool(one.ok) and bool(m.ok), what
    np.testing.assert_array_equal(np.asarray(one.t), m.t)
    np.testing.assert_array_equal(np.asarray(one.x), m.x)
    for name in ("Fx", "Fz", "Fz_road"):
        a, c = np.asarray(getattr(one, name)), getattr(m, name)
        scale = float(np.max(np.abs(a)))
        assert float(np.max(np.abs(a - c))) <= 1e-12 * scale, (what, name, float(np.max(np.abs(a - c))), scale)


def test_members_equal_their_single_runs(built, batch):
    fb, tr = batch
    assert len(fb) == 3 and fb.dt == built.dt and fb.devices >= 1
    _same(built(), fb.member(tr, 0), "member 0 = the build's own run")
    _same(_single(built, 4000.0, 0.0), fb.member(tr, 1), "member 1")
    _same(_single(built, 5000.0, 0.3 * built.params.dphi), fb.member(tr, 2), "member 2 (belt turned)")
    # member 1 is also the run of its own build at 4000 N (same start, step and solve)
    b = jt.build(jt.Scenario(model="flexring", segments=SEG, duration=DUR, t_obstacle=DUR, speed_kmh=30.0, load=4000.0))
    assert b.dt == fb.dt
    _same(b(), fb.member(tr, 1), "member 1 = the 4000 N build's run")


def test_a_batch_at_its_own_step_is_the_build_at_that_step(built):
    """A batch at half the build's step (its own simulator, compiled on its first call, not the one
    compiled meanwhile) gives the run of a build with that `dt`."""
    fb = build_batch(built, loads=[5778.0], dt=built.dt / 2)
    assert fb.dt == built.dt / 2 and fb.steps == 2 * round(DUR / built.dt)
    b = jt.build(jt.Scenario(model="flexring", segments=SEG, duration=DUR, t_obstacle=DUR, speed_kmh=30.0,
                             dt=built.dt / 2))
    _same(b(), fb.member(fb(), 0), "the batch at dt/2")


def test_settled_start_is_the_traced_start(built):
    """The batch's build-time start (`settled_start`) equals the traced one (`steady_start`) from a
    static solve at another load and belt phase."""
    import equinox as eqx
    import jax

    from jaxtyre.models.flexring.model import settled_start, steady_start
    from jaxtyre.models.flexring.static import static_solve

    p, V = built.params, built.scenario.speed
    rig = eqx.tree_at(lambda r: r.load, built.rig, 5000.0)
    q, _ = static_solve(p, built.road, 5000.0, x_r=float(rig.x_start), spin=V / p.r_belt, theta=0.4 * p.dphi)
    q0, qd0, ok, _ = settled_start(p, built.road, rig, q)
    t0, td0, tok = jax.jit(steady_start)(p, built.road, rig, q)
    assert ok and bool(tok)
    np.testing.assert_allclose(np.asarray(q0), np.asarray(t0), rtol=0, atol=1e-13)
    np.testing.assert_allclose(np.asarray(qd0), np.asarray(td0), rtol=0, atol=1e-12)


def test_a_batch_over_speeds_is_its_members(built):
    fb = build_batch(built, speeds_kmh=[30.0, 40.0])
    tr = fb()
    assert fb.members[1]["speed_kmh"] == 40.0
    x = np.asarray(tr.x)
    # the wheel travels at each member's speed
    np.testing.assert_allclose(x[:, -1] / DUR, np.array([30.0, 40.0]) / 3.6, rtol=1e-9)
    _same(built(), fb.member(tr, 0), "speed member 0")


def test_each_member_carries_its_own_load_on_the_flat(batch):
    fb, tr = batch
    t = np.asarray(tr.t)[0]
    flat = t < 0.02  # the cleat meets the contact after 0.03 s
    for i, m in enumerate(fb.members):
        fz = np.asarray(tr.Fz)[i]
        # at the start the static solve's load condition itself; rolling on, the mean within 1 %
        # (the rolling fixed axle carries a little more than the static load, and the start
        # rings: +-1.1 % at 4000 N with 50 segments, docs/results/flexring.md)
        assert abs(fz[0] / m["load_N"] - 1.0) < 1e-4, (i, fz[0], m["load_N"])  # measured <= 1.2e-5
        assert abs(np.mean(fz[flat]) / m["load_N"] - 1.0) < 0.01, (i, np.mean(fz[flat]))
        assert np.all(np.abs(fz[flat] / m["load_N"] - 1.0) < 0.03), (i, fz[flat].min(), fz[flat].max())
    # a heavier load deflects the tyre more
    d = [m["deflection_m"] for m in fb.members]
    assert d[1] < d[2] < d[0]


def test_shared_leaves_enter_once(built):
    p = built.params
    stacked, axes = stack_members([p, p.replace(k_r=2.0 * p.k_r)])
    assert axes.k_r == 0 and np.asarray(stacked.k_r).shape == (2,)
    assert axes.k_t is None and stacked.k_t is p.k_t


def test_bad_members_are_refused(built):
    with pytest.raises(ValueError, match="speeds_kmh"):
        build_batch(built, speeds_kmh=[30.0, 1e4])
    with pytest.raises(ValueError, match="2 values for a batch of 3"):
        build_batch(built, loads=[5000.0, 6000.0, 7000.0], speeds_kmh=[30.0, 31.0])


_SPLIT = r"""
import json
import jax
jax.config.update("jax_num_cpu_devices", 2)
import numpy as np
import jaxtyre as jt
from jaxtyre.models.flexring.batch import build_batch
b = jt.build(jt.Scenario(model="flexring", segments=50, duration=0.02, t_obstacle=0.02, speed_kmh=30.0))
loads = [5778.0, 4000.0, 5778.0, 4000.0]  # members 0, 1 on the first device, their twins 2, 3 on the second
fb = build_batch(b, loads=loads)
tr = fb()
Fz = np.asarray(tr.Fz)
print(json.dumps({"devices": fb.devices, "ok": bool(np.all(np.asarray(tr.ok))),
                  "shards": len(tr.Fx.sharding.device_set),
                  "twins": all(bool(np.array_equal(np.asarray(getattr(tr, k))[:2], np.asarray(getattr(tr, k))[2:]))
                               for k in ("Fx", "Fz", "Fz_road")),
                  "start_load": [float(Fz[i, 0] / loads[i]) for i in range(4)]}))
"""


def test_batch_split_over_two_devices():
    """With 2 XLA CPU devices the simulations are split over both (the starts solved at build time): twin
    members on the two devices give bitwise the same traces, and each starts carrying its own load
    (the one-device batch is checked against single runs above)."""
    import json
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    env["JAX_PLATFORMS"] = "cpu"  # 2 CPU devices, whatever else the machine has
    try:
        out = subprocess.run([sys.executable, "-c", _SPLIT], capture_output=True, text=True, timeout=600, env=env)
    except subprocess.TimeoutExpired:
        pytest.fail("the batch split over 2 CPU devices did not finish in 600 s (a hang of the split?)")
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["devices"] == 2 and r["shards"] == 2 and r["ok"] and r["twins"], r
    assert all(abs(x - 1.0) < 1e-4 for x in r["start_load"]), r  # the static solve's load condition
