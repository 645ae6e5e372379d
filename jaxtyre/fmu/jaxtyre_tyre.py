r"""The FMU's slave: jaxtyre's rigid ring behind FMI 2.0 co-simulation (pythonfmu).

`make fmu` (or `python -m jaxtyre.fmu --out DIR`) packs this file into `JaxtyreTyre.fmu`.
Each `doStep` is one call of `jaxtyre.models.rigid_ring.cosim` (`HostTyre.step`): the tyre's state advances
over the communication step in Tsit5 substeps of at most `max_substep`.

| variable | causality | unit | meaning |
|---|---|---|---|
| `tyre` | parameter | - | built-in tyre name or a TOML tyre file (as `--tyre`) |
| `model` | parameter | - | `rrt10`, `rrt8` or `rrt7` |
| `params_file` | parameter | - | TOML overrides (as `--params`; empty: none) |
| `road` | parameter | - | built-in road or CSV profile (as `--road`; built-in options at their defaults) |
| `duration`, `t_obstacle` | parameter | s | place the road as `jaxtyre simulate` does: the wheel centre starts at x = -V t_obstacle (`t_obstacle` < 0: duration / 2) |
| `load` | parameter | N | the wheel load of the static start (`Fz` at t = 0) |
| `free_spin` | parameter | - | true: the rim spins freely inside the tyre (`spin` ignored); false: its spin is the `spin` input |
| `max_substep` | parameter | s | the longest internal step (default 1e-4; checked against the tyre's stability limit) |
| `z` | input | m | wheel-centre height above its static position under `load` (+ up) |
| `vx` | input | m/s | forward speed of the wheel centre; its value at initialisation sets the start |
| `spin` | input | rad/s | the rim's spin (`free_spin` false), about +y: > 0 rolling forward |
| `Fx`, `Fz`, `My` | output | N, N, N m | ISO 8855 at the wheel centre, on the rim (`jaxtyre.models.rigid_ring.cosim.Outputs`) |
| `slip_ratio`, `omega`, `Fz_road`, `deflection`, `z_static` | output | -, rad/s, N, m, m | slip ratio, the rim's spin, the road's normal force on the tread, TIRSUB's normal deflection, the static wheel-centre height above the road datum |

**Input timing** (FMI 2.0: inputs set before `doStep(t, h)` hold at `t`): over the step the
wheel centre's height and the spin are extrapolated linearly from the last two communication
points (their rates by backward difference; zero at the first step), the speed is held, and the
forward position is integrated from it. A host that holds its inputs constant (a fixed axle)
sees no coupling error at all.
"""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real, String

_PARAM = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)


