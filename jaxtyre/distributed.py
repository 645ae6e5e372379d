"""Several processes, one fit: `jax.distributed` set up from flags, the environment or SLURM.

`initialize(coordinator, num_processes, process_id)` must run before JAX's backend starts
(before any JAX computation). Each argument left `None` is read from the environment:

| argument | environment | SLURM (when none of the three is given anywhere) |
|---|---|---|
| `coordinator` (`HOST:PORT` of process 0) | `JAXTYRE_COORDINATOR` | the step's first node (JAX's own SLURM detection) |
| `num_processes` | `JAXTYRE_NUM_PROCESSES` | `SLURM_NTASKS` |
| `process_id` (0 .. N-1) | `JAXTYRE_PROCESS_ID` | `SLURM_PROCID` |

SLURM counts only inside a job step of more than one task (`srun`: `SLURM_STEP_NODELIST`,
`SLURM_PROCID` and `SLURM_NTASKS` > 1); a batch script outside `srun` stays one process.
With one process (nothing given) nothing happens and every helper below is a no-op.
On CPUs the collectives go through gloo (`jax_cpu_collectives_implementation`).

The helpers give every process the same numbers: `broadcast` sends process 0's arrays to
all, `share_bytes` a file's bytes (a checkpoint read on process 0 only, so the processes
need no shared file system), `agree(code)` process 0's exit status (and is a barrier).
Only process 0 writes files (`is_main()`).
"""

from __future__ import annotations

import json
import os
from typing import Callable, Optional

import numpy as np

ENV_COORDINATOR = "JAXTYRE_COORDINATOR"
ENV_NUM_PROCESSES = "JAXTYRE_NUM_PROCESSES"
ENV_PROCESS_ID = "JAXTYRE_PROCESS_ID"


def _int(name: str, value, lo: int) -> int:
    try:
        v = int(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} must be an integer >= {lo}") from None
    if v < lo:
        raise ValueError(f"{name} = {v} must be an integer >= {lo}")
    return v


def slurm_step() -> bool:
    """Inside an `srun` step of more than one task."""
    env = os.environ
    if not all(k in env for k in ("SLURM_STEP_NODELIST", "SLURM_PROCID", "SLURM_NTASKS", "SLURM_JOB_ID")):
        return False
    try:
        return int(env["SLURM_NTASKS"]) > 1
    except ValueError:
        return False


def settings(coordinator: Optional[str] = None, num_processes=None, process_id=None) -> Optional[dict]:
    """The resolved settings: `None` (one process), `{"slurm": True}` (JAX detects them), or
    `{"coordinator", "num_processes", "process_id"}`. Raises `ValueError` naming the flag."""
    env = os.environ
    coordinator = coordinator if coordinator is not None else env.get(ENV_COORDINATOR) or None
    num_processes = num_processes if num_processes is not None else env.get(ENV_NUM_PROCESSES) or None
    process_id = process_id if process_id is not None else env.get(ENV_PROCESS_ID) or None
    if coordinator is None and num_processes is None and process_id is None:
        return {"slurm": True} if slurm_step() else None
    n = _int("--num-processes", num_processes, 1) if num_processes is not None else None
    if n is None:
        raise ValueError(f"--num-processes (or {ENV_NUM_PROCESSES}) is needed with --coordinator/--process-id")
    if n == 1:
        if process_id is not None and _int("--process-id", process_id, 0) != 0:
            raise ValueError(f"--process-id = {process_id} must be < --num-processes = 1")
        return None
    if coordinator is None:
        raise ValueError(f"--coordinator HOST:PORT (or {ENV_COORDINATOR}) is needed with --num-processes {n}")
    host, sep, port = str(coordinator).rpartition(":")
    if not (sep and host and port.isdigit() and 0 < int(port) < 65536):
        raise ValueError(f"--coordinator = {coordinator!r} must be HOST:PORT (port 1 .. 65535)")
    if process_id is None:
        raise ValueError(f"--process-id (or {ENV_PROCESS_ID}) is needed with --num-processes {n}")
    i = _int("--process-id", process_id, 0)
    if i >= n:
        raise ValueError(f"--process-id = {i} must be < --num-processes = {n}")
    return {"coordinator": str(coordinator), "num_processes": n, "process_id": i}


def initialize(coordinator: Optional[str] = None, num_processes=None, process_id=None,
               timeout_s: int = 300) -> bool:
    """Join the processes (see the module docstring); True if there are several.

    Must come before JAX's backend starts; with one process it does nothing."""
    import jax

    s = settings(coordinator, num_processes, process_id)
    if s is None:
        return False
    from jax._src import xla_bridge

    if xla_bridge.backends_are_initialized():
        raise RuntimeError("jaxtyre.distributed.initialize must run before any JAX computation")
    try:
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    except Exception as e:  # a jaxlib without gloo: say so, do not go on with a silent single process
        raise ValueError(f"--num-processes {s.get('num_processes', '(SLURM)')}: this jaxlib has no gloo CPU "
                         f"collectives ({e})") from None
    if s.get("slurm"):
        jax.distributed.initialize(initialization_timeout=timeout_s)
    else:
        jax.distributed.initialize(coordinator_address=s["coordinator"], num_processes=s["num_processes"],
                                   process_id=s["process_id"], initialization_timeout=timeout_s)
    return True


def process_count() -> int:
    import jax

    return jax.process_count()


def is_main() -> bool:
    """Process 0 (or the only one): the one that writes files."""
    import jax

    return jax.process_index() == 0


def broadcast(tree):
    """Process 0's arrays on every process (NumPy out; bitwise, except -0.0 becomes 0.0)."""
    if process_count() == 1:
        return tree
    from jax.experimental import multihost_utils

    return multihost_utils.broadcast_one_to_all(tree)


def share_bytes(data: Optional[bytes]) -> Optional[bytes]:
    """Process 0's `data` (bytes or None) on every process."""
    if process_count() == 1:
        return data
    n = int(broadcast(np.asarray(-1 if data is None else len(data), dtype=np.int64)))
    if n < 0:
        return None
    buf = np.frombuffer(data, dtype=np.uint8) if is_main() else np.zeros(n, dtype=np.uint8)
    return bytes(np.asarray(broadcast(buf), dtype=np.uint8))


def agree(code: int) -> int:
    """Process 0's `code` on every process; every process waits here for process 0."""
    if process_count() == 1:
        return code
    return int(broadcast(np.asarray(code, dtype=np.int32)))


def on_main(fn: Callable):
    """`fn()` on process 0 only (its result there, None elsewhere); a `ValueError` or
    `OSError` it raises is raised on every process (elsewhere as `ValueError` or
    `jaxtyre.io.results.OutputError` with the same text), so no process waits for ever."""
    if process_count() == 1:
        return fn()
    err, out = None, None
    if is_main():
        try:
            out = fn()
        except (ValueError, OSError) as e:
            err = e
    info = None if err is None else json.dumps([isinstance(err, OSError), getattr(err, "errno", None),
                                                getattr(err, "strerror", None) or str(err), str(err)])
    info = share_bytes(None if info is None else info.encode())
    if err is not None:
        raise err
    if info is not None:
        is_os, no, strerror, text = json.loads(info.decode())
        if is_os:
            from .io.results import OutputError

            raise OutputError(no, f"{strerror} (on process 0)")
        raise ValueError(f"{text} (on process 0)")
    return out
