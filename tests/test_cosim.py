"""jaxtyre.models.rigid_ring.cosim: the step interface driven by a quarter car written outside jaxtyre.

The quarter car below is plain NumPy: body and rim masses, suspension spring and damper, the
wheel's spin, its own integrator (semi-implicit Euler at the coupling step, the tyre's forces
held over the step). It calls the tyre once per step with its wheel centre and must reproduce
the built-in quarter car (`rigs.QuarterCar` inside one diffrax solve) to within the coupling
error, which is first order in the step. Measured (frey_ps2, 20 km/h over the 9.5 x 19 mm
cleat, 0.4 s; range of Fz 2.4 kN, of the axle's acceleration 55 m/s^2): see
`EXPECTED` below (the largest differences over the run, N and m/s^2).
"""

import numpy as np
import pytest

import jax
import jaxtyre as jt
from jaxtyre.models.rigid_ring import cosim
from jaxtyre.constants import G
from jaxtyre.models.rigid_ring.equations import static_deflection

SPEED_KMH, LOAD, DURATION, T_OBSTACLE = 20.0, 5778.0, 0.4, 0.2
SAMPLE = 5e-4  # s, the built-in trace's output interval (2000 Hz)
COUPLING_STEPS = (1e-4, 5e-4)  # s


@pytest.fixture(scope="module")
def builtin():
    b = jt.build(jt.Scenario(model="rrt10", tyre="frey_ps2", rig="quarter-car", road="cleat",
                             speed_kmh=SPEED_KMH, load=LOAD, duration=DURATION, t_obstacle=T_OBSTACLE))
    return b, b()


def outside_quarter_car(b, h: float):
    """The quarter car in NumPy, coupled to the tyre through `cosim.HostTyre` at step `h` (s).

    Returns Fz (N) and the axle's kinematic acceleration (m/s^2) at the built-in's sample times.
    """
    p, qc, road, v, x0 = b.params, b.extra, b.road, b.speed, b.x_start
    m_r = float(qc.m_unsprung - p.m_ring - p.m_tread)  # the rim: the tyre model holds ring and tread
    m_s, k_s, c_s, i_r = float(qc.m_body), float(qc.k_susp), float(qc.c_susp), float(p.i_rim)
    tyre = cosim.HostTyre(cosim.init(p, (m_s + m_r) * G, v, x=x0, prescribed_spin=True), h, road)
    out = tyre.outputs()
    zr0 = zs0 = float(tyre.state.kinematics.z)
    zr, vr, zs, vs, w = zr0, 0.0, zs0, 0.0, v / float(p.r_eff)

    def suspension(zr, vr, zs, vs):  # compression +: pushes the body up, the rim down
        return m_s * G + k_s * ((zr - zr0) - (zs - zs0)) + c_s * (vr - vs)

    n = int(round(DURATION / h))
    fz, az = np.empty(n + 1), np.empty(n + 1)
    fz[0], az[0] = out.Fz, (out.Fz - suspension(zr, vr, zs, vs)) / m_r - G
    for i in range(n):
        fs = suspension(zr, vr, zs, vs)
        a_r, a_s, w_dot = (out.Fz - fs) / m_r - G, fs / m_s - G, out.My / i_r
        vr, vs, w = vr + h * a_r, vs + h * a_s, w + h * w_dot  # semi-implicit Euler
        zr, zs = zr + h * vr, zs + h * vs
        out = tyre.step(x0 + v * h * (i + 1), zr, v, vr, spin=w, spin_rate=w_dot)
        fz[i + 1] = out.Fz
        az[i + 1] = (out.Fz - suspension(zr, vr, zs, vs)) / m_r - G
    every = int(round(SAMPLE / h))
    return fz[::every], az[::every], tyre


#: the largest differences (N, m/s^2) measured at each coupling step, and the test's bounds
EXPECTED = {1e-4: (2.1, 0.07), 5e-4: (10.5, 0.35)}


