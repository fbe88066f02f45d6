"""The coverage of a 95 % percentile bootstrap of the mean over n seeds, the table that
`compare.aggregates.MIN_SEEDS_FOR_CI` was chosen from (docs/compare.md): for each n and each
distribution of `compare.seed_statistics.COVERAGE_DISTRIBUTIONS`, the share of simulated studies
whose interval holds the true mean, and the smallest n from which every distribution reaches the
target.
Usage: python scripts/seed_coverage.py [--trials 4000] [--reps 1000] [--target 0.90]
"""

from __future__ import annotations

import argparse

from cac_explain.compare.aggregates import MIN_SEEDS_FOR_CI
from cac_explain.compare.seed_statistics import COVERAGE_DISTRIBUTIONS, bootstrap_coverage

SEED_COUNTS = (2, 3, 4, 5, 6, 8, 10, 12, 14, 15, 16, 18, 20, 25, 30)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=4000, help="simulated studies per cell")
    parser.add_argument("--reps", type=int, default=1000, help="bootstrap replicates per study")
    parser.add_argument("--target", type=float, default=0.90, help="coverage to reach")
    args = parser.parse_args()
    names = list(COVERAGE_DISTRIBUTIONS)
    print("| seeds | " + " | ".join(names) + " |")
    print("| --- |" + " --- |" * len(names))
    first_enough = None
    for n in SEED_COUNTS:
        coverage = [
            bootstrap_coverage(n, name, trials=args.trials, reps=args.reps, seed=n)
            for name in names
        ]
        if first_enough is None and min(coverage) >= args.target:
            first_enough = n
        print(f"| {n} | " + " | ".join(f"{c:.3f}" for c in coverage) + " |")
    print(
        f"\nsmallest n of those with every coverage >= {args.target}: {first_enough} "
        f"(MIN_SEEDS_FOR_CI is {MIN_SEEDS_FOR_CI})"
    )


if __name__ == "__main__":
    main()
