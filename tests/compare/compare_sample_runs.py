"""Run directories with known evaluation records, written through the real RunWriter."""

from pathlib import Path

from support.runs import RunBuilder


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
    config = {"causal_interval": 5000, "agent": {"hidden_sizes": [32, 32]}, **(config or {})}
    with RunBuilder(folder / name, task_id=task_id, algo=algo, seed=seed, config=config) as run:
        for i, mean_return in enumerate(returns):
            step = (i + 1) * eval_every
            wall = {"wall_seconds": step / steps_per_s} if wall_seconds else {}
            run.train(step, steps_per_s=steps_per_s, causal_seconds_total=0.01 * i, **wall)
            success_rate = None if successes is None else successes[i]
            run.evaluation(step, mean_return=mean_return, success_rate=success_rate)
    return run.path
