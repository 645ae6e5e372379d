"""The road a rigid-ring test runs on: the profile built for the speed range, the cams' effective road, the quiet lead-in."""

from __future__ import annotations

import math
import os
from typing import Optional

import numpy as np

from ... import road as roads
from ...constants import kmh_to_ms, ms_to_kmh
from ...io.crg import read_crg
from ...io.rdf import read_rdf
from ...road.drum import check_radius, on_drum
from ...road.envelope import envelope
from ...scenario import MAX_ROAD_SAMPLES, ROAD_NAMES, ROAD_OPTIONS, Scenario
from .params import TyreParams


def speed_range(scn: Scenario, p: TyreParams, profile_end: Optional[float] = None,
                x_start: Optional[float] = None) -> tuple[float, float]:
    """(slowest, fastest) speed (km/h) the built test serves: `Scenario.speed_range_kmh`, the
    default's top lowered to what the road can hold (a built-in road's sample limit; a road
    file's end, given as `profile_end` with the wheel's `x_start`)."""
    lo, hi = scn.speed_range_kmh
    if profile_end is not None:
        fits = ms_to_kmh(profile_end - x_start) / scn.duration
    else:
        t_obs = scn.duration / 2 if scn.t_obstacle is None else scn.t_obstacle
        reach = float(p.a_e) + float(p.l_s) + 0.05
        fits = ms_to_kmh(MAX_ROAD_SAMPLES * roads.DEFAULT_DX / 2.0 - reach) / max(t_obs, scn.duration - t_obs, 1e-12)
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
                 kmh_to_ms(speed_range(scn, p)[1]) * max(t_obs, scn.duration - t_obs))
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

                profile = read_crg(scn.road, 0.0 if scn.crg_v is None else scn.crg_v)
            elif ext == ".rdf":  # a PLANK or FLAT road is built as long as the fastest speed of the range needs

                profile = read_rdf(scn.road, kmh_to_ms(scn.speed_range_kmh[1]) * scn.duration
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
    from .roads import drum_envelope

    radius = check_radius(scn.drum_radius, float(p.r_free)) if scn.rig == "drum" else None
    eff = drum_envelope(profile, p, radius)
    return profile, eff, x_start, z_start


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


def drum_envelope(profile, p, radius):
    """The rigid ring's effective road of `profile` on a drum of `radius` (m; None or inf: the flat
    road, `road.envelope` exactly): the cams of `on_drum(p, radius)` with the drum's sag."""
    if radius is None or math.isinf(radius):
        return envelope(profile, p.a_e, p.b_e, p.c_e, p.l_s)
    q = on_drum(p, float(radius))
    return envelope(profile, q.a_e, q.b_e, q.c_e, float(q.l_s), drum_radius=float(radius))