def test_outside_quarter_car_reproduces_builtin(builtin):
    b, ref = builtin
    errors, compiled = {}, set()
    for h in COUPLING_STEPS:
        fz, az, tyre = outside_quarter_car(b, h)
        compiled.add(tyre._f)
        assert fz.shape == ref.Fz.shape
        errors[h] = (float(np.max(np.abs(fz - np.asarray(ref.Fz)))),
                     float(np.max(np.abs(az - np.asarray(ref.az_axle)))))
        print(f"coupling step {h:g} s: max |dFz| = {errors[h][0]:.3f} N, max |d az_axle| = {errors[h][1]:.4f} m/s^2 "
              f"(ranges {np.ptp(ref.Fz):.0f} N, {np.ptp(ref.az_axle):.1f} m/s^2)")
    fine, coarse = errors[COUPLING_STEPS[0]], errors[COUPLING_STEPS[1]]
    # within what the coupling allows: 0.1 % (Fz) and 0.5 % (axle acceleration) of the range at 1e-4 s ...
    assert fine[0] < 1e-3 * np.ptp(ref.Fz) and fine[1] < 5e-3 * np.ptp(ref.az_axle)
    # ... and first order in the step: five times the step, about five times the difference
    assert 3.0 < coarse[0] / fine[0] < 7.0 and 3.0 < coarse[1] / fine[1] < 7.0
    # one compiled function served both coupling steps (dt is a runtime value)
    assert len(compiled) == 1


def test_static_outputs_and_contract_signs(builtin):
    b, _ = builtin
    p, v, road = b.params, b.speed, b.road
    st = cosim.init(p, LOAD, v)
    o = cosim.outputs(st)
    assert float(o.Fz) == pytest.approx(LOAD, rel=1e-12)
    assert abs(float(o.Fx)) < 1e-9 and abs(float(o.My)) < 1e-9 and float(o.slip_ratio) == 0.0
    # TIRSUB's normal deflection: the axle's travel from touching the road to carrying the load
    assert float(o.deflection) == pytest.approx(float(static_deflection(p, LOAD)), rel=1e-12)
    np.testing.assert_allclose(np.asarray(o.fsae()), [float(o.Fx), 0.0, -LOAD], atol=1e-9)
    # a driven wheel on the flat lead-in, far before the cleat (spin prescribed at slip ratio 1 %):
    # Fx forward, the moment on the rim against the drive, TIRSUB's sliding velocity -kappa V;
    # steady Fx = c_fk kappa (the rolling renewal)
    kappa, dt, x0 = 0.01, 1e-3, -4.5
    tyre = cosim.HostTyre(cosim.init(p, LOAD, v, x=x0, prescribed_spin=True), dt, road)
    w = (1 + kappa) * v / float(p.r_eff)
    z = float(tyre.state.kinematics.z)
    for i in range(300):
        o = tyre.step(x0 + v * dt * (i + 1), z, v, 0.0, spin=w)
    assert float(o.slip_ratio) == pytest.approx(kappa, rel=1e-9)
    assert float(o.sliding_velocity) == pytest.approx(-kappa * v, rel=1e-9)
    assert float(o.Fx) == pytest.approx(float(p.c_fk) * kappa, rel=0.02)
    assert float(o.My) < 0 and float(o.tsae()[1]) == pytest.approx(-float(o.My))
    assert float(o.Fz) == pytest.approx(LOAD, rel=1e-3) and float(o.t) == pytest.approx(0.3)


def test_vmap_over_wheels_equals_single_calls(builtin):
    b, _ = builtin
    p, v, road = b.params, b.speed, b.road
    loads = np.array([4000.0, 5778.0, 7000.0])
    x0 = np.array([-0.45, -0.3, -0.2])  # m, near the cleat: the cams are on it
    dt, n = 5e-4, 40
    states = jax.vmap(lambda load, x: cosim.init(p, load, v, x=x, prescribed_spin=True))(loads, x0)
    stepper = cosim.make_stepper(dt, wheels=True)
    dz = 1e-3 * np.sin(np.arange(1, n + 1)[:, None] * np.array([0.3, 0.5, 0.7]))  # m, each wheel its own
    z0 = np.asarray(states.kinematics.z)
    spin = v / float(p.r_eff) * np.array([1.0, 1.02, 0.97])
    many = []
    for i in range(n):
        k = cosim.Kinematics(x0 + v * dt * (i + 1), z0 + dz[i], np.full(3, v),
                             (dz[i] - (dz[i - 1] if i else 0.0)) / dt, spin=spin)
        o, states = stepper(states, k, road)
        many.append(np.stack([np.asarray(o.Fx), np.asarray(o.Fz), np.asarray(o.My)]))
    for j in range(3):
        one = cosim.HostTyre(cosim.init(p, loads[j], v, x=x0[j], prescribed_spin=True), dt, road)
        for i in range(n):
            vz = (dz[i, j] - (dz[i - 1, j] if i else 0.0)) / dt
            o = one.step(x0[j] + v * dt * (i + 1), z0[j] + dz[i, j], v, vz, spin=spin[j])
            np.testing.assert_allclose([o.Fx, o.Fz, o.My], many[i][:, j], rtol=1e-9, atol=1e-6)
    assert np.ptp(np.stack(many)[:, 1, :]) > 100.0  # the wheels did meet the cleat
