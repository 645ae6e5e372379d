"""The co-simulation FMU (jaxtyre.fmu): built with pythonfmu, run with fmpy, against `jaxtyre simulate`.

A fixed-axle host: the FMU's height input held at 0 (the static position under `load`), the
speed constant, and the rim's spin either free (the FMU's own rim, as the rig's) or the host's
(constant, V / r_eff: the rig with `--slip-ratio 0 --slip-time 0`). Constant inputs leave no
coupling error: the traces agree with `jaxtyre.simulate.simulate` to round-off (measured 1e-10 N).
"""

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

import jaxtyre as jt  # noqa: E402
from jaxtyre import fmu  # noqa: E402
from jaxtyre.scenario import Scenario
from jaxtyre.simulate import simulate  # noqa: E402

SPEED_KMH, LOAD, DURATION, T_OBSTACLE, STEP = 20.0, 5778.0, 0.3, 0.15, 5e-4


@pytest.fixture(scope="session")
def fmu_file(tmp_path_factory):
    return fmu.build(tmp_path_factory.mktemp("fmu"))


def run_fmu(path, **start):
    values = {"tyre": "frey_ps2", "model": "rrt10", "road": "cleat", "load": LOAD, "duration": DURATION,
              "t_obstacle": T_OBSTACLE, "vx": SPEED_KMH / 3.6, "z": 0.0, **start}
    return fmpy.simulate_fmu(str(path), fmi_type="CoSimulation", start_time=0.0, stop_time=DURATION,
                             step_size=STEP, output_interval=STEP, start_values=values,
                             output=["Fx", "Fz", "My", "slip_ratio", "omega", "z_static"])


def reference(**drive):
    cols, _, _ = simulate(Scenario(model="rrt10", tyre="frey_ps2", rig="fixed-axle", road="cleat",
                                   speed_kmh=SPEED_KMH, load=LOAD, duration=DURATION, t_obstacle=T_OBSTACLE, **drive))
    return cols


def test_model_description(fmu_file):
    md = fmpy.read_model_description(str(fmu_file))
    assert md.fmiVersion == "2.0" and md.coSimulation is not None
    by = {v.name: v.causality for v in md.modelVariables}
    assert {by[n] for n in ("z", "vx", "spin")} == {"input"}
    assert {by[n] for n in ("Fx", "Fz", "My")} == {"output"}
    assert {by[n] for n in ("tyre", "model", "road", "load", "free_spin")} == {"parameter"}


@pytest.mark.parametrize("free_spin", [True, False], ids=["free-spin", "host-spin"])
def test_cleat_pass_matches_simulate(fmu_file, free_spin):
    if free_spin:
        res, cols = run_fmu(fmu_file, free_spin=True), reference()
    else:
        w = SPEED_KMH / 3.6 / float(jt.tyre("frey_ps2", LOAD).r_eff)
        res, cols = run_fmu(fmu_file, free_spin=False, spin=w), reference(slip_ratio=0.0, slip_time=0.0)
    np.testing.assert_allclose(res["time"], cols["t_s"], atol=1e-9)
    dfx = np.max(np.abs(res["Fx"] - cols["Fx_N"]))
    dfz = np.max(np.abs(res["Fz"] - cols["Fz_N"]))
    print(f"FMU ({'free' if free_spin else 'host'} spin) vs jaxtyre simulate: max |dFx| = {dfx:.2e} N, "
          f"max |dFz| = {dfz:.2e} N (Fz peak {cols['Fz_N'].max():.0f} N); of the ranges "
          f"{dfx / np.ptp(cols['Fx_N']):.2e}, {dfz / np.ptp(cols['Fz_N']):.2e}")
    assert res["Fz"][0] == pytest.approx(LOAD, rel=1e-9)
    assert cols["Fz_N"].max() - LOAD > 500.0  # the cleat was passed
    # the FMU steps jt.cosim (fixed Tsit5, 1e-4 s substeps), simulate RKC2 at 1e-4 s: they differ by
    # RKC2's error, ~1e-4 of a trace's range on the cleat (docs/results/step_methods.md); measured
    # 1.0-1.35e-4 here, asserted 5e-4
    assert dfx < 5e-4 * np.ptp(cols["Fx_N"]) and dfz < 5e-4 * np.ptp(cols["Fz_N"])
    # the slip ratio (r_eff w - V) / V, at most ~1e-4 here, is a small difference of large numbers:
    # the two integrators agree to 1 % of its range (measured 0.8 %; asserted 2 %)
    np.testing.assert_allclose(res["slip_ratio"], cols["slip_ratio"], atol=0.02 * np.ptp(cols["slip_ratio"]) + 1e-12)
    assert np.all(np.isfinite(res["My"])) and np.ptp(res["My"]) > 1.0


def test_bad_parameter_fails_initialisation(fmu_file):
    # the flexible ring has no step interface: the FMU refuses it when it initialises
    with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
        run_fmu(fmu_file, model="flexring")
