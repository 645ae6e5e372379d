"""A test scenario: tyre + model + rig + road + speed + load, validated and built once.

This is the layer between the command line and the physics: it turns names and
numbers into parameter objects, the effective road and a compiled simulator, and
raises `ValueError` (one line naming the value and the rule) on bad input.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
import time
from typing import Optional

import jax
import numpy as np

from . import road as roads
from .models.rigid_ring import MODELS, Couplings
from .paramfile import RATIO_NAMES, apply_overrides, load_params_file
from .params import PARAM_NAMES, QuarterCarParams, TyreParams
from .rigs import RIG_NAMES
from .simulate import DEFAULT_SAMPLE_RATE, Solver
from .io.tir import is_tir, tyre_from_tir
from .tyres import TYRE_NAMES, quarter_car, tyre

ROAD_NAMES = ("cleat", "step", "bump", "rumble", "flat")
#: road option -> the builder keyword it sets, per road
ROAD_OPTIONS = {
    "cleat": ("height", "length", "bevel"),
    "step": ("height",),
    "bump": ("height", "length"),
    "rumble": ("depth", "width", "period", "count"),
    "flat": (),
}

#: Largest |lambda| dt a fixed Tsit5 step may take for the fastest eigenvalue lambda of the
#: linearised tyre (`cosim`'s substeps, `Solver(method="tsit5")`). Tsit5's stability region
#: reaches about 3.5 on the negative real axis and 2.7 to 3.0 at 80 to 85 degrees from it
#: (the fastest tyre modes, the tread's, are heavily damped); 2.5 keeps a margin.
STABLE_LAMBDA_DT = 2.5
#: RKC2 (the default fixed step, `jaxtyre.rkc`) takes the fewest stages whose stability
#: polynomial holds every eigenvalue of the linearised tyre scaled by this factor: the members
#: of a population (a fit moves the dampers and springs) up to 2x faster than the nominal survive.
STABILITY_MARGIN = 2.0
MAX_STEPS = 5_000_000  # integration steps in one run (--duration / --dt)
MAX_SAMPLES = 1_000_000  # output samples in one run (--duration * --sample-rate)
MAX_ROAD_SAMPLES = 20_000_000  # road grid samples (as road.profiles.MAX_SAMPLES)
SPEED_RANGE_FACTOR = 4.0  # a built test runs at up to this many times its speed (road length)


@dataclasses.dataclass(frozen=True)
class Scenario:
    model: str = "rrt10"
    tyre: str = "frey_ps2"
    rig: str = "fixed-axle"
    road: str = "cleat"
    speed_kmh: float = 10.0
    load: float = 5778.0
    duration: float = 0.5
    params_file: Optional[str] = None
    road_options: tuple = ()  # ((name, value), ...)
    t_obstacle: Optional[float] = None  # s, default duration / 2
    sample_rate: float = DEFAULT_SAMPLE_RATE
    dt: Optional[float] = None
    segments: int = 100  # flexring only: belt segments
    blocks: int = 5  # flexring only: tread blocks per segment
    max_speed_kmh: Optional[float] = None  # fastest speed b(speed_kmh=...) may take (default 4 x speed_kmh)
    torque: float = 0.0  # N m, drive (+) or brake (-) torque on the rim, a step at torque_time
    torque_time: float = 0.0  # s
    slip_ratio: Optional[float] = None  # -, prescribed slip ratio, a step from 0 at slip_time
    slip_time: float = 0.0  # s
    drum_radius: Optional[float] = None  # m, rig "drum" only: the drum's outer radius (road.drum)
    crg_v: Optional[float] = None  # m, an OpenCRG road's lateral position of the profile (None: 0)
    contact: str = "cams"  # rigid ring: its effective road from the two cams or the area contact (models.area_contact)

    @property
    def speed(self) -> float:
        return self.speed_kmh / 3.6

    def drive(self):
        """The rig's [`jaxtyre.rigs.Drive`][]: a torque or a slip-ratio step, or None (free rolling)."""
        from .rigs import Drive

        if self.slip_ratio is not None:
            return Drive("slip", float(self.slip_ratio), float(self.slip_time))
        if self.torque != 0.0:
            return Drive("torque", float(self.torque), float(self.torque_time))
        return None

    @property
    def drive_time(self) -> Optional[float]:
        """When the drive's step comes (s), or None when the wheel rolls freely."""
        d = self.drive()
        return None if d is None else float(d.time)

    @property
    def speed_range_kmh(self) -> tuple[float, float]:
        """(slowest, fastest) speed a built test may run at (km/h): `speed_kmh` to `max_speed_kmh`."""
        hi = SPEED_RANGE_FACTOR * self.speed_kmh if self.max_speed_kmh is None else self.max_speed_kmh
        return float(self.speed_kmh), float(max(hi, self.speed_kmh))


