"""`jaxtyre.cpu.one_thread`: JAX's CPU backend started with a one-thread XLA pool, the process's
CPU affinity given back; a no-op once the backend runs (so an in-process CLI call changes nothing)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

_PROBE = r"""
import json, os
before = sorted(os.sched_getaffinity(0))
from jaxtyre.cpu import one_thread
applied = one_thread()
import jax.numpy as jnp
float((jnp.arange(100000.0) ** 2).sum())
names = [open(f"/proc/self/task/{t}/comm").read().strip() for t in os.listdir("/proc/self/task")]
print(json.dumps({"applied": applied, "before": before, "after": sorted(os.sched_getaffinity(0)),
                  "xla_threads": sum("XLAEigen" in n for n in names), "again": one_thread()}))
"""


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="CPU affinity is Linux's")
def test_one_thread_pool_and_the_affinity_given_back():
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    env["JAX_PLATFORMS"] = "cpu"
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["after"] == r["before"], r  # every core usable again
    assert r["again"] is False, r  # the backend runs: nothing more to do
    if len(r["before"]) >= 2:
        assert r["applied"] is True and r["xla_threads"] <= 1, r
    else:
        assert r["applied"] is False, r


# ----------------------------------------------------------------------------- wide vectors

def _cpuinfo(tmp_path, flags):
    p = tmp_path / "cpuinfo"
    p.write_text(f"processor\t: 0\nvendor_id\t: AuthenticAMD\nflags\t\t: {flags}\n\nprocessor\t: 1\n")
    return str(p)


def test_prefer_wide_vectors_rule(tmp_path):
    from jaxtyre.cpu import WIDE_VECTORS_FLAG, prefer_wide_vectors

    wide, narrow = _cpuinfo(tmp_path, "fpu sse2 avx2 avx512f avx512dq"), str(tmp_path / "none")
    env = {"XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    assert prefer_wide_vectors(env, wide) is True
    assert env["XLA_FLAGS"] == "--xla_force_host_platform_device_count=2 " + WIDE_VECTORS_FLAG
    assert prefer_wide_vectors(env, wide) is False  # once only: the width is now set
    env = {}
    assert prefer_wide_vectors(env, wide) is True and env["XLA_FLAGS"] == WIDE_VECTORS_FLAG
    user = {"XLA_FLAGS": "--xla_cpu_prefer_vector_width=256"}  # the user's width is kept
    assert prefer_wide_vectors(user, wide) is False and user["XLA_FLAGS"] == "--xla_cpu_prefer_vector_width=256"
    for info in (_cpuinfo(tmp_path, "fpu sse2 avx2 avx512_vnni"), narrow):  # no avx512f / no cpuinfo
        env = {}
        assert prefer_wide_vectors(env, info) is False and env == {}


def test_vector_width_does_not_change_the_forces():
    """The population compiled at XLA's default width (256 bits) and at 512: the same forces.
    Elementwise IEEE arithmetic does not depend on how many lanes carry it."""
    import jax
    import numpy as np

    import jaxtyre as jt
    from jaxtyre.models.rigid_ring.params import COUPLING_NAMES

    b = jt.build(jt.Scenario(duration=0.12, sample_rate=1000.0))
    k = np.array([0.8, 1.0, 1.25])  # three members: the couplings scaled together
    P = jax.tree_util.tree_map(lambda x: jax.numpy.stack([x] * 3), b.params)
    P = P.replace(**{n: float(getattr(b.params, n)) * k for n in COUPLING_NAMES})
    fv = jax.jit(jax.vmap(b.solver.run, in_axes=(0, None, None)))
    out = {w: fv.lower(P, None, b.road).compile({"xla_cpu_prefer_vector_width": str(w)})(P, None, b.road)
           for w in (256, 512)}
    scale = float(np.max(np.abs(np.asarray(out[256].Fz))))
    assert bool(np.all(np.asarray(out[256].ok)))
    for f in ("Fx", "Fz"):
        np.testing.assert_allclose(np.asarray(getattr(out[512], f)), np.asarray(getattr(out[256], f)),
                                   rtol=0, atol=1e-9 * scale)
