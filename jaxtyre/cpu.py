r"""The process's JAX settings, made explicit: `configure()`, one thread for a single simulation,
512-bit vectors where the CPU has them.

Importing `jaxtyre` changes no environment variable and no XLA flag (it only switches JAX to
float64). `configure()` is what the command line, the benchmarks and the experiments call
first; a notebook or script may call it too, before its first simulation:

- `EQX_ON_ERROR=nan` (unless set): Equinox's runtime checks become NaN instead of raising
  through a host callback. JAX refuses to put a program with host callbacks in the persistent
  compilation cache, so without it every process compiles afresh; a failure then shows up
  as a non-finite (hence rejected, `Trace.ok` False) trace.
- on an AVX-512 CPU, 512-bit XLA vectors (`prefer_wide_vectors`, below): a vmapped
  population (a fit) runs 1.2-1.4x faster, with bitwise the same forces.

Both must come before the backend starts (the vectors) and before Equinox is imported (its
error mode is read then; `configure` sets Equinox's setting too when it already was).

## Wide vectors

`prefer_wide_vectors()` (run by `configure()`) asks XLA's CPU code generator for
512-bit vectors (`--xla_cpu_prefer_vector_width=512` in `XLA_FLAGS`; XLA's default is 256)
on a CPU with AVX-512 (`avx512f` in `/proc/cpuinfo`). A vmapped population is elementwise
arithmetic over the members, and each step's ~50 XLA kernels then take half the loop
iterations. On this project's 2-core AMD EPYC (AVX-512), the population of cleat runs
(`make bench`'s test, one XLA device per core) ran 1.17x faster at 256 members, 1.35x at
1024 and 1.37x at 2048 (medians of 8 pairs), compiled in the same time and gave bitwise the
same forces (`benchmarks/vector_width.py`, both widths compiled in one process and called in
turn; `docs/results/vector_width.json`). It must be in `XLA_FLAGS` before JAX's CPU backend starts;
a width the user already set there is kept (`--xla_cpu_prefer_vector_width=256` restores
XLA's default).

## One thread for a single simulation

A single simulation (one scenario, not a vmapped population) is a loop of about a hundred
tiny XLA kernels a step (the flexible ring's 83), bound by their latency. JAX's CPU client
runs them on a pool of one thread per core, and both pool threads take part in a single run
(both busy throughout, measured in `/proc/self/task`); on the 2-core machine this project is
measured on, every second process then ran at half speed (bimodal from process to process:
the rigid ring's cleat run 15 or 31 ms, the flexible ring's real-time factor 0.30 or 0.50-0.69),
while a client with one thread ran every process at the fast figure (14 ms, 0.27-0.29;
`docs/flexring_batch.md`, round four).

JAX sizes that pool from the process's CPU affinity when its backend starts, and offers no
option for it, so `one_thread()` narrows the affinity to one core while the backend starts
and then gives every thread of the process the caller's affinity from before. Populations
want the opposite (one XLA CPU device per core, `fit.default_cpu_devices`), so only
`jaxtyre simulate` calls it, and only as the process's entry point.
"""

from __future__ import annotations

import os

#: the XLA flag `prefer_wide_vectors` adds
WIDE_VECTORS_FLAG = "--xla_cpu_prefer_vector_width=512"


def has_avx512(cpuinfo: str = "/proc/cpuinfo") -> bool:
    """Whether the CPU has AVX-512 (Linux: the `avx512f` flag; False where it cannot be read)."""
    try:
        with open(cpuinfo) as fh:
            for line in fh:
                if line.startswith("flags"):
                    return "avx512f" in line.split()
    except OSError:
        pass
    return False


def prefer_wide_vectors(environ=os.environ, cpuinfo: str = "/proc/cpuinfo") -> bool:
    """Add `WIDE_VECTORS_FLAG` to `XLA_FLAGS` on an AVX-512 CPU (see the module docstring);
    True if it did. Leaves `XLA_FLAGS` alone when it already sets a vector width. Takes
    effect only if JAX's CPU backend has not started yet (`import jaxtyre` calls it first)."""
    flags = environ.get("XLA_FLAGS", "")
    if "xla_cpu_prefer_vector_width" in flags or not has_avx512(cpuinfo):
        return False
    environ["XLA_FLAGS"] = (flags + " " + WIDE_VECTORS_FLAG).strip()
    return True


def configure(environ=os.environ) -> dict:
    """Set the process up as the command line does (see the module docstring): `EQX_ON_ERROR=nan`
    unless set, and 512-bit XLA vectors on an AVX-512 CPU unless `XLA_FLAGS` sets a width.

    Returns what holds afterwards: `{"eqx_on_error": mode, "wide_vectors": bool, "backend_started":
    bool}` (the vectors take effect only if JAX's backend had not started yet)."""
    import sys

    environ.setdefault("EQX_ON_ERROR", "nan")
    mode = environ["EQX_ON_ERROR"]
    if "equinox" in sys.modules:  # read at Equinox's import: set its copies too
        for name in ("equinox._config", "equinox._errors"):
            mod = sys.modules.get(name)
            if mod is not None and hasattr(mod, "EQX_ON_ERROR"):
                mod.EQX_ON_ERROR = mode
    started = False
    try:
        from jax._src import xla_bridge

        started = bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):
        pass
    if not started:
        prefer_wide_vectors(environ)
    return {"eqx_on_error": mode, "wide_vectors": WIDE_VECTORS_FLAG in environ.get("XLA_FLAGS", ""),
            "backend_started": started}


def one_thread() -> bool:
    """Start JAX's CPU backend with a one-thread pool; True if it did.

    Does nothing (False) when JAX's backends have already started, where CPU affinity is not
    available (not Linux) or the process may use one core only anyway.
    """
    try:
        from jax._src import xla_bridge

        if xla_bridge.backends_are_initialized():
            return False
        before = os.sched_getaffinity(0)
    except (AttributeError, ImportError, OSError):
        return False
    if len(before) < 2:
        return False
    import jax

    os.sched_setaffinity(0, {min(before)})
    try:
        jax.devices()  # the backend starts here, its pool sized by the affinity
    finally:
        os.sched_setaffinity(0, before)  # this thread first, whatever the others do
        try:
            tids = os.listdir("/proc/self/task")
        except OSError:
            tids = []
        for tid in tids:  # the threads started meanwhile (the pool's) inherited the one core
            try:
                os.sched_setaffinity(int(tid), before)
            except (OSError, ValueError):  # a thread that has ended meanwhile
                pass
    return True
