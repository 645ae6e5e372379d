r"""A test-only tyre model: one mass on a sidewall spring, touching the road at one point.

It exists to show that a model is one package (here one file) plus one registry entry: it
registers through `jaxtyre.models.register` and runs through `jt.build`, `jt.jacobian`,
`jt.fit` and `jaxtyre simulate` without any other file changing (`tests/test_layout.py`).

The rim is held at a fixed height; the tread mass $m$ hangs under it on the sidewall spring
$k$ and damper $c$, and touches the road $h(x)$ at the point below the axle through the contact
spring $k_c$ (unilateral). With $z$ the mass's rise from its static position and the static
pre-loads $s_0 = F_z^0 / k$, $d_0 = (F_z^0 + m g) / k_c$:

$$m \ddot z = k_c \max(h(x) - z + d_0, 0) - k (z + s_0) - c \dot z - m g, \qquad x = x_0 + V t.$$

The force on the axle is $F_z = k (z + s_0) + c \dot z$ (+ up), and $F_x = -F_c\,h'(x)$, the
contact force's horizontal part on the road's slope. On a road raised slowly by $\Delta h$
the axle load rises by the series stiffness: $\Delta F_z = \Delta h\,k k_c / (k + k_c)$.
"""

from __future__ import annotations

import dataclasses

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxtyre import road as roads
from jaxtyre.model import AbstractTyreModel, Built
from jaxtyre.road.grid import interp_uniform
from jaxtyre.scenario import check_common
from jaxtyre.trace import Trace, sample_times

G = 9.81
NAMES = ("m", "k", "c", "k_c")


class ToyParams(eqx.Module):
    m: float | jax.Array = 10.0  # kg, tread mass
    k: float | jax.Array = 2.0e5  # N/m, sidewall
    c: float | jax.Array = 300.0  # N s/m, sidewall
    k_c: float | jax.Array = 4.0e5  # N/m, contact

    def replace(self, **kw) -> "ToyParams":
        return dataclasses.replace(self, **kw)


class ToyRig(eqx.Module):
    speed: float | jax.Array  # m/s
    load: float | jax.Array  # N
    x_start: float | jax.Array  # m


class ToyRoad(eqx.Module):
    """The profile and its slope on a uniform grid (`w`, `tan_beta` and `x` for the feature windows)."""

    x0: float = eqx.field(static=True)
    dx: float = eqx.field(static=True)
    w: jax.Array
    tan_beta: jax.Array

    @property
    def x(self):
        return self.x0 + self.dx * np.arange(np.asarray(self.w).size)

    def at(self, x):
        return interp_uniform(self.w, self.x0, self.dx, x), interp_uniform(self.tan_beta, self.x0, self.dx, x)


class ToyModel(AbstractTyreModel):
    name: str = "toy"

    def default_params(self, scn):
        return ToyParams(), None

    def road_for(self, scn, profile, params):
        z = np.asarray(profile.z)
        return ToyRoad(float(profile.x0), float(profile.dx), jnp.asarray(z), jnp.asarray(np.gradient(z, float(profile.dx))))

    def start(self, b: Built, params, rig):
        return jnp.zeros(2)

    def stable_step(self, scn, params, rig, road) -> float:
        return 1.0 / scn.sample_rate / 5.0

    def rig_at(self, b: Built, speed):
        t_obs = b.info_dict["t_obstacle"]
        return eqx.tree_at(lambda r: (r.speed, r.x_start), b.rig, (speed, -speed * t_obs))

    def solve(self, b: Built, params, rig, mode: str) -> Trace:
        p = params
        s0 = rig.load / p.k
        d0 = (rig.load + p.m * G) / p.k_c

        def forces(t, y):
            h, slope = b.road.at(rig.x_start + rig.speed * t)
            f_c = p.k_c * jnp.maximum(h - y[0] + d0, 0.0)
            f_s = p.k * (y[0] + s0) + p.c * y[1]
            return f_c, f_s, slope

        def rhs(t, y, args):
            f_c, f_s, _ = forces(t, y)
            return jnp.stack([y[1], (f_c - f_s - p.m * G) / p.m])

        ts = b.extra
        adjoint = diffrax.ForwardMode() if mode == "forward" else diffrax.RecursiveCheckpointAdjoint()
        duration = b.scenario.duration
        sol = diffrax.diffeqsolve(diffrax.ODETerm(rhs), diffrax.Heun(), 0.0, duration, b.dt, self.start(b, p, rig),
                                  saveat=diffrax.SaveAt(ts=ts), stepsize_controller=diffrax.ConstantStepSize(),
                                  max_steps=int(round(duration / b.dt)) + 8, adjoint=adjoint,
                                  throw=False)
        f_c, f_s, slope = jax.vmap(forces)(ts, sol.ys)
        zero = jnp.zeros_like(ts)
        ok = jnp.all(jnp.isfinite(f_s)) & (sol.result == diffrax.RESULTS.successful)
        return Trace(ts, rig.x_start + rig.speed * ts, -f_c * slope, f_s, f_c, zero, zero, zero, zero, ok)

    def build(self, scn) -> Built:
        check_common(scn, self.options())
        if scn.road not in roads.BUILDERS:
            raise ValueError(f"road = {scn.road!r}: the toy model takes the built-in roads only")
        t_obs = scn.duration / 2 if scn.t_obstacle is None else scn.t_obstacle
        v_max = scn.speed_range_kmh[1] / 3.6
        profile = roads.build(scn.road, x_ref=0.0, margin=v_max * scn.duration + 0.1, **dict(scn.road_options))
        params, _ = self.default_params(scn)
        road = self.road_for(scn, profile, params)
        rig = ToyRig(scn.speed, scn.load, -scn.speed * t_obs)
        ts = jnp.asarray(sample_times(scn.duration, scn.sample_rate))
        dt = self.stable_step(scn, params, rig, road)
        info = (("speed_range_kmh", scn.speed_range_kmh), ("t_obstacle", t_obs), ("solver", "diffrax Heun, fixed step"))
        # a solver object of its own: builds never share statics (`model.stack_groups`)
        return Built(self, scn, params, rig, road, profile, road, ts, dt, 0.0, object(), info)

    def modes(self, b: Built) -> dict[str, list[dict]]:
        p = b.params
        out = {}
        for cond, k in (("unloaded", float(p.k)), ("loaded", float(p.k + p.k_c))):
            w = np.sqrt(k / float(p.m))
            out[cond] = [{"name": "tread mass vertical", "frequency_hz": w / (2 * np.pi),
                          "damping_ratio": float(p.c) / (2 * float(p.m) * w)}]
        return out

    def param_names(self) -> tuple[str, ...]:
        return NAMES

    def default_free(self) -> tuple[str, ...]:
        return ("k", "c")
