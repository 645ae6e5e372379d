r"""A batch split over the JAX devices: one 1-D mesh along the batch's leading axis, written once.

Every batched solve (a fit's population, `identify.population_evaluator`; the flexible ring's
`FlexBatch`, `models.flexring.batch.split_run`; the experiments' batches) splits its members
the same way:

- `devices_for(n)`: the most devices (of this process) that split `n` members evenly;
- `mesh_shardings(devices, axis)`: on a 1-D `Mesh` of `devices` with the named axis, the
  sharding that splits a leaf's leading axis over them, and the one that replicates a leaf;
- `shard_batch(tree)`: the batch padded to a multiple of the device count (repeating its last
  member) and placed split over every device; `unshard(tree, n)` is its inverse (the first
  `n` members, as NumPy).

A member's result does not depend on the device it runs on: the pad only fills the last
device's share, and `unshard` drops it. On a CPU, `jax.config.update("jax_num_cpu_devices", n)`
before JAX starts gives n devices (the CLI's `--cpu-devices`).
"""

from __future__ import annotations

import math

import jax
import numpy as np

__all__ = ["devices_for", "mesh_shardings", "pad_batch", "padded_size", "shard_batch", "unshard"]


def devices_for(n: int, devices=None) -> list:
    """The most of `devices` (default: this process's JAX devices) that split `n` members evenly."""
    devices = jax.devices() if devices is None else list(devices)
    k = max(d for d in range(1, len(devices) + 1) if n % d == 0)
    return devices[:k]


def mesh_shardings(devices, axis: str):
    """`(split, replicated)`: `NamedSharding`s on a 1-D `Mesh` of `devices` along `axis`: the first
    splits a leaf's leading axis over the devices, the second puts a whole copy on each."""
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    mesh = Mesh(np.array(devices), (axis,))
    return NamedSharding(mesh, PartitionSpec(axis)), NamedSharding(mesh, PartitionSpec())


def padded_size(n: int, k: int | None = None) -> int:
    """`n` rounded up to a multiple of `k` (default: the JAX device count)."""
    k = len(jax.devices()) if k is None else int(k)
    return int(math.ceil(n / k) * k)


def pad_batch(tree, n: int):
    """`tree`'s leaves (members along the leading axis) with their last member repeated up to `n`
    members; a NumPy leaf stays NumPy, any other becomes a JAX array."""
    def pad(x):
        m = np.shape(x)[0]
        if m == n:
            return x
        if m > n:
            raise ValueError(f"pad_batch: {m} members are more than {n}")
        if isinstance(x, np.ndarray):
            return np.concatenate([x, np.repeat(x[-1:], n - m, axis=0)])
        import jax.numpy as jnp

        return jnp.concatenate([x, jnp.repeat(x[-1:], n - m, axis=0)])

    return jax.tree_util.tree_map(pad, tree)


def shard_batch(tree, axis: str = "members"):
    """`(placed, n)`: `tree` (every leaf with the members along its leading axis, `n` of them) padded to
    a multiple of the device count (`pad_batch`) and split over every device along `axis`
    (`mesh_shardings`); with one device, `tree` unchanged. `unshard(result, n)` undoes the pad."""
    leaves = jax.tree_util.tree_leaves(tree)
    n = int(np.shape(leaves[0])[0])
    devices = jax.devices()
    if len(devices) == 1:
        return tree, n
    split, _ = mesh_shardings(devices, axis)
    return jax.device_put(pad_batch(tree, padded_size(n, len(devices))), split), n


def unshard(tree, n: int):
    """The first `n` members of every leaf of `tree`, as NumPy arrays (the inverse of `shard_batch`)."""
    return jax.tree_util.tree_map(lambda x: np.asarray(x)[:n], tree)
