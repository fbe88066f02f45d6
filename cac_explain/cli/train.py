"""`cac-explain train`: CAC, SAC, TD3 or any registered algorithm on a task, into a resumable
run directory.

Every hyperparameter option, its default and its help come from `TrainConfig`, each registered
algorithm's config class and `PRESETS` (runs/config.py, agents/algorithms.py, agents/config.py):
nothing is restated here.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import signal
import sys
from pathlib import Path
from typing import Any

from cac_explain.agents.algorithms import (
    ALGORITHMS,
    algorithm,
    algorithm_names,
    config_classes,
    preset_families,
)
from cac_explain.agents.config import field_help
from cac_explain.cli._help import DefaultsHelpFormatter
from cac_explain.runs.config import PRESETS, TrainConfig, preset_values
from cac_explain.training.hooks import TrainingHook

# Set by their own options or by the command's structure, not generated.
_STRUCTURAL = ("task_id", "algo", "preset", "agent", "total_steps")
# Shorter spellings kept from earlier versions of the command line.
_ALIASES = {"hidden_sizes": ["--hidden"]}


def _option(name: str) -> str:
    return "--" + name.replace("_", "-")


def _preset_note(name: str, agent: bool) -> str:
    """Each preset's value of a field, per preset family (CAC/SAC, and TD3 where different)."""
    notes = []
    for preset in PRESETS:
        per_algo = []
        for row in preset_families().values():
            algo, config_class = row.name, row.config_class
            if agent and name not in {f.name for f in dataclasses.fields(config_class)}:
                continue
            values = preset_values(preset, algo)
            if agent:
                value = values["agent"].get(name, config_class().to_dict()[name])
            else:
                value = values.get(name, TrainConfig.__dataclass_fields__[name].default)
            per_algo.append((algo, value))
        if len({json.dumps(v) for _, v in per_algo}) == 1:
            notes.append((preset, _show(per_algo[0][1])))
        else:
            (_, first), *others = per_algo
            rest = ", ".join(f"{algo} {_show(value)}" for algo, value in others)
            notes.append((preset, f"{_show(first)} ({rest})"))
    if len({text for _, text in notes}) == 1:
        return f"default: {notes[0][1]}"
    return " | ".join(f"{preset}: {text}" for preset, text in notes)


