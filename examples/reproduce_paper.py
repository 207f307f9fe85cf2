"""Reproduce every simulation result of Viel et al.'s "Simulation results" section.

    python examples/reproduce_paper.py [--out results/reproduction] [--seeds 10] [--quick] [--only NAME ...] [--fresh]

Same as ``etc-marl reproduce``: CSV + PNG files are written into ``--out`` as the grid points finish, a rerun
skips the points already there, and ``paper_comparison.md`` puts the paper's numbers beside ours. See
docs/REPRODUCTION.md for the results and their discussion.
"""

import sys

from etc_marl.cli import main

if __name__ == "__main__":
    sys.exit(main(["reproduce", *sys.argv[1:]]))
