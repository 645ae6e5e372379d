"""Ride study: the van on milled shoulder rumble strips, predicted blind (seed 002) by RRT10 and the
flexible ring on the same quarter car.

    python scripts/rumble_strips.py [--out DIR] [--convergence 1]

is `jaxtyre experiment rumble-strips [--out DIR]`; the work is in
`jaxtyre/experiments/rumble_strips.py`.
"""

import sys

from jaxtyre.cli import main

if __name__ == "__main__":
    sys.exit(main(["experiment", "rumble-strips", *sys.argv[1:]]))
