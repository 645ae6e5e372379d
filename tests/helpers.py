"""Helpers the test files share (imported as `helpers`: pytest puts tests/ on sys.path)."""

from __future__ import annotations

import io
from contextlib import redirect_stderr, redirect_stdout

import numpy as np

from jaxtyre.cli import main


def cli(*args) -> tuple[int, str, str]:
    """Run `jaxtyre ARGS` in-process; (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            rc = main([str(a) for a in args])
        except SystemExit as e:  # argparse errors
            rc = e.code
    return rc, out.getvalue(), err.getvalue()


def synthetic_rrt7_test(folder) -> str:
    """A measured CSV made by RRT7 with other couplings (k_x 2e6, k_vr 8e5, c_z 400), 0.2 s cleat at
    1 kHz, written into `folder`; returns its path (a tiny fit target the nominal tyre misses)."""
    from jaxtyre.scenario import Scenario
    from jaxtyre.simulate import simulate

    alt = folder / "alt.toml"
    alt.write_text("k_x = 2.0e6\nk_vr = 8.0e5\nc_z = 400.0\n")
    cols, _, _ = simulate(Scenario(model="rrt7", duration=0.2, t_obstacle=0.1, sample_rate=1000.0,
                                   params_file=str(alt)))
    meas = folder / "measured.csv"
    np.savetxt(meas, np.column_stack([cols["t_s"], cols["Fx_N"], cols["Fz_N"]]), delimiter=",",
               header="t_s,Fx_N,Fz_N", comments="")
    return str(meas)
