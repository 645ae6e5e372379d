r"""Which leaves of a population vary from member to member, so that the rest is passed once.

A fit maps each member's coordinates $u$ to a whole `TyreParams`: the free parameters from
$u$, every other leaf the test's own tyre. Under `jax.vmap` the members' pytree comes out with
*every* leaf batched (vmap broadcasts what does not depend on $u$), and the solve then carries
a population-wide copy of each constant (a mass, a radius, a cam length) through every step:
XLA reads each as an array of the batch's length in every fused kernel of the loop. Passed
unbatched (`in_axes=None`), the constant is one scalar. For the ten free couplings of
`make bench`'s population the simulation ran 1.16x faster that way (one process, 2 XLA
devices, population 2048, alternating calls; forces within 1e-9 N, from the order XLA's
fused kernels round in).

`varies(fn, x)` finds the leaves by data flow through `fn`'s jaxpr, not by comparing
values: a leaf is marked as varying when any equation on its path reads the input. The walk
is conservative (a higher-order equation such as a `cond` that reads the input marks all its
outputs), so a leaf it calls constant is constant for every input.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.extend.core import Literal


def varies(fn, x) -> object:
    """A pytree like `fn(x)` of bools: True where the leaf depends on `x` (an array or a
    `jax.ShapeDtypeStruct`; only its shape and dtype are used)."""
    spec = jax.ShapeDtypeStruct(jax.numpy.shape(x), jax.numpy.result_type(x))
    closed, shape = jax.make_jaxpr(fn, return_shape=True)(spec)
    jaxpr = closed.jaxpr
    dep = set(jaxpr.invars)
    for eqn in jaxpr.eqns:
        if any(not isinstance(v, Literal) and v in dep for v in eqn.invars):
            dep.update(eqn.outvars)
    flags = [not isinstance(v, Literal) and v in dep for v in jaxpr.outvars]
    return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(shape), flags)


def in_axes(flags) -> object:
    """`jax.vmap`'s `in_axes` for a population laid out by `flags` (`varies`): 0 where a leaf
    varies, None where it is passed once."""
    return jax.tree_util.tree_map(lambda f: 0 if f else None, flags)


def same_leaf(a, b) -> bool:
    """Whether two leaves hold the same values (False for a traced leaf: not known to be)."""
    if a is b:
        return True
    try:
        return bool(np.array_equal(np.asarray(a), np.asarray(b)))
    except Exception:  # a tracer cannot become a NumPy array
        return False
