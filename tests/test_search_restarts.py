"""The population search's design start and restarts (`identify.search`), on cheap test functions.

Independent checks: the design generations are Latin hypercubes over the design coordinates
(each of the N strata of every such coordinate holds one member) with the others at the
start; a multimodal function whose basin the plain strategy misses from the start is found
with the design; a run resumed from its checkpoint after a restart ends exactly where the
uninterrupted run does.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxtyre.identify import search


def _recorder(f):
    seen = []

    def evaluate(u):
        seen.append(np.asarray(u))
        return f(u)

    return evaluate, seen


def test_design_generations_are_latin_hypercubes_over_their_coordinates():
    u0 = np.array([0.3, 0.6, 0.5])
    evaluate, seen = _recorder(lambda u: jnp.sum((u - 0.5) ** 2, axis=1))
    search(evaluate, u0, population=16, generations=3, seed=1, design=2, design_dims=(0, 2), progress=False)
    for u in seen[:2]:
        for d in (0, 2):
            assert sorted(np.floor(u[:, d] * 16).astype(int)) == list(range(16))
        assert np.all(u[:, 1] == 0.6)  # not a design coordinate: at the start


def _two_basins(u):
    """A shallow basin at the start (0.2) and the deep one at 0.85 along the first coordinate."""
    x = u[:, 0]
    return jnp.minimum(0.5 + 10 * (x - 0.2) ** 2, 40 * (x - 0.85) ** 2) + jnp.sum((u[:, 1:] - 0.5) ** 2, axis=1)


def test_the_design_finds_the_far_basin_the_plain_strategy_misses():
    u0 = np.array([0.2, 0.5])
    plain = search(_two_basins, u0, population=8, generations=12, seed=0, std0=0.02, progress=False)
    designed = search(_two_basins, u0, population=8, generations=12, seed=0, std0=0.02, design=1,
                      design_dims=(0,), progress=False)
    assert plain.best_loss > 0.4  # stuck in the shallow basin
    assert designed.best_loss < 0.05 and abs(designed.best_u[0] - 0.85) < 0.05


def test_resume_after_a_restart_ends_as_the_uninterrupted_run(tmp_path):
    u0 = np.array([0.2, 0.5, 0.5])
    kw = dict(population=8, seed=3, std0=0.05, stall=2, stall_tol=0.5, progress=False)  # restarts often
    full = search(_two_basins, u0, generations=10, checkpoint=str(tmp_path / "a.npz"), **kw)
    ck = str(tmp_path / "b.npz")
    search(_two_basins, u0, generations=5, checkpoint=ck, meta={"g": 10}, **kw)
    resumed = search(_two_basins, u0, generations=10, checkpoint=ck, resume=True, meta={"g": 10}, **kw)
    assert resumed.best_loss == full.best_loss
    np.testing.assert_array_equal(resumed.best_u, full.best_u)
