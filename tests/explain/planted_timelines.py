"""Runs with planted stages, written straight through RunWriter (no training)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from support.runs import HAMMER_STAGE_WEIGHTS, METAWORLD_ACTIONS, RunBuilder, staged_weights

INTERVAL = 5000
Z90 = 1.6448536269514722  # z of a 90% interval


def write_staged_run(
    path: Path,
    stage_weights: np.ndarray = HAMMER_STAGE_WEIGHTS,
    stage_lengths: Sequence[int] = (8, 14, 10),
    *,
    noise: float = 0.05,
    seed: int = 0,
    action_names: Sequence[str] = METAWORLD_ACTIONS,
    with_eval: bool = True,
    interval_sd: float | None = None,
    applied: bool | None = None,
    term_coefficients: Mapping[str, np.ndarray] | None = None,
    term_sd: float = 0.01,
) -> Path:
    """A run whose weights are piecewise constant plus noise; eval every other interval, with a
    success rate and a grasp signal that climb through the stages. `interval_sd`: each interval
    records a 90% bootstrap interval of that standard deviation around its weights. `applied`:
    what every causal step says of its weights (None: nothing, as an ACE import).
    `term_coefficients`: term -> its action coefficients per stage (stages x actions); every
    causal step then records those terms' fits (`planted_term_fits`, sampling sd `term_sd`) and
    run.json declares them, as a trainer on a task with reward terms writes them. The weights
    are those of the same run without terms."""
    rows = staged_weights(stage_weights, stage_lengths, noise=noise, seed=seed)
    half_widths = None if interval_sd is None else {"weights": Z90 * interval_sd}
    names = {"action_names": action_names, "observation_names": ["hand x", "hand y"]}
    declared = None if term_coefficients is None else declaration(list(term_coefficients))
    stage_of = np.repeat(np.arange(len(stage_lengths)), stage_lengths)
    rng = np.random.default_rng(seed + 1)  # its own draws: the weights stay the same
    with RunBuilder(
        path, config={"causal_interval": INTERVAL}, seed=seed, reward_terms=declared, **names
    ) as run:
        for i, weights in enumerate(rows):
            step = (i + 1) * INTERVAL
            coefficients = np.log(np.clip(weights, 1e-3, None))
            extra: dict[str, Any] = {} if applied is None else {"applied": applied}
            if term_coefficients is not None:
                planted = {
                    term: per_stage[stage_of[i]] for term, per_stage in term_coefficients.items()
                }
                extra["terms"] = planted_term_fits(planted, term_sd, rng)
            run.interval(
                step, weights, coefficients, [0.1 * i, -0.2], half_widths=half_widths, **extra
            )
            if with_eval and i % 2 == 1:
                progress = i / (len(rows) - 1)
                run.evaluation(
                    step,
                    mean_return=100.0 + 4000.0 * progress**2,
                    success_rate=round(progress**2, 3),
                    episode_lengths=[500],
                    reward_components={"grasp_success": min(1.0, 2 * progress), "near_object": 0.5},
                )
    return path


def declaration(names: Sequence[str]) -> dict[str, Any]:
    """A task's declaration of additive reward terms `names`, as run.json records it."""
    return {
        "names": list(names),
        "components": {name: name for name in names},
        "combination": " + ".join(names),
        "additive": True,
        "source": "planted",
    }


def planted_term_fits(
    coefficients: Mapping[str, Sequence[float]], sd: float, rng: np.random.Generator
) -> dict[str, dict[str, Any]]:
    """One causal step's fits of the terms (the record's `terms` field): each term's
    coefficients drawn around the planted ones with sampling sd `sd`, their 90% intervals of that
    sd, and the weights the total's transform makes of them."""
    fits = {}
    for term, planted in coefficients.items():
        drawn = np.asarray(planted, dtype=float) + rng.normal(0.0, sd, len(planted))
        weights = np.exp(drawn - drawn.max())
        weights *= len(weights) / weights.sum()
        fits[term] = {
            "weights": weights.tolist(),
            "weights_lo": (weights - Z90 * sd).tolist(),
            "weights_hi": (weights + Z90 * sd).tolist(),
            "action_coefficients": drawn.tolist(),
            "action_coefficients_lo": (drawn - Z90 * sd).tolist(),
            "action_coefficients_hi": (drawn + Z90 * sd).tolist(),
            "variance_share": 0.5,
            "n_failed_resamples": 0,
            "fallback_reason": None,
        }
    return fits


def save_posthoc_term_fit(
    path: Path,
    step: int,
    coefficients: Mapping[str, Sequence[float]],
    *,
    sd: float = 0.01,
    seed: int = 0,
) -> Path:
    """A checkpoint's post hoc term fit (`cac-explain term-weights`' record) of the planted
    coefficients, stored in the run as that command stores it."""
    from cac_explain.runs.posthoc import POSTHOC_VERSION, TERM_FITS, save_evaluation

    rng = np.random.default_rng([seed, step])
    return save_evaluation(path, {
        "version": POSTHOC_VERSION, "protocol": TERM_FITS, "step": step,
        "settings": {"samples": 1000, "seed": seed, "level": 0.9},
        "reward_terms": declaration(list(coefficients)),
        "fit": {"step": step, "ci_level": 0.9, "terms": planted_term_fits(coefficients, sd, rng)},
    })  # fmt: skip
