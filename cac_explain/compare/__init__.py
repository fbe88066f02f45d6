"""Comparing runs: learning curves with bootstrap bands over seeds, rliable's aggregate metrics
over tasks (paper Fig. 4) and training compute time (Fig. 8). See docs/compare.md."""

from cac_explain.compare.aggregates import (
    AGGREGATES,
    HIGHER_IS_BETTER,
    IntervalEstimate,
    interval_estimates,
    probability_of_improvement,
    stratified_bootstrap,
)
from cac_explain.compare.comparison import (
    METRIC_CHOICES,
    Comparison,
    ComparisonError,
    compare_runs,
    final_score,
    gather_runs,
    training_seconds,
    variant_labels,
)

__all__ = [
    "AGGREGATES",
    "HIGHER_IS_BETTER",
    "METRIC_CHOICES",
    "Comparison",
    "ComparisonError",
    "IntervalEstimate",
    "compare_runs",
    "final_score",
    "gather_runs",
    "interval_estimates",
    "probability_of_improvement",
    "stratified_bootstrap",
    "training_seconds",
    "variant_labels",
]
