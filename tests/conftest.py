"""The suite's process-wide settings.

- The command line's JAX settings (`jaxtyre.cpu.configure`), set before any test imports
  Equinox: in-process CLI calls (`helpers.cli`) set them too, and the suite must not depend on
  which test ran first.
- One XLA compilation cache for the session, in a new temporary folder (removed at exit): the
  many builds of the same scenario across the files compile each program once, and the
  command lines the tests start (`JAXTYRE_CACHE_DIR`, inherited) share it. It starts empty on
  every run, so no result and no run's duration depends on an earlier one.
"""

import atexit
import os
import shutil
import tempfile

import jaxtyre.cpu

jaxtyre.cpu.configure()

_CACHE = tempfile.mkdtemp(prefix="jaxtyre-tests-xla-")
atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)
os.environ["JAXTYRE_CACHE_DIR"] = _CACHE

import jax  # noqa: E402

jax.config.update("jax_compilation_cache_dir", _CACHE)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
