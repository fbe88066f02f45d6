"""cac_explain's DirectLiNGAM against lingam.DirectLiNGAM, on the same data in one run.

Three jobs:
* full fit: causal order and the whole adjacency matrix, ours vs `lingam.DirectLiNGAM().fit`,
  on synthetic linear non-Gaussian SEMs and on real Meta-World hammer-v3 random-action data with
  its constant columns removed (lingam cannot order constant columns);
* the trainer's causal step: what Algorithm 1 runs every I steps on the raw [obs, action, reward]
  columns as they come (`cac_explain.causal.causal_weights`), against ACE's way
  (`lingam.DirectLiNGAM().fit` on the raw columns, reward row over the actions);
* the same causal step with `method="dagma"` (the paper's ablation G.2), sink prior, against
  DirectLiNGAM's sink row.

Prints one line per case and, last, one JSON object with every figure.
Usage: python benchmarks/causal_discovery.py [--quick] [--repeats R]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
import warnings

import lingam
import numpy as np
import torch

from cac_explain.causal import ColumnLayout, DirectLiNGAM, causal_weights, constant_columns
from cac_explain.causal.synthetic import random_linear_sem
from cac_explain.envs.random_rollout import random_action_transitions

HAMMER = "metaworld/hammer-v3"
HAMMER_LAYOUT = ColumnLayout(n_observations=39, n_actions=4)


def timed(function, repeats: int) -> tuple[float, object]:
    """Median wall time over `repeats` calls, and the last result."""
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def lingam_fit(X: np.ndarray):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # lingam divides by zero on constant columns
        return lingam.DirectLiNGAM().fit(X)


def full_fit_case(name: str, X: np.ndarray, repeats: int) -> dict:
    reference_seconds, reference = timed(lambda: lingam_fit(X), 1)
    ours_seconds, ours = timed(lambda: DirectLiNGAM().fit(X), repeats)
    same_order = list(ours.causal_order_) == [int(c) for c in reference.causal_order_]
    max_difference = float(np.abs(ours.adjacency_matrix_ - reference.adjacency_matrix_).max())
    return {
        "job": "full_fit",
        "data": name,
        "n": X.shape[0],
        "p": X.shape[1],
        "lingam_s": reference_seconds,
        "ours_s": ours_seconds,
        "speedup": reference_seconds / ours_seconds,
        "same_order": same_order,
        "adjacency_max_abs_diff": max_difference,
        "agree": same_order and max_difference <= 1e-8,
        "float64_rescores": ours.n_float64_rescores_,
    }


def causal_step_case(name: str, data: np.ndarray, layout: ColumnLayout, repeats: int) -> dict:
    actions = layout.action_columns
    reference_seconds, reference = timed(lambda: lingam_fit(data), 1)
    ace_row = reference.adjacency_matrix_[layout.reward_column, actions]
    case = {
        "job": "causal_step",
        "data": name,
        "n": data.shape[0],
        "p": data.shape[1],
        "ace_lingam_raw_s": reference_seconds,
        "ace_reward_position": [int(c) for c in reference.causal_order_].index(
            layout.reward_column
        ),
    }
    for label, sink in (("order", False), ("sink", True)):
        seconds, result = timed(
            lambda sink=sink: causal_weights(data, layout, reward_as_sink=sink), repeats
        )
        case[f"ours_{label}_s"] = seconds
        case[f"speedup_{label}"] = reference_seconds / seconds
        case[f"ours_{label}_weights"] = [round(float(w), 4) for w in result.weights]
        case[f"ours_{label}_vs_ace_row_max_abs_diff"] = float(
            np.abs(result.action_coefficients - ace_row).max()
        )
    case["ace_weights"] = [
        round(float(w), 4) for w in np.exp(ace_row) / np.exp(ace_row).sum() * ace_row.size
    ]
    case["dropped_columns"] = int(constant_columns(data).sum())
    return case


def dagma_step_case(name: str, data: np.ndarray, layout: ColumnLayout) -> dict:
    # One run: a Dagma step takes seconds, and its Adam iterations are deterministic.
    seconds, result = timed(
        lambda: causal_weights(data, layout, method="dagma", reward_as_sink=True), 1
    )
    lingam_sink = causal_weights(data, layout, reward_as_sink=True)
    return {
        "job": "dagma_step",
        "data": name,
        "n": data.shape[0],
        "p": data.shape[1],
        "dagma_sink_s": seconds,
        "dagma_sink_weights": [round(float(w), 4) for w in result.weights],
        "dagma_fallback_reason": result.fallback_reason,
        "dagma_vs_ours_sink_row_max_abs_diff": float(
            np.abs(result.action_coefficients - lingam_sink.action_coefficients).max()
        ),
    }


def describe(case: dict) -> str:
    head = f"{case['job']:<11} {case['data']:<16} n={case['n']:<6} p={case['p']:<3}"
    if case["job"] == "full_fit":
        return (
            f"{head} lingam {case['lingam_s']:7.2f}s  ours {case['ours_s']:6.3f}s  "
            f"x{case['speedup']:6.1f}  order {'same' if case['same_order'] else 'DIFFERENT'}  "
            f"|dB| {case['adjacency_max_abs_diff']:.1e}  float64 re-scores "
            f"{case['float64_rescores']}"
        )
    if case["job"] == "dagma_step":
        return (
            f"{head} dagma sink {case['dagma_sink_s']:6.2f}s  weights "
            f"{case['dagma_sink_weights']}  |row - DirectLiNGAM sink row| "
            f"{case['dagma_vs_ours_sink_row_max_abs_diff']:.1e}"
        )
    return (
        f"{head} ACE (lingam, raw) {case['ace_lingam_raw_s']:7.2f}s  "
        f"ours order {case['ours_order_s']:6.3f}s x{case['speedup_order']:6.1f}  "
        f"ours sink {case['ours_sink_s']:6.3f}s x{case['speedup_sink']:7.1f}  "
        f"|row - ACE row| order {case['ours_order_vs_ace_row_max_abs_diff']:.1e} "
        f"sink {case['ours_sink_vs_ace_row_max_abs_diff']:.1e}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="n = 1000 only")
    parser.add_argument("--repeats", type=int, default=3, help="repeats of our fits (median)")
    args = parser.parse_args()
    sizes = [1000] if args.quick else [1000, 5000, 10000]

    hammer = random_action_transitions(HAMMER, max(sizes), seed=0)
    hammer_raw = HAMMER_LAYOUT.stack(hammer.observations, hammer.actions, hammer.rewards)

    cases = []
    for n in sizes:
        for p in (24, 44):
            X = random_linear_sem(p, n, seed=p + n, noise="mixed").data
            cases.append(full_fit_case(f"sem(p={p})", X, args.repeats))
            print(describe(cases[-1]), flush=True)
        raw = hammer_raw[:n]
        cases.append(full_fit_case("hammer-varying", raw[:, ~constant_columns(raw)], args.repeats))
        print(describe(cases[-1]), flush=True)
        cases.append(causal_step_case("hammer-raw", raw, HAMMER_LAYOUT, args.repeats))
        print(describe(cases[-1]), flush=True)
        sem = random_linear_sem(44, n, seed=7 + n, noise="mixed").data
        cases.append(causal_step_case("sem(p=44)", sem, HAMMER_LAYOUT, args.repeats))
        print(describe(cases[-1]), flush=True)
        for name, data in (("hammer-raw", raw), ("sem(p=44)", sem)):
            cases.append(dagma_step_case(name, data, HAMMER_LAYOUT))
            print(describe(cases[-1]), flush=True)

    def at(job: str, data: str, n: int) -> dict | None:
        return next(
            (c for c in cases if c["job"] == job and c["data"] == data and c["n"] == n), None
        )

    n_goal = 5000 if 5000 in sizes else sizes[-1]
    goal_fit = at("full_fit", "sem(p=44)", n_goal)
    goal_step = at("causal_step", "hammer-raw", n_goal)
    summary = {
        "benchmark": "causal_discovery",
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}",
        "lingam_version": lingam.__version__,
        "full_fit_speedup_p44": goal_fit["speedup"],
        "full_fit_agree_p44": goal_fit["agree"],
        "causal_step_speedup_hammer": goal_step["speedup_order"],
        "causal_step_speedup_hammer_sink": goal_step["speedup_sink"],
        "at_n": n_goal,
        "all_full_fits_agree": all(c["agree"] for c in cases if c["job"] == "full_fit"),
        "cases": cases,
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
