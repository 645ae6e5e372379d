r"""The rigid ring + tread mass model (RRT10, RRT8, RRT7) behind the model interface.

One class serves the three variants: a variant is data (its [`Couplings`][]: which
rim-ring coupling is rigid, which parameter is absent). The physics is in
`jaxtyre.models.rigid_ring.equations` (state equations), the rigs in `jaxtyre.rigs`, the
integration in `jaxtyre.models.rigid_ring.simulate` (diffrax, fixed-step RKC2: `jaxtyre.models.rigid_ring.rkc`).

- **Road**: the effective road of the two-cam elliptical enveloping filter
  (`jaxtyre.road.envelope`), built once from the profile with the tyre's cams.
- **Start**: the exact static equilibrium on the rig (`rigs.FixedAxle.initial`,
  `rigs.QuarterCar.initial`), free rolling at the rig's speed.
- **Step**: `--dt`, or the default 1e-4 s (set by accuracy); RKC2's stages from the
  spectrum of the linearised tyre (`scenario.step_stages`).
- **Solve**: `simulate.make_simulator`, jitted once per build; the rig's speed, load and
  start position are leaves passed at call time.
"""

from __future__ import annotations

import dataclasses

import diffrax
import equinox as eqx
import jax
import numpy as np

from ... import road as roads
from ...constants import kmh_to_ms
from ...model import AbstractTyreModel, Built, check_distinct
from ...road.drum import on_drum
from ...road.envelope import EffectiveRoad
from ...scenario import check_common
from ...trace import Trace
from .area_contact import area_road, check_contact
from .equations import Couplings
from .geometry import GEOMETRY_NAMES, check_bounds, effective_road, make_window, union_window
from .geometry import default_bounds as cam_bounds
from .load import load_tyre
from .modes import modes
from .params import CAM_NAMES, COUPLING_NAMES, PARAM_NAMES
from .ratios import RATIO_NAMES, tyre_ratios
from .ratios import default_bounds as ratio_bounds
from .rigs import make_rig
from .roads import QUIET_MARGIN, build_road, drum_envelope, quiet_until, road_margin, speed_range
from .simulate import Solver, make_simulator
from .step import check_step, step_stages

#: Parameters used only when a test is built (the effective road's cams; the contact half
#: length the tyre derivation already used): a member's value of them would have no effect,
#: unless the cams are rebuilt inside the solve (`fit_geometry`).
BUILD_TIME_NAMES = ("a_e", "b_e", "c_e", "l_s", "a_half")
#: Parameters a fit may not move: the build-time ones, and `mu` (fitted nowhere in log space from 0).
NOT_FITTABLE = CAM_NAMES + ("a_half", "mu")


def check_free(names) -> tuple[str, ...]:
    """The rigid ring's free names with its own rules and messages (no cam rebuilt in the solve)."""
    names = tuple(names)
    for n in names:
        if n not in PARAM_NAMES:
            raise ValueError(f"--free {n!r} is not a tyre parameter (known: {', '.join(PARAM_NAMES)})")
        if n == "mu":
            raise ValueError("--free mu: mu may not be fitted in log space from 0; fix it in --params")
        if n in BUILD_TIME_NAMES:
            raise ValueError(f"--free {n}: not a fittable parameter of a test built with fixed cams: the enveloping "
                             f"cams and the contact half length shape the effective road, which is built once per "
                             f"test, so fitting {n} would change nothing; set it in --params")
    return check_distinct(names, "--free ")


@dataclasses.dataclass(frozen=True, eq=False)
class RigidRingSolver:
    """The compiled solves of one build: `run(p, qc, road, rig=None)` (reverse mode) and `run_fwd`."""

    run: object
    run_fwd: object
    window: object = None
    spec: Solver = Solver()  # how `run` integrates: RKC2's step and stages (scenario.step_stages)  # rigid_ring_geometry.GeometryWindow when the cams are rebuilt in the solve