def _positive(name, v, allow_zero=False):
    if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        rule = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} = {v!r} must be a finite number {rule}")
    return float(v)


def _flat_road(x):
    z = jax.numpy.zeros_like(x)
    return z, z, z


@jax.jit
def _state_matrix(p: TyreParams, cfg: Couplings, load):
    """Jacobian of the fixed-axle right-hand side at the static state on a flat road (dampers in)."""
    from jax.flatten_util import ravel_pytree

    from .rigs import FixedAxle

    p = cfg.apply(p)
    rig = FixedAxle(0.0, load, 0.0)
    y0, setup = rig.initial(p)
    flat, unravel = ravel_pytree(y0)

    def f(v):
        return ravel_pytree(rig.rhs(0.0, unravel(v), p, cfg, _flat_road, setup)[0])[0]

    return jax.jacfwd(f)(flat)


def spectrum(p: TyreParams, cfg: Couplings, load: float) -> np.ndarray:
    r"""Eigenvalues $\lambda$ (1/s) of the tyre linearised on the fixed axle at `load` (N), and $-1/\tau_s$.

    The state matrix is the Jacobian of the right-hand side at the static equilibrium on a
    flat road, dampers included (the tyre's springs are linear, so this holds wherever the
    tread touches the road); the sliding bristle's relaxation rate $1/\tau_s$ is added (at
    rest it sticks). Non-finite entries give an array holding inf.
    """
    from .models.rigid_ring import TAU_SLIDE

    a = np.asarray(_state_matrix(p, cfg, float(load)))
    if not np.all(np.isfinite(a)):
        return np.array([np.inf])
    with np.errstate(all="ignore"):  # absurd parameters: an overflow is an infinite rate, not a warning
        try:
            ev = np.linalg.eigvals(a)
        except np.linalg.LinAlgError:
            return np.array([np.inf])
    return np.concatenate([ev, [-1.0 / TAU_SLIDE]])


def fastest_rate(p: TyreParams, cfg: Couplings, load: float) -> float:
    r"""Largest eigenvalue modulus $|\lambda|$ (1/s) of [`spectrum`][]: what limits an explicit step."""
    with np.errstate(all="ignore"):
        rate = float(np.max(np.abs(spectrum(p, cfg, load))))
    return rate if math.isfinite(rate) else math.inf


def rkc_stages(p: TyreParams, cfg: Couplings, load: float, dt: float):
    """RKC2's stages at step `dt` (s): the fewest that hold the [`spectrum`][] times `STABILITY_MARGIN`
    (`rkc.stages_for`), or None when `rkc.MAX_STAGES` cannot."""
    from .rkc import stages_for

    return stages_for(spectrum(p, cfg, load), dt, STABILITY_MARGIN)


def cheapest_step(eigenvalues, interval: float, dt_max: float, max_per_interval: int = 4096):
    """`(dt, stages)` of the cheapest RKC2 step that divides `interval` (s) into at most
    `max_per_interval` steps, is at most `dt_max` (s) and holds `eigenvalues` times
    `STABILITY_MARGIN`: the fewest evaluations (stages x steps) per interval, or None.

    More stages lengthen the stable real interval as $s^2$, but a lightly damped fast
    oscillation needs a shorter step (RKC's region is narrow along the imaginary axis). For
    each stage count the fewest steps per interval are found by bisection (the region holds
    a spectrum scaled down from one it holds, up to the small lobes at its edge: every
    answer is checked).
    """
    from .rkc import MAX_STAGES, stages_for
    from .rkc import holds as rkc_holds

    ev = np.asarray(eigenvalues, dtype=complex).ravel()
    if not np.all(np.isfinite(ev)):
        return None
    k0 = max(1, math.ceil(interval / dt_max - 1e-9))

    def holds(s, k):
        return rkc_holds(s, STABILITY_MARGIN * (interval / k) * ev)

    best = None
    for s in range(2, MAX_STAGES + 1):
        if best is not None and s * k0 >= best[0] * best[1]:
            break
        if not holds(s, max_per_interval):
            continue
        lo, hi = k0 - 1, max_per_interval  # holds(s, hi); find the fewest steps that hold
        if holds(s, k0):
            hi = k0
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (lo, mid) if holds(s, mid) else (mid, hi)
        if best is None or s * hi < best[0] * best[1]:
            best = (s, hi)
    if best is None:
        return None
    s, k = best
    return interval / k, stages_for(ev, interval / k, STABILITY_MARGIN) or s


