"""Run directories with known evaluation records, written through the real RunWriter."""

from pathlib import Path

from cac_explain.runs import RunWriter

ACTIONS = ["dx", "dy", "dz", "gripper effort"]
OBSERVATIONS = [f"o{i}" for i in range(5)]


def write_run(
    folder: Path,
    name: str,
    *,
    task_id: str = "metaworld/reach-v3",
    algo: str = "cac",
    seed: int = 0,
    successes: list[float] | None = None,
    returns: list[float] | None = None,
    eval_every: int = 1000,
    config: dict | None = None,
    steps_per_s: float = 100.0,
    wall_seconds: bool = True,
) -> Path:
    """A run evaluated every `eval_every` steps with these success rates and returns."""
    returns = returns if returns is not None else [10.0 * (i + 1) for i in range(len(successes))]
    writer = RunWriter.create(
        folder / name,
        task_id=task_id,
        algo=algo,
        config={"causal_interval": 5000, "agent": {"hidden_sizes": [32, 32]}, **(config or {})},
        seed=seed,
        action_names=ACTIONS,
        observation_names=OBSERVATIONS,
    )
    for i, mean_return in enumerate(returns):
        step = (i + 1) * eval_every
        record = {"step": step, "steps_per_s": steps_per_s, "causal_seconds_total": 0.01 * i}
        if wall_seconds:
            record["wall_seconds"] = step / steps_per_s
        writer.append_train(record)
        writer.append_eval({
            "step": step,
            "mean_return": mean_return,
            "success_rate": None if successes is None else successes[i],
        })  # fmt: skip
    writer.close()
    return folder / name
