r"""The XLA CPU client's thread pool for a single simulation: one thread.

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