def check_samples(scn: "Scenario") -> int:
    """The number of output samples (as `simulate.sample_times`), checked: 2 .. `MAX_SAMPLES`."""
    n = scn.duration * scn.sample_rate  # a float: inf for absurd rates, never an OverflowError
    count = int(round(n)) + 1 if n < 1e18 else None
    if count is None or not 2 <= count <= MAX_SAMPLES:
        got = f"{count}" if count is not None else f"about {n:.3g}" if math.isfinite(n) else "more than 1e308"
        raise ValueError(f"sample_rate = {scn.sample_rate:g} Hz over duration {scn.duration:g} s gives "
                         f"{got} output samples; it must give 2 .. {MAX_SAMPLES}")
    return count


def check_step(scn: "Scenario", p: TyreParams, cfg: Couplings) -> float:
    """The scenario's integration step (s), checked against the output sampling and the tyre's fastest mode.

    Accuracy bounds the step (`Solver().dt`, 1e-4 s, unless `--dt`); without `--dt` it is the
    cheapest RKC2 step of at most that which divides the output interval and holds the tyre's
    spectrum (`cheapest_step`), its stages from the same rule (`step_stages`).
    """
    return step_stages(scn, p, cfg)[0]


def step_stages(scn: "Scenario", p: TyreParams, cfg: Couplings) -> tuple[float, int]:
    """`(dt, stages)`: the checked step (s), rounded down to divide the output interval, and RKC2's
    stages for it (`rkc_stages`)."""
    explicit = scn.dt is not None
    dt = _positive("dt", scn.dt) if explicit else Solver().dt
    what = f"dt = {dt:g} s" + ("" if explicit else " (the default)")
    check_samples(scn)
    interval = 1.0 / scn.sample_rate
    if dt > (1.0 + 1e-9) * interval:
        raise ValueError(f"{what} must be <= 1 / --sample-rate = {interval:g} s "
                         f"(at least one step per output sample)")
    if scn.duration / dt > MAX_STEPS:
        raise ValueError(f"{what} over --duration {scn.duration:g} s is {scn.duration / dt:.3g} steps; "
                         f"at most {MAX_STEPS} are allowed")
    rate = fastest_rate(p, cfg, scn.load)
    at_load = f"load = {scn.load:g} N: the tyre's fastest mode at this load"
    if not math.isfinite(rate):
        raise ValueError(f"{at_load} is not finite (the linearised tyre has infinite or NaN entries): no step "
                         f"can integrate it (a very light load or extreme parameters)")
    ev = spectrum(p, cfg, scn.load)
    dt = interval / math.ceil(interval / dt - 1e-9)  # whole steps per output sample (simulate._fixed_steps)
    if explicit:
        from .rkc import stages_for

        stages = stages_for(ev, dt, STABILITY_MARGIN)
        if stages is None:
            fix = cheapest_step(ev, interval, dt)
            advice = f"use --dt <= {fix[0]:.3g} s" if fix else "no step can integrate it"
            raise ValueError(
                f"{what} is more than the model can survive: the fastest mode of the linearised tyre has "
                f"|lambda| = {rate:.4g} 1/s, which no RKC2 stage count holds at this step with the stability "
                f"margin {STABILITY_MARGIN:g}; {advice}")
        return dt, stages
    # the default: the step accuracy sets (1e-4 s), or the cheapest shorter one a fast tyre needs
    # (a light load shrinks the tread mass; RKC2 holds a lightly damped fast mode at short steps only)
    k_max = max(1, min(int(MAX_STEPS * interval / scn.duration), 1 << 20))  # steps per interval allowed
    fix = cheapest_step(ev, interval, dt, max_per_interval=k_max)
    if fix is None:
        raise ValueError(f"{at_load} (|lambda| = {rate:.4g} 1/s) needs a step shorter than {interval / k_max:.3g} s: "
                         f"more than {MAX_STEPS} steps over --duration {scn.duration:g} s (a light load or stiff "
                         f"parameters make the tyre fast)")
    return fix


