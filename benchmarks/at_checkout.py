"""Run a script with `jaxtyre` imported from another checkout (a `git worktree` of an earlier commit).

The project's `.venv` holds jaxtyre as an editable install, whose import hook wins over
`PYTHONPATH`; this drops that hook and puts the checkout first, so that two commits can be
timed side by side, alternating, in the same environment:

    git worktree add /tmp/old 7a72bd8
    .venv/bin/python benchmarks/at_checkout.py /tmp/old /tmp/old/benchmarks/flexring_bench.py --batch 64
"""

from __future__ import annotations

import runpy
import sys


def main() -> None:
    if len(sys.argv) < 3:
        sys.exit("usage: at_checkout.py CHECKOUT SCRIPT [ARGS ...]")
    checkout, script = sys.argv[1], sys.argv[2]
    sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in repr(f).lower()]
    sys.path.insert(0, checkout)
    sys.argv = sys.argv[2:]
    runpy.run_path(script, run_name="__main__")


if __name__ == "__main__":
    main()
