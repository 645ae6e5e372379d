"""The enveloping cams inside the solve (`jaxtyre.models.rigid_ring.geometry`).

Independent checks: the windowed effective road against the full-profile envelope built
once (`road.envelope`, itself checked against the seed's basic curve in test_road.py);
autodiff derivatives with respect to each cam parameter against central differences of
separate solves; a fit that frees a cam lowers the loss on data made with another cam.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

import jaxtyre as jt
from jaxtyre.models.rigid_ring.equations import RRT10
from jaxtyre.models.rigid_ring.geometry import GEOMETRY_NAMES, default_bounds, effective_road
from jaxtyre.models.rigid_ring.model import RigidRingModel

SCN = jt.Scenario(duration=0.3, sample_rate=1000.0)


@pytest.fixture(scope="module")
def pair():
    b0 = jt.build(SCN)
    bounds = {n: default_bounds(n, b0.params) for n in GEOMETRY_NAMES}
    return b0, RigidRingModel(RRT10).build(SCN, geometry=bounds)


def test_window_road_equals_the_full_envelope(pair):
    b0, bg = pair
    p = b0.params
    e = effective_road(bg.profile, bg.solver.window, p.a_e, p.b_e, p.c_e, p.l_s)
    for name in ("w", "tan_beta", "dwdx"):
        # the window takes the max over the profile's runs (road.envelope.CamRuns): the same terms, to rounding
        assert float(jnp.max(jnp.abs(getattr(e, name) - getattr(b0.road, name)))) < 1e-12, name
    assert bg.solver.window.i1 - bg.solver.window.i0 < b0.road.w.shape[0]  # a window, not the whole road
    tr0, tr = b0(), bg()
    assert float(jnp.max(jnp.abs(tr.Fz - tr0.Fz))) < 1e-6 * 5778.0  # only the lead-in's integration differs


def test_cam_derivatives_against_central_differences(pair):
    _, bg = pair
    p = bg.params
    J = jt.jacobian(bg, list(GEOMETRY_NAMES))
    i = J.features.index("Fz_max")
    h = 1e-4
    for j, n in enumerate(GEOMETRY_NAMES):
        v = float(getattr(p, n))
        up = float(bg(p.replace(**{n: v * math.exp(h)})).Fz.max())
        dn = float(bg(p.replace(**{n: v * math.exp(-h)})).Fz.max())
        fd = (up - dn) / (2 * h)
        assert abs(fd) > 10.0, (n, fd)  # every cam parameter moves the peak
        assert J.matrix[i, j] == pytest.approx(fd, rel=1e-4), n


def test_a_fit_that_frees_the_cam_spacing_lowers_the_loss(pair):
    _, bg = pair
    truth = bg.params.replace(l_s=2.0 * float(bg.params.l_s))  # the review's measured better spacing is 2x
    tr = bg(truth)
    m = jt.Measurement(np.asarray(tr.t), np.asarray(tr.Fx), np.asarray(tr.Fz), name="wide cams")
    b0 = jt.build(SCN)
    res = jt.fit(b0, [m], free=["l_s"], population=6, generations=3, refine_steps=0, seed=0)
    assert res.loss < 0.5 * res.loss_initial
    assert abs(math.log(float(res.params.l_s) / float(truth.l_s))) < math.log(2.0)


@pytest.mark.parametrize("bounds, word", [
    ({"c_e": (0.9, 3.0)}, "order must be > 1"),
    ({"a_e": (0.1, 5.0)}, "unloaded radii"),
    ({"l_s": (0.05, 2.0)}, "diameter"),
    ({"k_x": (1.0, 1e8)}, "not a cam parameter"),
])
def test_bounds_outside_the_physical_range(bounds, word):
    with pytest.raises(ValueError, match=word):
        RigidRingModel(RRT10).build(SCN, geometry=bounds)