def load_tyre(name_or_file: str, load: float, params_file: Optional[str] = None, rig: Optional[str] = None):
    """Tyre and quarter-car parameters from a built-in name, an MF-Swift property file (.tir,
    `io.tir.tyre_from_tir`: the derivation of tno_205_60r15) or a TOML file, with overrides.

    A built-in quarter car that cannot carry `load` (body mass <= 0) is an error only when
    `rig` is "quarter-car"; otherwise `qc` is then None. A tyre without quarter-car data gets
    one from the overrides when they give all of m_body, k_susp, c_susp, m_unsprung.
    """
    ratios = {}  # the [geometry] of the files, if any
    if name_or_file in TYRE_NAMES:
        p = tyre(name_or_file, load)
        try:
            qc = quarter_car(name_or_file, load)
        except ValueError:
            if rig == "quarter-car":
                raise
            qc = None  # a fixed axle has no use for it: a light load is no error there
    elif is_tir(name_or_file) and os.path.isfile(name_or_file):  # an MF-Swift property file
        p = tyre_from_tir(name_or_file, load)
        qc = None
    elif os.path.isfile(name_or_file):
        d = load_params_file(name_or_file)
        missing = [n for n in PARAM_NAMES if n not in d]
        if missing:
            raise ValueError(f"tyre = {name_or_file!r}: a tyre file needs every parameter; missing {', '.join(missing)}")
        p = TyreParams.from_dict(d)
        ratios = {n: v for n, v in d.items() if n in RATIO_NAMES}
        qc_names = [n for n in QuarterCarParams.__annotations__ if n in d]
        qc = QuarterCarParams(**{n: d[n] for n in qc_names}) if len(qc_names) == 4 else None
    else:
        raise ValueError(f"tyre = {name_or_file!r} is neither a built-in tyre ({', '.join(TYRE_NAMES)}) nor a file")
    if params_file is not None:
        overrides = load_params_file(params_file)
        qc_names = tuple(QuarterCarParams.__annotations__)
        if qc is None and all(n in overrides for n in qc_names):
            qc = QuarterCarParams(**{n: overrides[n] for n in qc_names})
        p, qc = apply_overrides(p, qc, overrides)
        ratios.update({n: v for n, v in overrides.items() if n in RATIO_NAMES})
    if ratios:  # the [geometry] of a file: the cams and contact half length at this load
        from .models.rigid_ring_ratios import apply_ratios, ratios_of

        full = ratios_of(p, float(load), name_or_file if name_or_file in TYRE_NAMES or is_tir(name_or_file) else None)
        full.update(ratios)
        p = jax.tree_util.tree_map(float, apply_ratios(p, float(load), full))
    return p, qc


def speed_range(scn: Scenario, p: TyreParams, profile_end: Optional[float] = None,
                x_start: Optional[float] = None) -> tuple[float, float]:
    """(slowest, fastest) speed (km/h) the built test serves: `Scenario.speed_range_kmh`, the
    default's top lowered to what the road can hold (a built-in road's sample limit; a road
    file's end, given as `profile_end` with the wheel's `x_start`)."""
    lo, hi = scn.speed_range_kmh
    if profile_end is not None:
        fits = 3.6 * (profile_end - x_start) / scn.duration
    else:
        t_obs = scn.duration / 2 if scn.t_obstacle is None else scn.t_obstacle
        reach = float(p.a_e) + float(p.l_s) + 0.05
        fits = 3.6 * (MAX_ROAD_SAMPLES * roads.DEFAULT_DX / 2.0 - reach) / max(t_obs, scn.duration - t_obs, 1e-12)
    if hi > fits:
        if scn.max_speed_kmh is not None:
            raise ValueError(f"max_speed_kmh = {scn.max_speed_kmh:g} km/h over duration {scn.duration:g} s needs more "
                             f"road than the {'file' if profile_end is not None else 'sample limit'} holds "
                             f"(at most {fits:.4g} km/h)")
        hi = max(fits, lo)
    return float(lo), float(hi)