def _show(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return ",".join(str(v) for v in value)
    return "unset" if value is None else str(value)


def _int_list(text: str) -> list[int]:
    try:
        return [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers, got {text!r}"
        ) from None


def _add_field_option(
    group, name: str, default: Any, help: str, choices, note: str, annotation: str = ""
) -> None:
    flags = [_option(name), *_ALIASES.get(name, [])]
    text = f"{help} ({note})".replace("%", "%%")
    if isinstance(default, bool):
        group.add_argument(*flags, dest=name, action=argparse.BooleanOptionalAction, help=text)
    elif isinstance(default, tuple):
        group.add_argument(*flags, dest=name, type=_int_list, metavar="W,W,...", help=text)
    elif default is None:
        # An optional field: its annotation ("int | None", "float | None") names the type.
        kind = int if annotation.partition("|")[0].strip() == "int" else float
        group.add_argument(*flags, dest=name, type=kind, choices=choices, help=text)
    else:
        kind = float if isinstance(default, float) else type(default)
        group.add_argument(*flags, dest=name, type=kind, choices=choices, help=text)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "train",
        help="train CAC / SAC / TD3 and write a run directory",
        description=(
            "Train an agent (Algorithm 1 of the CAC paper) and write checkpoints, the "
            "causal-weight timeline and evaluation metrics to --run. Unset options take the "
            "preset's value (each option's help lists them); the resolved configuration is "
            "printed and stored in run.json. Presets: paper = Table 1, and the ACE code where "
            "Table 1 is silent; fast = paper at width and batch 256; pytorch-sac and "
            "pytorch-sac-fast = this project's earlier pytorch_sac-style backbone."
        ),
        formatter_class=DefaultsHelpFormatter,
    )
    parser.add_argument("task", nargs="?", help="task id, e.g. metaworld/hammer-v3 (see `tasks`)")
    parser.add_argument(
        "--algo",
        choices=algorithm_names(),
        default="cac",
        help="; ".join(f"{row.name}: {row.summary}" for row in ALGORITHMS.values()),
    )
    parser.add_argument("--run", type=Path, required=True, help="run directory")
    parser.add_argument("--preset", choices=tuple(PRESETS), default="paper")
    parser.add_argument(
        "--steps",
        dest="total_steps",
        type=int,
        help=f"env steps ({_preset_note('total_steps', agent=False)})",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --run from its newest checkpoint (start it if it does not "
        "exist); --steps then sets the new total",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--tensorboard",
        type=Path,
        metavar="DIR",
        help="also write every record as TensorBoard scalars into DIR, as training goes "
        "(the [tensorboard] extra; tags in docs/import.md)",
    )

    run_group = parser.add_argument_group("run (TrainConfig)")
    for f in dataclasses.fields(TrainConfig):
        if f.name in _STRUCTURAL:
            continue
        choices = f.metadata.get("choices")
        note = _preset_note(f.name, agent=False)
        _add_field_option(
            run_group, f.name, f.default, f.metadata["help"], choices, note, str(f.type)
        )

    classes = config_classes()
    users = {
        config_class: "/".join(
            r.name for r in ALGORITHMS.values() if r.config_class is config_class
        )
        for config_class in classes
    }
    agent_group = parser.add_argument_group(
        "agent (" + ", ".join(f"{c.__name__} for {users[c]}" for c in classes) + ")"
    )
    helps = {config_class: field_help(config_class) for config_class in classes}
    for name in dict.fromkeys(name for config_class in classes for name in helps[config_class]):
        owners = [c for c in classes if name in helps[c]]
        help, choices = helps[owners[0]][name]
        owner = "" if len(owners) == len(classes) else "/".join(users[c] for c in owners) + ": "
        default = owners[0]().to_dict()[name]
        if name == "hidden_sizes":
            default = tuple(default)
        note = _preset_note(name, agent=True)
        _add_field_option(agent_group, name, default, owner + help, choices, note)
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from cac_explain.envs import UnknownTaskError
    from cac_explain.extras import MissingExtraError
    from cac_explain.runs import RunStoreError
    from cac_explain.runs.layout import is_run
    from cac_explain.training import Trainer, preset_config

    try:
        hooks: list[TrainingHook] = [] if args.no_progress else [ProgressBar()]
        if args.tensorboard is not None:
            from cac_explain.training.hooks import TensorBoardHook

            hooks.append(TensorBoardHook(args.tensorboard))
        if args.resume and is_run(args.run):
            trainer = Trainer.resume(args.run, total_steps=args.total_steps, hooks=hooks)
            print(f"resuming {args.run} at step {trainer.step}", file=sys.stderr)
        else:
            if args.task is None:
                print("cac-explain train: a task id is needed to start a run", file=sys.stderr)
                return 2
            trainer = Trainer(_config_from_args(args, preset_config), args.run, hooks=hooks)
        print(json.dumps(trainer.config.to_dict(), indent=1), file=sys.stderr)
        # SIGTERM and SIGINT (which a shell ignores in background jobs unless reset) finish the
        # current step and checkpoint it.
        for signum in (signal.SIGTERM, signal.SIGINT):
            signal.signal(signum, lambda *_: trainer.request_stop())
        result = trainer.run()
    except (UnknownTaskError, RunStoreError, ValueError, MissingExtraError) as error:
        print(f"cac-explain train: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"interrupted; checkpointed, continue with --resume --run {args.run}", file=sys.stderr
        )
        return 130
    if result.interrupted:
        print(
            f"stopped at step {result.steps}, checkpointed; continue with --resume", file=sys.stderr
        )
        return 130
    summary = {
        "run": str(result.run_dir),
        "steps": result.steps,
        "wall_seconds": round(result.wall_seconds, 1),
        "causal_seconds": round(result.causal_seconds, 2),
        "last_eval": result.last_eval
        and {k: result.last_eval[k] for k in ("mean_return", "success_rate")},
    }
    print(json.dumps(summary))
    return 0


def _config_from_args(args: argparse.Namespace, preset_config) -> TrainConfig:
    config_class = algorithm(args.algo).config_class
    agent_fields = {f.name for f in dataclasses.fields(config_class)}
    other_fields = {f.name for c in config_classes() for f in dataclasses.fields(c)}
    agent: dict[str, Any] = {}
    for name in sorted(other_fields):
        value = getattr(args, name)
        if value is None:
            continue
        if name not in agent_fields:
            raise ValueError(f"{_option(name)} does not apply to --algo {args.algo}")
        agent[name] = value
    train = {
        f.name: getattr(args, f.name)
        for f in dataclasses.fields(TrainConfig)
        if f.name not in _STRUCTURAL
    }
    return preset_config(
        args.preset,
        task_id=args.task,
        algo=args.algo,
        total_steps=args.total_steps,
        agent=agent,
        **train,
    )


class ProgressBar(TrainingHook):
    """A tqdm bar over the session's steps: steps/s, success (or return), the applied weights."""

    def __init__(self) -> None:
        self.bar = None

    def on_training_start(self, trainer) -> None:
        from tqdm import tqdm

        self.bar = tqdm(
            total=trainer.config.total_steps,
            initial=trainer.step,
            unit="step",
            dynamic_ncols=True,
            mininterval=2.0,
        )

    def on_train_record(self, trainer, record, progress) -> None:
        self.bar.update(progress.step - self.bar.n)
        postfix = {"steps/s": f"{progress.steps_per_s:.0f}"}
        if progress.success_rate is not None:
            postfix["success"] = f"{progress.success_rate:.2f}"
        elif progress.mean_return is not None:
            postfix["return"] = f"{progress.mean_return:.1f}"
        if progress.weights:
            postfix.update({name: f"{w:.2f}" for name, w in progress.weights.items()})
        self.bar.set_postfix(postfix, refresh=False)

    def on_training_end(self, trainer) -> None:
        if self.bar is not None:
            self.bar.close()
