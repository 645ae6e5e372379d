"""Failed solves: how a trace says it failed, in one line, and the exception that carries it.

A simulation has failed when its solver did not reach the end (`ok` is False) or when a
force left the physical range: a blown-up explicit step can stay finite for a while, so
any |Fx| or |Fz| at or beyond `jaxtyre.trace.MAX_FORCE` (1e8 N) counts, as does a
non-finite one. `describe_failure` names the first such sample; `check_trace` raises
`SimulationFailed` with that line. The command line maps `SimulationFailed` to exit
status 3 (`jaxtyre.cli`).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from .trace import MAX_FORCE


class SimulationFailed(RuntimeError):
    """A simulation that ran but did not give a usable trace; the message is one line."""


def _num(v: float) -> str:
    """3 significant digits, exponent without '+' or leading zeros: 1.23e16, 1e8, -4.5e-3, 123."""
    s = f"{v:.3g}"
    if "e" in s:
        m, e = s.split("e")
        s = f"{m}e{int(e)}"
    return s


def describe_failure(t, Fx, Fz, ok, solver: Optional[str] = None) -> Optional[str]:
    """One line saying how a trace failed, or None if it did not.

    `t` (s), `Fx`, `Fz` (N): 1-D arrays over the output samples; `ok`: the solver's flag
    (`Trace.ok`). The first sample where |Fx| or |Fz| >= `MAX_FORCE` or is non-finite is
    named (`Fz = 1.2e16 N exceeds 1e8 N at t = 0.2515 s`, `non-finite Fx at t = 0.25 s`);
    if every force is fine but `ok` is False the solver stopped. `solver` (e.g.
    `"RKC2 (3 stages), fixed step 0.0001 s"`) is appended in brackets.
    """
    t, fx, fz = (np.asarray(a, dtype=float).reshape(-1) for a in (t, Fx, Fz))
    bad = ~(np.abs(fx) < MAX_FORCE) | ~(np.abs(fz) < MAX_FORCE)  # NaN compares False: bad too
    if bad.any():
        i = int(np.argmax(bad))
        parts = []
        for name, v in (("Fx", fx[i]), ("Fz", fz[i])):
            if not np.isfinite(v):
                parts.append(f"non-finite {name}")
            elif abs(v) >= MAX_FORCE:
                parts.append(f"{name} = {_num(v)} N exceeds {_num(MAX_FORCE)} N" + (" in magnitude" if v < 0 else ""))
        line = f"{' and '.join(parts)} at t = {float(t[i]):.6g} s"
    elif not bool(np.all(np.asarray(ok))):
        line = (f"the solver stopped before the end of the run (every force finite and below "
                f"{_num(MAX_FORCE)} N)")
    else:
        return None
    return line + (f" (solver: {solver})" if solver else "")


def check_trace(t, Fx, Fz, ok, solver: Optional[str] = None, what: Optional[str] = None) -> None:
    """Raise `SimulationFailed` (the `describe_failure` line, after `what: ` if given) on a failed trace."""
    line = describe_failure(t, Fx, Fz, ok, solver)
    if line is not None:
        raise SimulationFailed(f"{what}: {line}" if what else line)


__all__ = ["SimulationFailed", "describe_failure", "check_trace"]
