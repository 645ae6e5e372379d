"""`jaxtyre.batching.varies`: which leaves of a member's parameters its coordinates reach."""

import jax
import jax.numpy as jnp
import numpy as np

import jaxtyre as jt
from jaxtyre.batching import in_axes, same_leaf, varies
from jaxtyre.fit import build_for_fit
from jaxtyre.identify import Space
from jaxtyre.models.rigid_ring.ratios import tyre_ratios


def test_varies_follows_the_data_flow():
    def f(u):
        c = jnp.ones(3) * 2.0  # computed, but from constants only
        return {"scaled": 2.0 * u, "same": u, "const": c, "literal": 3.0, "sum": c.sum() + u[0], "cond":
                jax.lax.cond(u[1] > 0, lambda: 1.0, lambda: 2.0)}

    got = varies(f, jnp.zeros(4))
    assert got == {"scaled": True, "same": True, "const": False, "literal": False, "sum": True, "cond": True}
    assert in_axes(got) == {"scaled": 0, "same": 0, "const": None, "literal": None, "sum": 0, "cond": 0}


def test_free_springs_vary_and_the_tyre_stays():
    b = jt.build(jt.Scenario(duration=0.2))
    space = Space.make(b.params, ("k_vr", "c_vr"), bounds_of=b.model.default_bounds)
    flags = varies(lambda u: space.to_params(u, b.params), jnp.zeros(space.dim))
    moving = {n for n, f in zip(jt.PARAM_NAMES, (getattr(flags, n) for n in jt.PARAM_NAMES)) if f}
    assert moving == {"k_vr", "c_vr"}


def test_free_geometry_moves_the_cams_and_contact_length():
    """With the geometry ratios free, the cams and the contact half length are rebuilt from them at
    the test's load (`rigid_ring_ratios.apply_ratios`): those leaves vary too, the masses do not."""
    free = ("k_vr", "ellips_length")
    b = build_for_fit(jt.Scenario(duration=0.2), free)
    geometry = dict((n, (lo, hi)) for n, lo, hi in b.model.geometry)
    space = Space.make(b.params, free, geometry, check=b.model.check_free, bounds_of=b.model.default_bounds,
                       ratios=tyre_ratios(b.scenario, b.params))
    flags = varies(lambda u: space.to_params(u, b.params, b.scenario.load), jnp.zeros(space.dim))
    # the leaves a change of the coordinates actually moves (a finite difference) are all marked
    u0 = space.from_params(b.params)
    p0 = space.to_params(jnp.asarray(u0), b.params, b.scenario.load)
    for k in range(space.dim):
        p1 = space.to_params(jnp.asarray(u0).at[k].add(0.1), b.params, b.scenario.load)
        for n in jt.PARAM_NAMES:
            if not same_leaf(getattr(p0, n), getattr(p1, n)):
                assert getattr(flags, n), n
    assert flags.a_half and flags.k_vr
    assert not flags.m_rim and not flags.m_ring and not flags.mu
    assert not same_leaf(jnp.zeros(2), np.ones(2)) and same_leaf(np.ones(2), jnp.ones(2))
