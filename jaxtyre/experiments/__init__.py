"""Experiments that reproduce the seed papers' figures and tables.

`EXPERIMENTS` maps a name (as given to `jaxtyre experiment NAME`) to a function
`run(out_dir, **options) -> summary dict` that computes everything first and then writes
its CSV, PNG and `summary.json` (with `wall_s`) into `out_dir` (which the caller has
created). Each experiment module declares its command-line options itself, as
`OPTIONS = {name: (type, help)}` (empty if it takes none); `OPTIONS` here maps each
experiment's name to them and `command_line_options()` gives the union that
`jaxtyre experiment` turns into flags. An experiment that takes options gives its `run` a
`check_options(**given)` attribute (ValueError, one line, on a bad one; returns `run`'s
keywords). `DESCRIPTIONS` has one line per experiment. A new experiment adds a module
here and one line in `MODULES` and `DESCRIPTIONS`.
"""

from __future__ import annotations

from . import contact_methods, paper_fit, paper_quarter_car, paper_reduction, rumble_strips

MODULES = {
    "paper-reduction": paper_reduction,
    "rumble-strips": rumble_strips,
    "paper-fit": paper_fit,
    "paper-quarter-car": paper_quarter_car,
    "contact-methods": contact_methods,
}

EXPERIMENTS = {name: m.run for name, m in MODULES.items()}

#: experiment name -> its options {name: (type, help)}
OPTIONS = {name: dict(getattr(m, "OPTIONS", {})) for name, m in MODULES.items()}

DESCRIPTIONS = {
    "paper-reduction": "seed Fig. 6: RRT10 vs RRT8 and RRT7 over the cleat (frey_ps2, 10 km/h, 5778 N)",
    "rumble-strips": "seed 002: blind prediction of the van's axle acceleration on milled rumble strips",
    "paper-fit": "seed Fig. 5: RRT10, RRT8, RRT7 identified against the flexible ring cleat tests; fit errors",
    "paper-quarter-car": "seed Fig. 7: quarter car, fitted RRT10 / RRT8 vs the flexible ring on cleat and bump",
    "contact-methods": "seed 001: RRT10 with the two cams and the area contact vs the flexible ring, cleat and step",
}


def command_line_options() -> dict:
    """The union of every experiment's `OPTIONS`: name -> (type, help), in first-declared order.

    An option that several experiments declare is one flag: their types must agree and
    their help texts are joined by "; " (each says which experiment it is for).
    """
    union: dict = {}
    for experiment, opts in OPTIONS.items():
        for name, (kind, text) in opts.items():
            if name in union:
                known, known_text = union[name]
                if known is not kind:
                    raise TypeError(f"experiment option {name!r}: {experiment} declares {kind.__name__}, "
                                    f"another experiment {known.__name__}; one flag needs one type")
                union[name] = (kind, known_text + "; " + text)
            else:
                union[name] = (kind, text)
    return union


__all__ = ["EXPERIMENTS", "DESCRIPTIONS", "MODULES", "OPTIONS", "command_line_options"]
