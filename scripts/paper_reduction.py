"""Reproduce the seed paper's Fig. 6 analogue (RRT10 vs RRT8 vs RRT7 over the cleat).

    python scripts/paper_reduction.py [--out DIR]

is `jaxtyre experiment paper-reduction [--out DIR]`; the work is in
`jaxtyre/experiments/paper_reduction.py`.
"""

import sys

from jaxtyre.cli import main

if __name__ == "__main__":
    sys.exit(main(["experiment", "paper-reduction", *sys.argv[1:]]))
