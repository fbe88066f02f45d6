"""What the reward-term weights add to a causal step, at the study's settings, in one run.

    .venv/bin/python benchmarks/term_weights.py [--repeats 5] [--prior sink]

D_c is N_c = 5000 transitions of metaworld/hammer-v3 under uniform random actions (39
observations, 4 actions), the step the trainer runs (`causal_step_record`: DirectLiNGAM, the
sink prior, B = 40 bootstrap resamples, 90 % intervals). The step runs with no terms (the
baseline) and with hammer's declared terms (`Task.reward_terms`: grasp_reward, in_place_reward,
reward_quat), and, for comparison, as the terms would cost without sharing: one whole causal step
per term with the term in the reward's place. Variants run in interleaved rounds, so that load
from other processes hits all alike; each figure is the median over rounds. The ratio is the
terms' extra time over the baseline's time (at most 1: the terms may cost as much again).
Last line of output: one JSON object with every figure.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cac_explain.causal.step import causal_step_record
from cac_explain.envs.registry import make
from cac_explain.runs.run_info import machine_description

TASK = "metaworld/hammer-v3"
N_C = 5000
BOOTSTRAP = 40


def rollout(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict, tuple]:
    """n random-action transitions of hammer and its declared reward terms at each."""
    task = make(TASK, seed=seed)
    declared = task.reward_terms
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, (n, task.action_space.shape[0])).astype(np.float32)
    observations = np.empty((n, task.observation_space.shape[0]), np.float32)
    rewards, terms = np.empty(n), np.empty((n, len(declared.names)))
    try:
        observation, _ = task.reset()
        for t in range(n):
            observations[t] = observation
            observation, rewards[t], terminated, truncated, info = task.step(actions[t])
            terms[t] = declared.values(info)
            if terminated or truncated:
                observation, _ = task.reset()
        by_name = {name: terms[:, k] for k, name in enumerate(declared.names)}
        return observations, actions, rewards, by_name, task.observation_names
    finally:
        task.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="interleaved rounds (median)")
    parser.add_argument("--prior", choices=("sink", "order"), default="sink")
    args = parser.parse_args()
    machine = machine_description()
    print(f"{machine['cpu']}, {machine['logical_cpus']} logical CPUs; {TASK}, N_c = {N_C}, "
          f"B = {BOOTSTRAP}, prior {args.prior}", flush=True)  # fmt: skip
    observations, actions, rewards, by_name, names = rollout(N_C)

    def step(reward: np.ndarray, with_terms: bool) -> dict:
        record, _ = causal_step_record(
            observations, actions, reward, names, method="directlingam", prior=args.prior,
            bootstrap=BOOTSTRAP, level=0.9, random_state=[0, N_C],
            terms=by_name if with_terms else None,
        )  # fmt: skip
        return record

    variants = {
        "total": lambda: step(rewards, False),
        "total_and_terms": lambda: step(rewards, True),
        "each_term_its_own_step": lambda: [step(term, False) for term in by_name.values()],
    }
    seconds: dict[str, list[float]] = {name: [] for name in variants}
    record: dict = {}
    for round_ in range(args.repeats):
        order = list(variants)[round_ % 3 :] + list(variants)[: round_ % 3]
        for name in order:
            start = time.perf_counter()
            result = variants[name]()
            seconds[name].append(time.perf_counter() - start)
            if name == "total_and_terms":
                record = result
    median = {name: statistics.median(times) for name, times in seconds.items()}
    shared = (median["total_and_terms"] - median["total"]) / median["total"]
    unshared = median["each_term_its_own_step"] / median["total"]
    for name, term in record["terms"].items():
        weights = "none" if term["weights"] is None else np.round(term["weights"], 3).tolist()
        print(f"  {name:<16} weights {weights}  variance share {term['variance_share']:.3f}  "
              f"fallback {term['fallback_reason']}")  # fmt: skip
    print(
        f"causal step {median['total']:.3f} s, with {len(by_name)} terms "
        f"{median['total_and_terms']:.3f} s: terms' extra / total step {shared:.3f} "
        f"(each term its own step: {median['each_term_its_own_step']:.3f} s, {unshared:.3f})"
    )
    print(json.dumps({
        "benchmark": "term_weights", "machine": machine, "task": TASK, "n_c": N_C,
        "bootstrap": BOOTSTRAP, "prior": args.prior, "terms": list(by_name),
        "repeats": args.repeats, "median_s": median, "seconds": seconds,
        "terms_extra_over_total": shared, "unshared_terms_over_total": unshared,
    }))  # fmt: skip


if __name__ == "__main__":
    main()
