"""Runs of agents trained elsewhere: Stable-Baselines3 checkpoints (`sb3.import_sb3`), their
causal weights computed post hoc from each checkpoint's own rollouts."""