def road_margin(scn: Scenario, p: TyreParams) -> Optional[float]:
    """How far (m) a built-in road reaches either side of its obstacle for `scn` and tyre `p`: the
    travel of the fastest speed of the range to or from the obstacle, plus the cams' reach.
    None for a road file (its own extent)."""
    if scn.road not in ROAD_NAMES:
        return None
    t_obs = scn.duration / 2 if scn.t_obstacle is None else scn.t_obstacle
    reach = float(p.a_e) + float(p.l_s) + 0.05
    travel = max(scn.speed * max(t_obs, scn.duration - t_obs),
                 speed_range(scn, p)[1] / 3.6 * max(t_obs, scn.duration - t_obs))
    return travel + reach


def build_road(scn: Scenario, p: TyreParams, margin: Optional[float] = None):
    """Profile, effective road, and the wheel's start position (m) and road height there.

    `margin` (m, built-in roads): build the road at least this far either side of the obstacle
    (tests that share one grid: `RigidRingModel.build_alike`); the road is flat there, so
    only the grid's extent changes."""
    opts = dict(scn.road_options)
    if scn.crg_v is not None and (scn.road in ROAD_NAMES or os.path.splitext(scn.road)[1].lower() != ".crg"):
        raise ValueError(f"crg_v = {scn.crg_v!r} applies to OpenCRG roads (.crg) only, not to road {scn.road}")
    if scn.road in ROAD_NAMES:
        allowed = ROAD_OPTIONS[scn.road]
        for k in opts:
            if k not in allowed:
                takes = ", ".join("--" + a for a in allowed) if allowed else "no road options"
                raise ValueError(f"road option --{k} does not apply to --road {scn.road} (it takes {takes})")
        if scn.road == "step" and "height" not in opts:
            raise ValueError("road = 'step' needs the road option --height (the step height, m; > 0)")
        t_obs = scn.duration / 2 if scn.t_obstacle is None else scn.t_obstacle
        if not (0 <= t_obs <= scn.duration):
            raise ValueError(f"t_obstacle = {t_obs!r} must lie within 0 .. duration ({scn.duration:g} s)")
        reach = float(p.a_e) + float(p.l_s) + 0.05
        travel = scn.speed * max(t_obs, scn.duration - t_obs)
        n_road = 2.0 * (travel + reach) / roads.DEFAULT_DX
        if n_road > MAX_ROAD_SAMPLES:
            raise ValueError(
                f"speed_kmh = {scn.speed_kmh:g} km/h over duration {scn.duration:g} s needs {2 * (travel + reach):.4g} m "
                f"of road, {n_road:.3g} samples at {roads.DEFAULT_DX:g} m (at most {MAX_ROAD_SAMPLES:.3g}): "
                f"lower the speed or the duration")
        # the road serves every speed of the range
        profile = roads.build(scn.road, x_ref=0.0, margin=max(road_margin(scn, p), margin or 0.0), **opts)
        x_start = -scn.speed * t_obs
        z_start = 0.0
    else:
        if opts:
            raise ValueError(f"road options ({', '.join(opts)}) apply to built-in roads only, not to --road {scn.road}")
        if not os.path.isfile(scn.road):
            raise ValueError(f"road = {scn.road!r} is neither a built-in road ({', '.join(ROAD_NAMES)}) nor a road "
                             f"file (CSV, .crg OpenCRG, .rdf road data file)")
        if scn.t_obstacle is not None:
            raise ValueError(f"t_obstacle = {scn.t_obstacle!r} applies to built-in roads only, not to road {scn.road} "
                             f"(a road file starts under the wheel at its first x)")
        ext = os.path.splitext(scn.road)[1].lower()
        try:
            if ext == ".crg":  # the profile along one lateral position (io.crg)
                from .io.crg import read_crg

                profile = read_crg(scn.road, 0.0 if scn.crg_v is None else scn.crg_v)
            elif ext == ".rdf":  # a PLANK or FLAT road is built as long as the fastest speed of the range needs
                from .io.rdf import read_rdf

                profile = read_rdf(scn.road, scn.speed_range_kmh[1] / 3.6 * scn.duration
                                   + float(p.a_e) + float(p.l_s) + 0.05)
            else:
                profile = roads.from_csv(scn.road)
        except UnicodeDecodeError as e:
            raise ValueError(f"road = {scn.road!r}: not UTF-8 text ({e.reason} at byte {e.start})") from None
        x = np.asarray(profile.x)
        x_start = float(x[0])
        z_start = float(np.asarray(profile.z)[0])
        if x_start + scn.speed * scn.duration > float(x[-1]):
            raise ValueError(
                f"road = {scn.road!r}: the profile ends at x = {float(x[-1]):g} m but the wheel travels to "
                f"{x_start + scn.speed * scn.duration:g} m in --duration {scn.duration:g} s")
    from .road.drum import check_radius, drum_envelope

    radius = check_radius(scn.drum_radius, float(p.r_free)) if scn.rig == "drum" else None
    eff = drum_envelope(profile, p, radius)
    return profile, eff, x_start, z_start


