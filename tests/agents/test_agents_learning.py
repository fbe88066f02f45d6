"""Evidence that bf16 autocast does not hurt learning: CAC with bf16 (where the CPU has it; fp32
elsewhere, see `native_bf16`) and plain fp32 SAC both learn Reacher-v5 (two action dimensions,
so CAC's weights matter) within the same short budget.

The loop here is the minimal one (no causal discovery: CAC runs with fixed non-uniform weights);
Algorithm 1 in full lives in cac_explain.training.
"""

import gymnasium as gym
import numpy as np
import pytest
import torch

from cac_explain.agents import ReplayBuffer, SACConfig, make_agent

STEPS, LEARNING_STARTS, EVAL_EPISODES = 6000, 1000, 10
CONFIG = dict(hidden_sizes=(256, 256), batch_size=256)


def evaluate(agent, seed):
    """(mean return, mean fingertip-target distance over each episode's last 10 steps)."""
    env = gym.make("Reacher-v5")
    returns, distances = [], []
    for episode in range(EVAL_EPISODES):
        obs, _ = env.reset(seed=seed + episode)
        done, total, tail = False, 0.0, []
        while not done:
            obs, reward, terminated, truncated, info = env.step(agent.act(obs, deterministic=True))
            total += reward
            tail = [*tail[-9:], -info["reward_dist"]]
            done = terminated or truncated
        returns.append(total)
        distances.append(np.mean(tail))
    return float(np.mean(returns)), float(np.mean(distances))


def train(algo, bf16, seed=0):
    env = gym.make("Reacher-v5")
    agent = make_agent(algo, 10, 2, SACConfig(**CONFIG, bf16=bf16), seed=seed)
    if algo == "cac":
        agent.set_causal_weights(np.array([1.4, 0.6]))
    replay = ReplayBuffer(STEPS, 10, 2)
    generator = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    for step in range(STEPS):
        if step < LEARNING_STARTS:
            action = rng.uniform(-1, 1, 2)
        else:
            action = agent.act(obs, deterministic=False)
        next_obs, reward, terminated, truncated, _ = env.step(action)
        replay.add(obs, action, reward, next_obs, terminated)  # truncation still bootstraps
        obs = next_obs
        if terminated or truncated:
            obs, _ = env.reset()
        if step >= LEARNING_STARTS:
            agent.update(replay.sample(agent.config.batch_size, generator))
    return agent


@pytest.mark.slow
def test_cac_with_bf16_and_sac_fp32_both_learn_reacher():
    untrained = evaluate(make_agent("sac", 10, 2, SACConfig(**CONFIG)), seed=100)
    cac_bf16 = evaluate(train("cac", bf16=True), seed=100)
    sac_fp32 = evaluate(train("sac", bf16=False), seed=100)
    for name, (ret, distance) in {
        "untrained": untrained,
        "CAC bf16": cac_bf16,
        "SAC fp32": sac_fp32,
    }.items():
        print(f"Reacher-v5 {name}: return {ret:.2f}, final distance to target {distance:.3f}")
    # Learning shows as the return: with the paper preset's networks (Xavier init, zero biases)
    # the untrained arm barely moves, ending about as near the target as a trained one, so the
    # distance alone no longer tells. Measured here (seeded, reproducible): untrained -28.3,
    # CAC bf16 -10.1, SAC fp32 -9.9 after 5000 updates; a short budget, so the bar is a clear
    # improvement, not a solved task.
    for trained in (cac_bf16, sac_fp32):
        assert trained[0] > untrained[0] + 0.3 * abs(untrained[0])
    assert abs(cac_bf16[0] - sac_fp32[0]) < 0.25 * abs(untrained[0])
    assert abs(cac_bf16[1] - sac_fp32[1]) < 0.5 * untrained[1]
