"""Compare the classical controllers against passive on the full simulator (same as ``pantogym compare``).

    python agents/compare.py --out results/           # every controller, speed and catenary
    python agents/compare.py --speeds 320 --catenaries benchmark-2015 --no-robustness --json

Tuning and learning use the training seeds only, every figure the evaluation seeds
(``pantogym.comparison``); the options are those of ``pantogym compare --help``.
"""

from __future__ import annotations

import sys

from pantogym.cli import main

if __name__ == "__main__":
    sys.exit(main(["compare", *sys.argv[1:]]))