def check_common(scn: Scenario) -> None:
    """The checks every model shares: rig name, speed, load, duration, sample rate."""
    if scn.rig not in RIG_NAMES:
        raise ValueError(f"rig = {scn.rig!r} is unknown: choose one of {', '.join(RIG_NAMES)}")
    if (scn.rig == "drum") != (scn.drum_radius is not None):
        raise ValueError("rig = 'drum' needs drum_radius = the drum's outer radius (m)" if scn.rig == "drum" else
                         f"drum_radius = {scn.drum_radius!r} applies to rig = 'drum' only, not to rig = {scn.rig!r}")
    _positive("speed_kmh", scn.speed_kmh, allow_zero=True)
    _positive("load", scn.load)
    _positive("duration", scn.duration)
    _positive("sample_rate", scn.sample_rate)
    t_obs = scn.t_obstacle
    if t_obs is not None and (isinstance(t_obs, bool) or not isinstance(t_obs, numbers.Real)
                              or not math.isfinite(t_obs)):
        raise ValueError(f"t_obstacle = {t_obs!r} must be a finite number of seconds within 0 .. duration")
    if scn.max_speed_kmh is not None:
        v = _positive("max_speed_kmh", scn.max_speed_kmh)
        if v < scn.speed_kmh:
            raise ValueError(f"max_speed_kmh = {v:g} must be >= speed_kmh = {scn.speed_kmh:g}")
    if scn.duration > 60:
        raise ValueError(f"duration = {scn.duration:g} s must be <= 60 s")
    check_drive(scn)
    from .models.area_contact import CONTACT_NAMES

    if scn.contact not in CONTACT_NAMES:
        raise ValueError(f"contact = {scn.contact!r} is unknown: choose one of {', '.join(CONTACT_NAMES)}")
    if scn.contact != "cams" and (scn.model not in MODELS or scn.rig == "drum"):
        raise ValueError(f"contact = {scn.contact!r} applies to the rigid ring models ({', '.join(MODELS)}) off the "
                         f"drum, not to model = {scn.model!r} on rig = {scn.rig!r}")


def _finite(name, v):
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
        raise ValueError(f"{name} = {v!r} must be a finite number")
    return float(v)


def check_drive(scn: Scenario) -> None:
    """A torque or a slip ratio, not both; |slip ratio| <= 1; step times within 0 .. duration."""
    torque = _finite("torque", scn.torque)
    for name in ("torque_time", "slip_time"):
        t = _finite(name, getattr(scn, name))
        if not 0.0 <= t < scn.duration:
            raise ValueError(f"{name} = {t:g} s must be within 0 .. duration ({scn.duration:g} s)")
    if scn.slip_ratio is None:
        return
    kappa = _finite("slip_ratio", scn.slip_ratio)
    if torque != 0.0:
        raise ValueError(f"torque = {torque:g} N m and slip_ratio = {kappa:g} exclude each other: the rim is "
                         f"driven by a torque or its spin is prescribed, not both")
    if not -1.0 <= kappa <= 1.0:
        raise ValueError(f"slip_ratio = {kappa:g} must be within -1 (locked wheel) .. 1")


