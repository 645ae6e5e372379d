"""Rolling renewal, drive torque and prescribed slip of the rigid ring, against closed forms.

Independent facts (none read back from the code's own functions):
- a steady torque T on the rim: the road's force is T / r_l with r_l the ring's loaded radius,
  r_free minus the residual spring's static compression (load + m_ring g) / k_vr;
- the brush with renewal: steady F_x = C_Fk kappa;
- a slip-ratio step: F_x follows 1 - exp(-x / sigma) in the distance x travelled, with MF-Swift's
  sigma = C_Fk / C_x, C_x the springs from the rim (spin held) to the road in series,
  1/C_x = 1/k_x + r_eff r_l / k_theta + 1/k_cr + 3/k_contact.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtyre  # noqa: F401  (float64)
from jaxtyre.models.rigid_ring.equations import G, RRT8, RRT10
from jaxtyre.rigs import Drive
from jaxtyre.models.rigid_ring.rigs import FixedAxle
from jaxtyre.models.rigid_ring.simulate import make_simulator
from jaxtyre.models.rigid_ring.tyres import tyre

from helpers import cli

LOAD = 5778.0


class Flat(eqx.Module):
    def __call__(self, x):
        z = jnp.zeros_like(x)
        return z, z, z


@pytest.fixture(scope="module")
def frey():
    return tyre("frey_ps2", LOAD)


def loaded_radius_by_hand(p) -> float:
    return float(p.r_free) - (LOAD + float(p.m_ring) * G) / float(p.k_vr)


def sigma_by_hand(p, rigid_rotation: bool) -> float:
    f = lambda n: float(getattr(p, n))  # noqa: E731
    twist = 0.0 if rigid_rotation else f("r_eff") * loaded_radius_by_hand(p) / f("k_theta")
    return f("c_fk") * (1.0 / f("k_x") + twist + 1.0 / f("k_cr") + 3.0 / f("k_contact"))


@pytest.mark.parametrize("torque", [250.0, -400.0])
def test_steady_torque_gives_fx_of_the_loaded_radius_and_the_slip_of_the_slip_stiffness(frey, torque):
    rig = FixedAxle(20 / 3.6, LOAD, 0.0, drive=Drive("torque", torque, 0.02))
    tr = jax.jit(make_simulator(rig, RRT10, 1.5, 400.0))(frey, None, Flat())
    assert bool(tr.ok)
    fx, kappa = float(tr.Fx[-1]), float(tr.slip_ratio[-1])
    assert abs(float(tr.Fx[-1]) - float(tr.Fx[-40])) < 1e-3 * abs(fx)  # settled over the last 0.1 s
    want = torque / loaded_radius_by_hand(frey)
    assert abs(fx / want - 1.0) < 0.01, (fx, want)
    assert abs(kappa / (fx / float(frey.c_fk)) - 1.0) < 0.05, (kappa, fx / float(frey.c_fk))
    assert np.sign(kappa) == np.sign(torque)  # driving spins the wheel faster than it rolls


@pytest.mark.parametrize("cfg, speed_kmh", [(RRT10, 20.0), (RRT10, 60.0), (RRT8, 20.0), (RRT8, 60.0)],
                         ids=["rrt10-20", "rrt10-60", "rrt8-20", "rrt8-60"])
def test_slip_ratio_step_relaxes_over_sigma_travelled(frey, cfg, speed_kmh):
    """The same distance at 20 and 60 km/h (not the same time), within 10 % of sigma.

    Measured (frey_ps2, Eq. 3 contact: sigma = 0.409 m for RRT10, 0.179 m for RRT8): RRT10
    0.993 sigma at 20 km/h and 1.046 at 60 km/h (its wind-up mode is about as fast as V / sigma
    there); RRT8 0.991 at 20 km/h and 0.914 at 60 km/h (the ring's fore-aft mode overshoots the
    first-order lag a little).
    """
    v, kappa, t_step = speed_kmh / 3.6, 0.01, 0.01
    rig = FixedAxle(v, LOAD, 0.0, drive=Drive("slip", kappa, t_step))
    tr = jax.jit(make_simulator(rig, cfg, 0.6, 20000.0))(frey, None, Flat())
    assert bool(tr.ok)
    t, fx = np.asarray(tr.t), np.asarray(tr.Fx)
    steady = float(frey.c_fk) * kappa
    assert abs(fx[-1] / steady - 1.0) < 0.05, (fx[-1], steady)
    assert np.allclose(np.asarray(tr.slip_ratio)[t > t_step + 1e-9], kappa, rtol=1e-9)
    i = int(np.argmax(fx >= (1.0 - np.exp(-1.0)) * fx[-1]))
    x63 = (t[i] - t_step) * v
    sigma = sigma_by_hand(frey, rigid_rotation=cfg is RRT8)
    assert abs(x63 / sigma - 1.0) < 0.10, (x63, sigma)


def test_renewal_gives_the_slip_damping_of_a_free_rolling_wheel(frey):
    """A free-rolling rim spin disturbance decays: renewal turns the bristle into C_Fk / V at low
    frequency. Without renewal (c_fk -> infinity) the bristle is a spring and the wheel's spin
    relative to the road oscillates undamped by slip (only by the sidewall dampers)."""
    v = 30 / 3.6
    rig = FixedAxle(v, LOAD, 0.0, drive=Drive("torque", 200.0, 0.0))
    run = jax.jit(make_simulator(rig, RRT10, 0.4, 2000.0))
    renewed = np.asarray(run(frey, None, Flat()).Fx)
    stiff = np.asarray(run(frey.replace(c_fk=1e12 * frey.c_fk), None, Flat()).Fx)
    tail = slice(-200, None)
    # with renewal the torque is carried by slip and the force settles to T / r_l ...
    assert np.ptp(renewed[tail]) < 1e-2 * abs(renewed[-1])
    # ... with a spring-only bristle the wheel winds the bristle up and keeps swinging
    assert np.ptp(stiff[tail]) > 10 * np.ptp(renewed[tail])


def test_cli_slip_ratio_column_and_bad_drive_input(tmp_path):
    out = tmp_path / "slip"
    rc, _, err = cli("simulate", "--road", "flat", "--slip-ratio", "-0.02", "--slip-time", "0.05",
                     "--speed", "20", "--duration", "0.2", "--sample-rate", "500", "--out", out)
    assert rc == 0, err
    import csv

    rows = list(csv.DictReader(open(out / "trace.csv")))
    assert float(rows[0]["slip_ratio"]) == pytest.approx(0.0, abs=1e-12)
    assert float(rows[-1]["slip_ratio"]) == pytest.approx(-0.02, rel=1e-9)
    assert float(rows[-1]["Fx_N"]) < 0  # braking pushes the axle back
    for args, names in ((("--slip-ratio", "1.5"), ["slip_ratio", "1.5"]),
                        (("--torque", "100", "--slip-ratio", "0.01"), ["torque", "slip_ratio"]),
                        (("--torque", "100", "--torque-time", "9"), ["torque_time", "9"]),
                        (("--model", "flexring", "--torque", "100"), ["flexring", "torque"])):
        bad = tmp_path / "bad"
        rc, _, err = cli("simulate", *args, "--out", bad)
        assert rc == 2, (args, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
        for n in names:
            assert n in err, (args, err)
        assert not bad.exists()
