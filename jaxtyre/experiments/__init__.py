"""Experiments that reproduce the seed papers' figures and tables.

`EXPERIMENTS` maps a name (as given to `jaxtyre experiment NAME`) to a function
`run(out_dir) -> summary dict` that computes everything first and then writes its CSV,
PNG and `summary.json` (with `wall_s`) into `out_dir` (which the caller has created).
A new experiment adds a module here and one line in `EXPERIMENTS`.
"""

from __future__ import annotations

from . import paper_reduction
from . import rumble_strips

EXPERIMENTS = {
    "paper-reduction": paper_reduction.run,
    "rumble-strips": rumble_strips.run,
}

__all__ = ["EXPERIMENTS"]
