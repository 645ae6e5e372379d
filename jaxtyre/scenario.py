"""A test scenario: tyre + model + rig + road + speed + load, validated and built once.

The record every model builds from (`jaxtyre.models.build`), and the checks all models share
(`check_common`); each raises `ValueError` (one line naming the value and the rule) on bad input.
What a model makes of it (parameters, road, step) is the model's own (`jaxtyre.models`).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Optional

from .constants import kmh_to_ms
from .rigs import RIG_NAMES, Drive
from .trace import DEFAULT_SAMPLE_RATE

ROAD_NAMES = ("cleat", "step", "bump", "rumble", "flat")
#: road option -> the builder keyword it sets, per road
ROAD_OPTIONS = {
    "cleat": ("height", "length", "bevel"),
    "step": ("height",),
    "bump": ("height", "length"),
    "rumble": ("depth", "width", "period", "count"),
    "flat": (),
}

MAX_STEPS = 5_000_000  # integration steps in one run (--duration / --dt)
MAX_SAMPLES = 1_000_000  # output samples in one run (--duration * --sample-rate)
MAX_ROAD_SAMPLES = 20_000_000  # road grid samples (as road.profiles.MAX_SAMPLES)
SPEED_RANGE_FACTOR = 4.0  # a built test runs at up to this many times its speed (road length)
#: The model options a `Scenario` carries, with their defaults: each model names the ones it reads
#: (`AbstractTyreModel.options`); `check_common` refuses any other set away from its default.
MODEL_OPTIONS = {"segments": 100, "blocks": 5, "contact": "cams"}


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
        return kmh_to_ms(self.speed_kmh)

    def drive(self):
        """The rig's [`jaxtyre.rigs.Drive`][]: a torque or a slip-ratio step, or None (free rolling)."""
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


def check_samples(scn: "Scenario") -> int:
    """The number of output samples (as `simulate.sample_times`), checked: 2 .. `MAX_SAMPLES`."""
    n = scn.duration * scn.sample_rate  # a float: inf for absurd rates, never an OverflowError
    count = int(round(n)) + 1 if n < 1e18 else None
    if count is None or not 2 <= count <= MAX_SAMPLES:
        got = f"{count}" if count is not None else f"about {n:.3g}" if math.isfinite(n) else "more than 1e308"
        raise ValueError(f"sample_rate = {scn.sample_rate:g} Hz over duration {scn.duration:g} s gives "
                         f"{got} output samples; it must give 2 .. {MAX_SAMPLES}")
    return count


def check_common(scn: Scenario, options: tuple = ()) -> None:
    """The checks every model shares: rig name, speed, load, duration, sample rate, drive; and that
    no model option (`MODEL_OPTIONS`) other than the model's own `options` is set."""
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
    for name, default in MODEL_OPTIONS.items():
        v = getattr(scn, name)
        if name not in options and v != default:
            takes = ", ".join(options) if options else "none"
            raise ValueError(f"{name} = {v!r} does not apply to model = {scn.model!r} (its options: {takes})")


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