def build(scn: Scenario):
    """Validate a scenario and build it with its model: a `jaxtyre.model.Built` (compiled on first call)."""
    from .model import MODEL_NAMES, get_model

    if scn.model not in MODEL_NAMES:
        raise ValueError(f"model = {scn.model!r} is unknown here: choose one of {', '.join(MODEL_NAMES)}")
    return get_model(scn.model).build(scn)


QUIET_MARGIN = 0.005  # s, integration starts this long before the road first changes


def quiet_until(road, x_start: float, speed: float, duration: float) -> float:
    """Time (s) until which the wheel, resting in static equilibrium, meets only flat road.

    The effective road is exactly zero (height, slope and its derivative) where the cams
    touch only the flat lead-in; the contact point moves at `speed` from `x_start`, so
    until it reaches the first non-flat sample less `QUIET_MARGIN` nothing can happen.
    """
    if speed <= 0:
        return 0.0
    x = np.asarray(road.x)
    busy = (np.asarray(road.w) != 0) | (np.asarray(road.tan_beta) != 0) | (np.asarray(road.dwdx) != 0)
    if not busy.any():
        return 0.0
    t = (float(x[busy].min()) - x_start) / speed - QUIET_MARGIN
    return float(min(max(t, 0.0), duration))


def simulate(scn: Scenario):
    """Run one scenario with its model. Returns `(trace_columns, summary, built)`.

    The first call compiles and runs, the second (cached) only runs: `compile_s` is their
    difference, `run_s` the second. The summary's model-specific part comes from
    `AbstractTyreModel.summary`.
    """
    t0 = time.perf_counter()
    b = build(scn)
    t1 = time.perf_counter()
    jax.block_until_ready(b())
    t2 = time.perf_counter()
    tr = jax.block_until_ready(b())
    t3 = time.perf_counter()
    cols = trace_columns(tr, scn.rig)
    summary = {
        "model": scn.model, "tyre": scn.tyre, "rig": scn.rig, "road": scn.road,
        "road_options": dict(scn.road_options), "speed_kmh": scn.speed_kmh, "load_N": scn.load,
        "duration_s": scn.duration, "sample_rate_hz": scn.sample_rate,
        "ok": bool(tr.ok), "features": trace_features(cols),
        **b.model.summary(b),
        "build_s": t1 - t0, "compile_s": max((t2 - t1) - (t3 - t2), 0.0), "run_s": t3 - t2,
        "real_time_factor": (t3 - t2) / scn.duration,
    }
    return cols, summary, b


def trace_columns(tr, rig_name: str) -> dict:
    cols = {"t_s": tr.t, "x_m": tr.x, "Fx_N": tr.Fx, "Fz_N": tr.Fz, "Fz_road_N": tr.Fz_road}
    if tr.slip_ratio is not None:
        cols["slip_ratio"] = tr.slip_ratio
    if rig_name == "quarter-car":
        cols.update(z_axle_m=tr.z_axle, az_axle_ms2=tr.az_axle, z_body_m=tr.z_body, az_body_ms2=tr.az_body)
    return {k: np.asarray(v) for k, v in cols.items()}


def trace_features(cols: dict) -> dict:
    """Headline numbers of a trace: static load, peaks and their times."""
    t, fx, fz = cols["t_s"], cols["Fx_N"], cols["Fz_N"]
    fz0 = float(fz[0])
    i_min, i_max, j_max = int(np.argmin(fx)), int(np.argmax(fx)), int(np.argmax(fz))
    return {
        "Fz_static_N": fz0, "Fz_max_N": float(fz[j_max]), "t_Fz_max_s": float(t[j_max]),
        "Fz_min_N": float(fz.min()), "Fz_rise_pct": 100.0 * (float(fz[j_max]) - fz0) / abs(fz0) if fz0 else None,
        "Fx_min_N": float(fx[i_min]), "t_Fx_min_s": float(t[i_min]),
        "Fx_max_N": float(fx[i_max]), "t_Fx_max_s": float(t[i_max]),
        "all_finite": bool(np.all(np.isfinite(fx)) and np.all(np.isfinite(fz))),
    }