class RigidRingModel(AbstractTyreModel):
    """RRT10 / RRT8 / RRT7: the rigid ring with the couplings `couplings`."""

    name: str = eqx.field(static=True)
    couplings: Couplings = eqx.field(static=True)
    geometry: tuple = eqx.field(static=True)  # ((name, lower, upper), ...): cams rebuilt in the solve

    def __init__(self, couplings: Couplings, geometry: tuple = ()):
        self.name = couplings.name
        self.couplings = couplings
        self.geometry = tuple(geometry)

    def default_params(self, scn):
        p, qc = load_tyre(scn.tyre, scn.load, scn.params_file, rig=scn.rig)
        if scn.rig == "quarter-car" and qc is None:
            raise ValueError(f"rig = 'quarter-car' needs quarter-car data that tyre {scn.tyre!r} lacks: give m_body, "
                             f"k_susp, c_susp, m_unsprung in --params")
        if scn.rig == "quarter-car" and qc.m_unsprung <= float(p.m_ring + p.m_tread):
            raise ValueError(f"m_unsprung = {qc.m_unsprung:g} kg must exceed the tyre's ring + tread mass "
                             f"({float(p.m_ring + p.m_tread):g} kg)")
        return p, (qc if scn.rig == "quarter-car" else None)

    def road_for(self, scn, profile, params):

        if getattr(scn, "contact", "cams") == "area":  # the area contact (models/rigid_ring/area_contact.py)

            return area_road(profile, params)
        return drum_envelope(profile, params, scn.drum_radius if scn.rig == "drum" else None)

    def start(self, b: Built, params, rig):
        return rig.initial(self.couplings.apply(params), b.extra)

    def stable_step(self, scn, params, rig, road) -> float:
        return check_step(scn, params, self.couplings)

    def step_and_stages(self, scn, params) -> tuple[float, int]:
        """`(dt, stages)` of RKC2 for this test (`scenario.step_stages`)."""
        return step_stages(scn, params, self.couplings)

    def rig_at(self, b: Built, speed):
        t_obs = dict(b.info).get("t_obstacle")
        x_start = b.rig.x_start if t_obs is None else -speed * t_obs
        return eqx.tree_at(lambda r: (r.speed, r.x_start), b.rig, (speed, x_start))

    def solve(self, b: Built, params, rig, mode: str) -> Trace:
        run = b.solver.run_fwd if mode == "forward" else b.solver.run
        road = b.road
        if b.solver.window is not None:  # the cams from the call's parameters (rigid_ring_geometry)
            road = effective_road(b.profile, b.solver.window, params.a_e, params.b_e, params.c_e, params.l_s)
        # the rig always as leaves (speed, load, start): one compiled form for every call, and a
        # build cast to float32 (`identify.in_precision`) solves in float32 throughout
        return run(params, b.extra, road, rig)

    def solve_inputs(self, b: Built) -> Built:
        """`solve` reads neither the built parameters (the call's replace them) nor the feature
        road, and either the effective road or (when the cams are rebuilt from it) the profile."""
        return dataclasses.replace(b, params=None, feature_road=None,
                                   road=None if b.solver.window is not None else b.road,
                                   profile=b.profile if b.solver.window is not None else None)

    def options(self) -> tuple[str, ...]:
        """The rigid ring reads `contact`: its effective road from the two cams or the area contact."""
        return ("contact",)

    def with_geometry(self, bounds: dict, p) -> "RigidRingModel":
        """This model with the cams `bounds` {name: (lower, upper)} rebuilt inside the solve."""
        return RigidRingModel(self.couplings, check_bounds(bounds, p))

    def build(self, scn, geometry: dict | None = None, road_margin: float | None = None) -> Built:
        """Build the test; `geometry` {cam name: (lower, upper)} makes those cams fittable
        (the effective road is then rebuilt in every solve, in a window: `rigid_ring.geometry`);
        `road_margin` (m): a built-in road at least this long either side of its obstacle
        (`scenario.build_road`)."""
        if scn.model != self.name:
            scn = dataclasses.replace(scn, model=self.name)
        check_common(scn, self.options())
        check_contact(scn)
        p, qc = self.default_params(scn)
        dt, stages = self.step_and_stages(scn, p)
        profile, eff, x_start, z_start = build_road(scn, p, road_margin)
        if getattr(scn, "contact", "cams") != "cams":  # the area contact's effective road instead of the cams'
            if geometry or self.geometry:
                raise ValueError(f"contact = {scn.contact!r}: the cam geometry (a_e, b_e, c_e, l_s or their ratios) "
                                 f"has no role in the area contact and cannot be fitted with it")
            eff = self.road_for(scn, profile, p)

        builtin = scn.road in roads.BUILDERS
        t_obs = float(scn.duration / 2 if scn.t_obstacle is None else scn.t_obstacle) if builtin else None
        lo_hi = speed_range(scn, p) if builtin else speed_range(scn, p, float(profile.x[-1]), x_start)
        rig = make_rig(scn.rig, scn.speed, scn.load, x_start, z_start, drive=scn.drive(), drum_radius=scn.drum_radius)
        solver = Solver(dt=dt, stages=stages)
        # the flat lead-in may be skipped for every speed of the range: a built-in obstacle is
        # passed at t_obstacle (the slowest speed reaches the busy road last: x_start = -V t_obs),
        # a road file starts at its first x (the fastest speed reaches it first)
        v_quiet = scn.speed if builtin else kmh_to_ms(lo_hi[1])
        t_start = quiet_until(eff, x_start, v_quiet, scn.duration)
        if scn.drive_time is not None:  # the drive's step ends the quiet lead-in too
            t_start = min(t_start, max(scn.drive_time - QUIET_MARGIN, 0.0))
        model, window = self, None
        if (geometry or self.geometry) and scn.rig == "drum":
            raise ValueError("rig = 'drum': the cam geometry (a_e, b_e, c_e, l_s or their ratios) cannot be fitted on "
                             "a drum yet; fit the couplings, or the geometry on a flat road")
        if geometry or self.geometry:
            model = self.with_geometry(dict(geometry) if geometry else {n: (lo, hi) for n, lo, hi in self.geometry}, p)
            window = make_window(profile, p, model.geometry)
            if scn.speed > 0:  # quiet only until the widest cams reach the window
                x_w = float(profile.x0) + window.i0 * float(profile.dx)
                t_start = min(t_start, max(0.0, (x_w - x_start) / scn.speed - QUIET_MARGIN))
            else:
                t_start = 0.0
        info = (("speed_range_kmh", lo_hi), ("t_obstacle", t_obs), ("solver", f"diffrax RKC2 ({stages} stages), fixed step"))
        return Built(model, scn, p, rig, eff, profile, eff, qc, dt, t_start,
                     self._solver(scn, rig, solver, window, t_start), info)

    def _solver(self, scn, rig, spec: Solver, window, t_start: float) -> RigidRingSolver:
        """The jitted solves (reverse and forward mode) from `t_start`."""
        cfg = self.couplings
        run = jax.jit(make_simulator(rig, cfg, scn.duration, scn.sample_rate, spec, t_start=t_start))
        run_fwd = jax.jit(make_simulator(rig, cfg, scn.duration, scn.sample_rate, spec,
                                         adjoint=diffrax.ForwardMode(), t_start=t_start))
        return RigidRingSolver(run, run_fwd, window, spec)

    def build_alike(self, scns, geometry: dict | None = None, *, spec: Solver | None = None,
                    t_start: float | None = None) -> list[Built]:
        r"""Builds of several tests that differ only in speed and load, made to share one solver.

        Built-in roads are built on one grid (the longest margin any of them needs), the cams'
        window is the union of theirs, and every test integrates from the earliest start
        (each start is a static equilibrium on a flat lead-in, so starting earlier is exact
        too); when step, stages and grids then agree, the builds share one `solver` object,
        which `model.solve_stacked` runs as one vmapped solve (a fit over several speeds and
        loads: one simulation of `n_tests x population` members instead of `n_tests` in turn).
        Otherwise (a road file of speed-dependent length, different steps) the builds are
        returned as `build` makes them, each with its own solver.

        For a caller that runs the shared solver on more than the scenarios (its own parameter
        sets, rigs, roads: leaves of the builds it replaces before `solve_stacked`):
        `spec`, the RKC2 step and stages every build integrates with instead of its own (e.g. the
        stages that hold every parameter set of a population, `step.rkc_stages`); `t_start`
        (s), where every build's integration starts instead of the earliest quiet start of the
        scenarios' roads (exact while every member rests in static equilibrium on flat road
        until then, `simulate.make_simulator`).
        """
        scns = list(scns)
        if len(scns) < 2 and spec is None and t_start is None:
            return [self.build(s, geometry) for s in scns]
        ps = [self.default_params(s)[0] for s in scns]
        margins = [road_margin(s, p) for s, p in zip(scns, ps)]
        margin = None if any(m is None for m in margins) else max(margins)
        bs = [self.build(s, geometry, margin) for s in scns]
        b0 = bs[0]
        same = all((spec is not None or (b.dt == b0.dt and b.solver.spec == b0.solver.spec)) and b.model == b0.model
                   and b.profile.z.shape == b0.profile.z.shape and b.profile.x0 == b0.profile.x0
                   and (b.solver.window is None) == (b0.solver.window is None)
                   and dataclasses.replace(b.scenario, speed_kmh=0.0, load=0.0, max_speed_kmh=None)
                   == dataclasses.replace(b0.scenario, speed_kmh=0.0, load=0.0, max_speed_kmh=None) for b in bs)
        if not same:
            if spec is not None or t_start is not None:
                raise ValueError("build_alike: spec / t_start need builds that can share one solver (one road grid, "
                                 "the same scenario but for speed and load)")
            return bs
        spec = b0.solver.spec if spec is None else spec
        start_at = t_start
        window = b0.solver.window
        if window is not None:
            window = union_window(b0.profile, [b.solver.window for b in bs])
        t_start = min(b.t_start for b in bs)
        if window is not None:  # quiet only until the widest cams reach the union's window

            x_w = float(b0.profile.x0) + window.i0 * float(b0.profile.dx)
            t_start = min([t_start] + [max(0.0, (x_w - float(b.rig.x_start)) / b.scenario.speed - QUIET_MARGIN)
                                       if b.scenario.speed > 0 else 0.0 for b in bs])
        if start_at is not None:
            t_start = float(start_at)
        solver = self._solver(b0.scenario, b0.rig, spec, window, t_start)
        bs = [dataclasses.replace(b, dt=spec.dt, t_start=t_start, solver=solver) for b in bs]
        if window is None:  # the solve reads each test's own effective road: only where it is not flat

            if all(type(b.road) is EffectiveRoad for b in bs):
                lo, hi = _busy_range([b.road for b in bs])
                bs = [dataclasses.replace(b, road=_crop(b.road, lo, hi)) for b in bs]
        return bs

    def summary(self, b: Built) -> dict:
        out = {"removed_parameters": list(self.couplings.removed), "params": b.params.to_dict(),
               "quarter_car": b.extra.to_dict() if b.extra is not None else None,
               "solver": {"kind": "fixed", "method": "RKC2", "stages": b.solver.spec.stages, "dt_s": b.dt,
                          "t_start_s": b.t_start},
               "contact": getattr(b.scenario, "contact", "cams")}
        if b.scenario.rig == "drum":  # the contact the tyre has on the drum (road.drum.on_drum)

            q = on_drum(b.params, float(b.scenario.drum_radius))
            out["drum"] = {"radius_m": float(b.scenario.drum_radius), "contact_length_m": 2.0 * float(q.a_half),
                           "contact_length_flat_m": 2.0 * float(b.params.a_half),
                           "k_contact_N_m": float(q.k_contact), "c_contact_N_s_m": float(q.c_contact),
                           "l_s_m": float(q.l_s)}
        return out

    def modes(self, b: Built) -> dict[str, list[dict]]:
        return {"unloaded": modes(b.params, self.couplings, "unloaded"),
                "loaded": modes(b.params, self.couplings, "loaded", float(b.scenario.load))}

    def param_names(self) -> tuple[str, ...]:
        removed = set(self.couplings.removed)
        geometry = {n for n, _, _ in self.geometry}
        ratios = RATIO_NAMES if geometry & set(RATIO_NAMES) else ()
        return tuple(n for n in PARAM_NAMES if (n not in NOT_FITTABLE or n in geometry) and n not in removed) + ratios

    def default_free(self) -> tuple[str, ...]:
        removed = set(self.couplings.removed)
        return tuple(n for n in COUPLING_NAMES if n not in removed)

    def fit_names(self, names) -> tuple[str, ...]:
        """`names` without the couplings this variant removes (RRT8: k_theta, c_theta; RRT7 more)."""
        removed = set(self.couplings.removed)
        return tuple(n for n in names if n not in removed)

    def check_free(self, names) -> tuple[str, ...]:
        """The rigid ring's rules (`check_free` above) unless cams are rebuilt in the solve; then
        every name `param_names` lists (the cams and ratios among them)."""
        return super().check_free(names) if self.geometry else check_free(names)

    def default_bounds(self, name: str, value: float) -> tuple[float, float]:
        """The seed paper's bounds for the couplings (k 1 .. 1e8, c 1 .. 1e4); a factor 3 either side
        for anything else."""
        if name.startswith("k_") and name in COUPLING_NAMES:
            return 1.0, 1.0e8
        if name.startswith("c_") and name in COUPLING_NAMES:
            return 1.0, 1.0e4
        return value / 3.0, value * 3.0

    def fit_geometry(self, scn, free, bounds: dict | None = None) -> dict | None:
        """{cam name: (lower, upper)} of the free cams of `scn`'s tyre at its load (None: no cam is
        free): the four cam parameters or the six MF-Swift ratios, their bounds from `bounds` or
        around the tyre's own values (`geometry.default_bounds`, `ratios.default_bounds`)."""
        cams = [n for n in free if n in GEOMETRY_NAMES + RATIO_NAMES]
        if not cams:
            return None
        p, _ = load_tyre(scn.tyre, scn.load, scn.params_file, rig=scn.rig)
        ratios = tyre_ratios(scn, p) if set(cams) & set(RATIO_NAMES) else {}
        given = bounds or {}
        return {n: given.get(n) or (ratio_bounds(n, ratios[n]) if n in ratios else cam_bounds(n, p)) for n in cams}

    def free_geometry(self) -> dict:
        return {n: (lo, hi) for n, lo, hi in self.geometry}

    def geometry_ratios(self, scn, params, geometry: dict) -> dict | None:
        """The six MF-Swift ratios of the scenario's tyre when any of `geometry` is one (`ratios.tyre_ratios`)."""
        return tyre_ratios(scn, params) if set(geometry) & set(RATIO_NAMES) else None


