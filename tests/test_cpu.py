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
