"""Pseudo-inverse versus QP on the RRC 2021 task: same as ``handqp bench``.

Usage: python benchmarks/pinv_vs_qp.py [--episodes 10] [--seed 0] [--steps N]
       [--workers 2] [--out DIR] [--variant nominal,torque-0.6,mass-2x,mu-0.5,perimeter]
"""

import sys

from handqp.__main__ import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
