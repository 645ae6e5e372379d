"""The area contact (`jaxtyre.models.rigid_ring.area_contact`, `--contact area`): independent facts only.

The flat-road table against the circle segment's closed form; a flat road (at any level) gives
w = its height, slope 0; a step's effective road is monotone and bounded by the step and reaches
it; the gradients against central differences; the command line's bad value.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxtyre import road
from jaxtyre.models.rigid_ring.area_contact import area_contact, flat_table, half_window

R, A_HALF = 0.33909, 0.079  # m: frey_ps2's unloaded radius and contact half length (about)
K = half_window(R, 0.0093 + 0.0105, 0.0005)  # one window for every road here (one compilation)


def segment_area(r, d):
    """The circle segment of radius r cut off at depth d (m^2), written out here."""
    return r**2 * math.acos((r - d) / r) - (r - d) * math.sqrt(2 * r * d - d * d)


def test_flat_table_is_the_circle_segment():
    dx = 0.0005
    d_max = 0.03
    K = half_window(R, d_max, dx)
    t = flat_table(R, dx, K, d_max)
    d, area = np.asarray(t.d), np.asarray(t.area)
    assert np.all(np.diff(area) > 0)  # strictly increasing: invertible
    eps = 1e-4
    for want in (0.002, 0.005, 0.0093, 0.015, 0.025):
        i = int(np.argmin(np.abs(d - want)))  # a table node: no interpolation
        depth, a = float(d[i]), float(area[i])
        exact = segment_area(R, depth)
        # the softplus adds (pi^2/6) eps^2 / slope at each edge (slope u/sqrt(R^2 - u^2) of the circle
        # at the chord's end u); the 0.5 mm rectangle rule is far below that
        u = math.sqrt(2 * R * depth - depth**2)
        edge = 2 * (math.pi**2 / 6) * eps**2 * math.sqrt(R * R - u * u) / u
        assert abs(a - exact - edge) < 0.1 * edge + 1e-9 * exact, (depth, a, exact, edge)
        assert abs(a - exact) / exact < 4e-3
    # the inverse: the closed form's area gives back its depth to 20 um
    for depth in (0.004, 0.0093, 0.02):
        assert abs(float(t.penetration(segment_area(R, depth))) - depth) < 2e-5


@pytest.mark.parametrize("level", [0.0, 0.0375])
def test_flat_road_is_its_own_height_and_level(level):
    p = road.flat(margin=0.5)
    p = road.Profile(p.x0, p.dx, np.full(p.z.shape, level), p.x_ref)
    t = area_contact(p, R, A_HALF, max_half_window=K)
    assert np.all(np.asarray(t.w) == level)  # exactly, as the cams give it
    assert np.all(np.asarray(t.tan_beta) == 0.0)
    assert np.all(np.asarray(t.dwdx) == 0.0)


def test_step_is_monotone_bounded_and_reaches_the_step():
    h = 0.01
    p = road.step(h, margin=0.5)
    t = area_contact(p, R, A_HALF, max_half_window=K)
    x, w, tb = np.asarray(p.x), np.asarray(t.w), np.asarray(t.tan_beta)
    assert np.all(np.diff(w) >= -1e-12)
    assert w.min() >= -1e-12 and w.max() <= h + 1e-12
    assert abs(w[0]) < 1e-12 and abs(w[-1] - h) < 1e-9
    # the circle (chord 2 a_half on the flat road) first feels the step's top edge where its sag is
    # d_ref + h: before that the road is flat under it, after the whole circle has passed it is the top
    d_ref = A_HALF**2 / (R + math.sqrt(R * R - A_HALF**2))
    reach = math.sqrt(2 * R * (d_ref + h) - (d_ref + h) ** 2)
    assert np.all(w[x < -reach - 0.01] == 0.0)
    assert np.all(np.abs(w[x > reach + 0.01] - h) < 1e-9)
    assert np.all(tb >= -1e-12) and tb.max() > 0.01  # the road rises: the normal leans back


def test_gradients_against_central_differences():
    p = road.cleat(margin=0.2)
    z0 = jnp.asarray(p.z)
    hr = float(np.ptp(np.asarray(z0)))
    j = int(np.argmin(np.abs(np.asarray(p.x) + 0.05)))  # 50 mm before the cleat's centre
    k_sample = int(np.argmin(np.abs(np.asarray(p.x) + 0.005)))  # a sample on the cleat

    def f(theta):  # w and tan beta at one contact point, for radius, smoothing scale and one height
        z = z0.at[k_sample].add(theta[2])
        pr = road.Profile(p.x0, p.dx, z, p.x_ref)
        t = area_contact(pr, theta[0], A_HALF, theta[1], max_half_window=K, height_range=1.01 * hr)
        return jnp.stack([t.w[j], t.tan_beta[j]])

    theta0 = jnp.array([R, 1e-4, 0.0])
    f = jax.jit(f)
    jac = np.asarray(jax.jit(jax.jacfwd(f))(theta0))  # forward mode: three inputs (reverse: the experiment)
    for i, h in enumerate((1e-5, 1e-6, 1e-5)):
        e = jnp.zeros(3).at[i].set(h)
        cd = (np.asarray(f(theta0 + e)) - np.asarray(f(theta0 - e))) / (2 * h)
        scale = np.maximum(np.abs(jac[:, i]), 1e-9)
        assert np.all(np.abs(cd - jac[:, i]) / scale < 1e-4), (i, cd, jac[:, i])
    assert jac[0, 2] > 0  # raising a sample under the circle raises w
    assert jac[0, 0] != 0.0 and jac[0, 1] != 0.0


def test_cli_bad_contact_exits_2_with_one_line(tmp_path):
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    r = subprocess.run([sys.executable, "-m", "jaxtyre.cli", "simulate", "--contact", "volume", "--out",
                        str(tmp_path / "o")], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--contact 'volume'" in lines[0] and "cams, area" in lines[0], r.stderr
    assert not (tmp_path / "o").exists()
