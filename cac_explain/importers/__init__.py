"""Runs of agents and data from elsewhere, written as run folders every reader opens.

Each importer writes its run with `runs.RunWriter` and an `runs.config.ImportedRunConfig` (the
typed contract an import answers, as `TrainConfig` is for a run trained here):

* `ace.import_ace_csv`: the official ACE code's ``causal_weight.csv`` (the weights ACE applied).
* `sb3.import_sb3`: Stable-Baselines3 checkpoints, their causal weights computed post hoc from
  each checkpoint's own rollouts.
* `cleanrl.import_cleanrl`: CleanRL's TD3, DDPG and PPO models, likewise.
* `dataset.import_dataset`: a log of transitions (.npz, .csv, .parquet) or a Minari dataset,
  weights per window of N_c transitions in the data's order.

A new importer is a module here and a command module in `cli/` (docs/extending.md).
"""