def _busy_range(roads, pad: int = 2) -> tuple[int, int]:
    """Grid indices `lo .. hi` (end exclusive) outside which every one of `roads` (one grid) is flat:
    the same height, zero slope and zero `dwdx`, with `pad` flat samples kept each side."""
    busy = np.zeros(np.asarray(roads[0].w).shape, dtype=bool)
    for r in roads:
        w = np.asarray(r.w)
        busy[1:] |= np.diff(w) != 0
        busy[:-1] |= np.diff(w) != 0
        busy |= (np.asarray(r.tan_beta) != 0) | (np.asarray(r.dwdx) != 0)
    idx = np.flatnonzero(busy)
    n = busy.size
    if idx.size == 0:
        return 0, min(2, n)
    return max(0, int(idx[0]) - pad), min(n, int(idx[-1]) + 1 + pad)


def _crop(road, lo: int, hi: int):
    """`road` (an `EffectiveRoad`) cut to its grid samples `lo .. hi`: the same values everywhere,
    since outside its table the road holds its end values with `dwdx` 0 (`EffectiveRoad`), and
    the cut keeps flat samples at both ends (`_busy_range`)."""
    return type(road)(road.x0 + lo * road.dx, road.dx, road.w[lo:hi], road.tan_beta[lo:hi], road.dwdx[lo:hi],
                      road.x_ref)
