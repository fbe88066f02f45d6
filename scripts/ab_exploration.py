"""Does the causal term act? Per-dimension exploration against the causal weights, per run.

    .venv/bin/python scripts/ab_exploration.py sweeps/ab-backbone [--out docs/figures]

For every run of the folder: the temperature and the entropy over training, and how far each
dimension's policy entropy follows the weights: at every causal interval, Spearman's rho between
the interval's weights and the per-dimension entropy of the train records in the interval that
follows it (the weights CAC applies until the next causal step). SAC records the same weights
without applying them: its rho is what chance and the task's own structure give. Prints one row
per run and a summary per variant (label: algorithm + preset); with --out writes the curves as
`ab-backbone-exploration.png`. Last line: one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cac_explain.runs import find_runs, open_run


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.stats import spearmanr

    if np.ptp(a) == 0 or np.ptp(b) == 0:
        return float("nan")
    return float(spearmanr(a, b).statistic)


def run_figures(path: Path) -> dict:
    run = open_run(path)
    names = run.action_names
    timeline, train = run.timeline, run.train_scalars
    entropy_columns = [f"entropy_per_dim[{name}]" for name in names]
    weights = timeline[[f"weights[{name}]" for name in names]].to_numpy()
    steps = timeline["step"].to_numpy()
    rhos, spreads = [], []
    entropy_spread = None
    if set(entropy_columns) <= set(train.columns):
        entropies = train[entropy_columns].to_numpy()
        # How unequal the dimensions' exploration is, over the second half of training.
        late = train["step"].to_numpy() > train["step"].iloc[-1] / 2
        if late.any():
            entropy_spread = float(np.nanmean(np.ptp(entropies[late], axis=1)))
        train_steps = train["step"].to_numpy()
        for i, step in enumerate(steps):
            until = steps[i + 1] if i + 1 < len(steps) else np.inf
            inside = (train_steps > step) & (train_steps <= until)
            if not inside.any():
                continue
            mean_entropy = np.nanmean(entropies[inside], axis=0)
            spreads.append(float(np.ptp(weights[i])))
            rhos.append(_spearman(weights[i], mean_entropy))
    alpha = train.set_index("step")["alpha"] if "alpha" in train else None

    def at(step: int) -> float | None:
        if alpha is None or alpha.dropna().empty:
            return None
        known = alpha.dropna()
        return float(known.iloc[np.argmin(np.abs(known.index.to_numpy() - step))])

    metrics = run.metrics
    last = metrics.iloc[-1] if len(metrics) else None
    finite = [r for r in rhos if np.isfinite(r)]
    return {
        "run": path.name,
        "algo": run.algo,
        "preset": run.config.get("preset"),
        "seed": run.seed,
        "steps": int(train["step"].iloc[-1]) if len(train) else 0,
        "alpha_20k": at(20_000),
        "alpha_end": at(int(train["step"].iloc[-1])) if len(train) else None,
        "entropy_end": float(train["entropy"].dropna().iloc[-1]) if "entropy" in train else None,
        "weight_spread_mean": float(np.mean(spreads)) if spreads else None,
        "intervals_non_uniform": int(sum(s > 1e-6 for s in spreads)),
        "intervals": len(spreads),
        "rho_mean": float(np.mean(finite)) if finite else None,
        "entropy_dim_spread": entropy_spread,
        "rho_defined": len(finite),
        "final_success": None if last is None else float(last.get("success_rate", np.nan)),
        "final_return": None if last is None else float(last["mean_return"]),
    }


def _last_train_step(path: Path) -> int:
    records = open_run(path).records("train")
    return int(records[-1]["step"]) if records else 0


def plot(paths: list[Path], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (alpha_axes, entropy_axes) = plt.subplots(1, 2, figsize=(10, 3.4), sharex=True)
    colors = {"fast": "#1f77b4", "pytorch-sac-fast": "#d62728"}
    styles = {"cac": "-", "sac": "--"}
    for path in paths:
        run = open_run(path)
        train = run.train_scalars
        preset = run.config.get("preset")
        label = f"{run.algo} {preset}"
        kwargs = {"color": colors.get(preset, "#555"), "linestyle": styles.get(run.algo, ":"),
                  "linewidth": 1.0, "alpha": 0.8}  # fmt: skip
        alpha_axes.plot(train["step"], train["alpha"], label=label, **kwargs)
        entropy_axes.plot(train["step"], train["entropy"], **kwargs)
    alpha_axes.set_yscale("log")
    alpha_axes.set_ylabel("temperature α")
    entropy_axes.set_ylabel("policy entropy (nats)")
    for axes in (alpha_axes, entropy_axes):
        axes.set_xlabel("environment steps")
        axes.grid(alpha=0.3)
    handles, labels = alpha_axes.get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    figure.legend(unique.values(), unique.keys(), loc="upper center", ncols=4, frameon=False)
    figure.tight_layout(rect=(0, 0, 1, 0.9))
    out.mkdir(parents=True, exist_ok=True)
    target = out / "ab-backbone-exploration.png"
    figure.savefig(target, dpi=130)
    return target


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("--out", type=Path, help="folder for the figure")
    parser.add_argument("--min-steps", type=int, default=0, help="leave out runs not this far")
    args = parser.parse_args()
    paths = [path for path in find_runs(args.folder) if _last_train_step(path) >= args.min_steps]
    rows = [run_figures(path) for path in paths]
    columns = ["run", "steps", "alpha_20k", "alpha_end", "entropy_end", "entropy_dim_spread",
               "weight_spread_mean", "intervals_non_uniform", "rho_mean", "final_success",
               "final_return"]  # fmt: skip
    print(" | ".join(columns))
    for row in rows:
        print(" | ".join(
            f"{row[c]:.4g}" if isinstance(row[c], float) else str(row[c]) for c in columns
        ))  # fmt: skip
    variants: dict[str, list[dict]] = {}
    for row in rows:
        variants.setdefault(f"{row['algo']} {row['preset']}", []).append(row)
    summary = {}
    for label, members in sorted(variants.items()):
        rhos = [m["rho_mean"] for m in members if m["rho_mean"] is not None]
        summary[label] = {
            "runs": len(members),
            "rho_mean": float(np.mean(rhos)) if rhos else None,
            "alpha_20k": [m["alpha_20k"] for m in members],
            "weight_spread_mean": [m["weight_spread_mean"] for m in members],
            "entropy_dim_spread": [m["entropy_dim_spread"] for m in members],
        }
        print(f"{label}: {summary[label]}")
    if args.out:
        print(f"figure: {plot(paths, args.out)}")
    print(json.dumps({"runs": rows, "variants": summary}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
