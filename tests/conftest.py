"""The suite's process runs with the command line's JAX settings (`jaxtyre.cpu.configure`), set
before any test imports Equinox: in-process CLI calls (`helpers.cli`) set them too, and the
suite must not depend on which test ran first."""

import jaxtyre.cpu

jaxtyre.cpu.configure()