class JaxtyreTyre(Fmi2Slave):
    author = "jaxtyre"
    description = "jaxtyre rigid ring tyre (RRT10/8/7), in-plane, forces at the wheel centre (ISO 8855)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.tyre = "frey_ps2"
        self.model = "rrt10"
        self.params_file = ""
        self.road = "cleat"
        self.duration = 0.5
        self.t_obstacle = -1.0
        self.load = 5778.0
        self.free_spin = True
        self.max_substep = 1.0e-4
        self.z = 0.0
        self.vx = 10.0 / 3.6
        self.spin = 0.0
        self.Fx = 0.0
        self.Fz = 0.0
        self.My = 0.0
        self.slip_ratio = 0.0
        self.omega = 0.0
        self.Fz_road = 0.0
        self.deflection = 0.0
        self.z_static = 0.0
        self._tyre = None
        for name, what in (("tyre", "built-in tyre name or TOML tyre file"),
                           ("model", "rrt10, rrt8 or rrt7"),
                           ("params_file", "TOML parameter overrides (empty: none)"),
                           ("road", "built-in road name or CSV road profile")):
            self.register_variable(String(name, description=what, **_PARAM))
        for name, what in (("duration", "s, the road is placed as jaxtyre simulate --duration places it"),
                           ("t_obstacle", "s, the wheel centre reaches the obstacle at this time (< 0: duration / 2)"),
                           ("load", "N, wheel load of the static start"),
                           ("max_substep", "s, longest internal integration step")):
            self.register_variable(Real(name, description=what, **_PARAM))
        self.register_variable(Boolean("free_spin", description="the rim spins freely (the spin input is ignored)",
                                       **_PARAM))
        for name, what in (("z", "m, wheel-centre height above its static position, + up"),
                           ("vx", "m/s, forward speed of the wheel centre"),
                           ("spin", "rad/s, the rim's spin when free_spin is false")):
            self.register_variable(Real(name, causality=Fmi2Causality.input, description=what))
        for name, what in (("Fx", "N, longitudinal force on the rim, + forward (ISO 8855)"),
                           ("Fz", "N, vertical force on the rim, + up: the wheel load"),
                           ("My", "N m, moment on the rim about +y"),
                           ("slip_ratio", "-, (r_eff omega - vx) / vx"),
                           ("omega", "rad/s, the rim's spin"),
                           ("Fz_road", "N, normal force of the road on the tread"),
                           ("deflection", "m, normal deflection of the tyre into the road (TIRSUB)"),
                           ("z_static", "m, static wheel-centre height above the road datum")):
            self.register_variable(Real(name, causality=Fmi2Causality.output, description=what))

    def exit_initialization_mode(self):
        # absolute imports: this file runs inside the FMU, outside the jaxtyre package
        from jaxtyre.models.rigid_ring import cosim
        from jaxtyre.models.rigid_ring.load import load_tyre
        from jaxtyre.models.rigid_ring.roads import build_road
        from jaxtyre.constants import ms_to_kmh
        from jaxtyre.scenario import Scenario, check_common

        v = float(self.vx)
        scn = Scenario(model=self.model, tyre=self.tyre, rig="fixed-axle", road=self.road,
                       speed_kmh=ms_to_kmh(v), load=float(self.load), duration=float(self.duration),
                       params_file=self.params_file or None,
                       t_obstacle=None if self.t_obstacle < 0 else float(self.t_obstacle))
        check_common(scn, ("contact",))
        p, _ = load_tyre(scn.tyre, scn.load, scn.params_file)
        _, road, x0, z_road = build_road(scn, p)
        limit = cosim.stable_substep(p, scn.load, self.model)
        if not 0 < self.max_substep <= limit:
            raise ValueError(f"max_substep = {self.max_substep:g} s must be > 0 and <= {limit:.3g} s "
                             f"(the tyre's stability limit at load {scn.load:g} N)")
        state = cosim.init(p, scn.load, v, model=self.model, x=x0, z_road=z_road,
                           prescribed_spin=not self.free_spin, max_substep=float(self.max_substep))
        self._z0 = float(state.kinematics.z)
        self._x = float(x0)
        self._last = None  # (z, spin, h) at the last communication point
        self._tyre = cosim.HostTyre(state, dt=float(self.max_substep), road=road)
        self.z_static = self._z0
        self._publish(self._tyre.outputs())

    def _publish(self, out):
        self.Fx, self.Fz, self.My = float(out.Fx), float(out.Fz), float(out.My)
        self.slip_ratio, self.omega = float(out.slip_ratio), float(out.spin)
        self.Fz_road, self.deflection = float(out.Fz_road), float(out.deflection)

    def do_step(self, current_time, step_size):
        h = float(step_size)
        z = self._z0 + float(self.z)
        vx = float(self.vx)
        spin = float(self.spin) if not self.free_spin else None
        if self._last is None:
            vz, rate = 0.0, 0.0
        else:
            z_prev, spin_prev, h_prev = self._last
            vz = (z - z_prev) / h_prev
            rate = 0.0 if spin is None else (spin - spin_prev) / h_prev
        start = dict(x=self._x, z=z, vx=vx, vz=vz, spin=spin, spin_rate=rate)
        end_spin = None if spin is None else spin + rate * h
        out = self._tyre.step(self._x + vx * h, z + vz * h, vx, vz, spin=end_spin, spin_rate=rate,
                              dt=h, start=start)
        self._x += vx * h
        self._last = (z, spin, h)
        self._publish(out)
        return True
