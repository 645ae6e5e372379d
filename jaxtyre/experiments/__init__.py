"""Experiments that reproduce the seed papers' figures and tables.

`EXPERIMENTS` maps a name (as given to `jaxtyre experiment NAME`) to a function
`run(out_dir, **options) -> summary dict` that computes everything first and then writes
its CSV, PNG and `summary.json` (with `wall_s`) into `out_dir` (which the caller has
created). An experiment that takes options gives its `run` a `check_options(**given)`
attribute (ValueError, one line, on a bad one; returns `run`'s keywords); the command
line's options are `cli.EXPERIMENT_OPTIONS`. `DESCRIPTIONS` has one line per experiment.
A new experiment adds a module here and one line in `EXPERIMENTS` and `DESCRIPTIONS`.
"""

from __future__ import annotations

from . import paper_fit
from . import paper_quarter_car
from . import paper_reduction
from . import rumble_strips

EXPERIMENTS = {
    "paper-reduction": paper_reduction.run,
    "rumble-strips": rumble_strips.run,
    "paper-fit": paper_fit.run,
    "paper-quarter-car": paper_quarter_car.run,
}

DESCRIPTIONS = {
    "paper-reduction": "seed Fig. 6: RRT10 vs RRT8 and RRT7 over the cleat (frey_ps2, 10 km/h, 5778 N)",
    "rumble-strips": "seed 002: blind prediction of the van's axle acceleration on milled rumble strips",
    "paper-fit": "seed Fig. 5: RRT10, RRT8, RRT7 identified against the flexible ring cleat tests; fit errors",
    "paper-quarter-car": "seed Fig. 7: quarter car, fitted RRT10 / RRT8 vs the flexible ring on cleat and bump",
}

__all__ = ["EXPERIMENTS", "DESCRIPTIONS"]
