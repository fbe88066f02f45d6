"""Training throughput: our SAC/CAC update against a plain fp32 PyTorch SAC update, in one run.

    .venv/bin/python benchmarks/training_throughput.py [--quick] [--threads N]

The reference is written here, CleanRL style (two separate critic MLPs, plain Adam, no
autocast), with the backbone of the `paper` preset (the ACE code's model/model.py and
model/algorithm.py: 3 hidden layers, ELU then ReLU, log std clamped into [-20, 2]; critics every
update, actor, temperature and target critics every 2nd), so it does the same algorithmic work
per update as ours. Both sample from the same replay buffer of Meta-World hammer's sizes
(39 observations, 4 actions). Ours runs in fp32, with bf16 autocast (fp32 Q heads, the default),
and with bf16 Q heads too, which gives the cost of the fp32 heads. Variants run in interleaved
rounds so that load from other processes on the shared cores hits all of them alike; each figure
is the median over rounds.
Last line of output: one JSON object with every figure.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cac_explain.agents import CausalSAC, ReplayBuffer, SACConfig

OBS_DIM, ACT_DIM = 39, 4  # metaworld/hammer-v3
SIZES = ((512, 512), (256, 256))  # (hidden width, batch size); 512/512 is paper Table 1
DEPTH = 3  # hidden layers, as SACConfig's default
POLICY_EVERY = 2  # actor, temperature and targets every 2nd update, as SACConfig's default


# --------------------------------------------------------------------------- plain fp32 reference
def reference_mlp(inputs: int, hidden: int) -> nn.Sequential:
    layers: list[nn.Module] = [nn.Linear(inputs, hidden), nn.ELU()]
    for _ in range(DEPTH - 1):
        layers += [nn.Linear(hidden, hidden), nn.ReLU()]
    return nn.Sequential(*layers)


class ReferenceSoftQ(nn.Module):
    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.net = nn.Sequential(reference_mlp(OBS_DIM + ACT_DIM, hidden), nn.Linear(hidden, 1))

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, action], 1))


class ReferenceActor(nn.Module):
    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.trunk = reference_mlp(OBS_DIM, hidden)
        self.mean = nn.Linear(hidden, ACT_DIM)
        self.log_std = nn.Linear(hidden, ACT_DIM)

    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.trunk(obs)
        log_std = self.log_std(h).clamp(-20.0, 2.0)
        normal = torch.distributions.Normal(self.mean(h), log_std.exp())
        u = normal.rsample()
        action = torch.tanh(u)
        log_prob = normal.log_prob(u) - torch.log(1 - action.pow(2) + 1e-6)
        return action, log_prob.sum(1, keepdim=True)


class ReferenceSAC:
    """SAC as most PyTorch code writes it (CleanRL's sac_continuous_action.py), on ACE's
    schedule (model/algorithm.py: the policy block runs when `updates % 2 == 0`)."""

    def __init__(self, hidden: int, gamma: float = 0.99, tau: float = 0.005) -> None:
        self.actor = ReferenceActor(hidden)
        self.qf1, self.qf2 = ReferenceSoftQ(hidden), ReferenceSoftQ(hidden)
        self.qf1_target, self.qf2_target = ReferenceSoftQ(hidden), ReferenceSoftQ(hidden)
        self.qf1_target.load_state_dict(self.qf1.state_dict())
        self.qf2_target.load_state_dict(self.qf2.state_dict())
        self.q_optimizer = torch.optim.Adam(
            list(self.qf1.parameters()) + list(self.qf2.parameters()), lr=3e-4
        )
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=3e-4)
        self.log_alpha = torch.zeros((), requires_grad=True)
        self.alpha_optimizer = torch.optim.Adam([self.log_alpha], lr=3e-4)
        self.target_entropy = -ACT_DIM
        self.gamma, self.tau, self.step = gamma, tau, 0

    def update(self, obs, actions, rewards, next_obs, terminated) -> None:
        alpha = self.log_alpha.exp().item()
        with torch.no_grad():
            next_action, next_log_pi = self.actor.sample(next_obs)
            min_q_next = (
                torch.min(
                    self.qf1_target(next_obs, next_action), self.qf2_target(next_obs, next_action)
                )
                - alpha * next_log_pi
            )
            target = rewards.flatten() + (1 - terminated.flatten()) * self.gamma * min_q_next.view(
                -1
            )
        qf1_loss = nn.functional.mse_loss(self.qf1(obs, actions).view(-1), target)
        qf2_loss = nn.functional.mse_loss(self.qf2(obs, actions).view(-1), target)
        self.q_optimizer.zero_grad()
        (qf1_loss + qf2_loss).backward()
        self.q_optimizer.step()

        if self.step % POLICY_EVERY == 0:
            pi, log_pi = self.actor.sample(obs)
            min_q_pi = torch.min(self.qf1(obs, pi), self.qf2(obs, pi))
            actor_loss = (alpha * log_pi - min_q_pi).mean()
            self.actor_optimizer.zero_grad()
            actor_loss.backward()
            self.actor_optimizer.step()

            alpha_loss = -(self.log_alpha * (log_pi.detach() + self.target_entropy)).mean()
            self.alpha_optimizer.zero_grad()
            alpha_loss.backward()
            self.alpha_optimizer.step()

            for net, target_net in ((self.qf1, self.qf1_target), (self.qf2, self.qf2_target)):
                for param, target_param in zip(
                    net.parameters(), target_net.parameters(), strict=True
                ):
                    target_param.data.copy_(
                        self.tau * param.data + (1 - self.tau) * target_param.data
                    )
        self.step += 1


# --------------------------------------------------------------------------- measurements
def filled_replay(seed: int = 0, transitions: int = 20_000) -> ReplayBuffer:
    rng = np.random.default_rng(seed)
    replay = ReplayBuffer(transitions, OBS_DIM, ACT_DIM)
    for _ in range(transitions):
        replay.add(
            rng.standard_normal(OBS_DIM),
            rng.uniform(-1, 1, ACT_DIM),
            rng.standard_normal(),
            rng.standard_normal(OBS_DIM),
            rng.random() < 0.01,
        )
    return replay


def updates_per_second(update: Callable[[], None], seconds: float) -> float:
    count, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        update()
        count += 1
    return count / elapsed


def update_throughput(args: argparse.Namespace) -> dict:
    """Updates/s of reference, ours in fp32 and ours with bf16 autocast, at each size."""
    replay = filled_replay()
    generator = torch.Generator().manual_seed(0)
    results = {}
    for hidden, batch_size in SIZES:
        reference = ReferenceSAC(hidden)
        hidden_sizes = (hidden,) * DEPTH
        ours = {
            name: CausalSAC(
                OBS_DIM,
                ACT_DIM,
                SACConfig(
                    hidden_sizes=hidden_sizes,
                    batch_size=batch_size,
                    bf16=bf16,
                    critic_head_fp32=head,
                ),
                seed=0,
            )
            for name, bf16, head in (
                ("ours_fp32", False, True),
                ("ours_bf16", True, True),
                ("ours_bf16_q_head_bf16", True, False),
            )
        }
        for agent in ours.values():
            agent.set_causal_weights(np.array([2.0, 1.0, 0.5, 0.5]))  # CAC's work, not SAC's
        variants = {
            "reference_fp32": lambda ref=reference, b=batch_size: ref.update(
                *replay.sample(b, generator)
            ),
            **{
                name: lambda a=agent, b=batch_size: a.update(replay.sample(b, generator))
                for name, agent in ours.items()
            },
        }
        for update in variants.values():
            updates_per_second(update, args.warmup)
        rounds: dict[str, list[float]] = {name: [] for name in variants}
        for _ in range(args.rounds):
            for name, update in variants.items():
                rounds[name].append(updates_per_second(update, args.seconds))
        medians = {name: statistics.median(rates) for name, rates in rounds.items()}
        key = f"h{hidden}_b{batch_size}"
        results[key] = {
            **{f"{name}_updates_per_s": round(rate, 2) for name, rate in medians.items()},
            "speedup_bf16_vs_reference": round(medians["ours_bf16"] / medians["reference_fp32"], 2),
            "speedup_fp32_vs_reference": round(medians["ours_fp32"] / medians["reference_fp32"], 2),
            # >1: the fp32 Q heads cost that factor of bf16 throughput.
            "fp32_q_head_cost": round(medians["ours_bf16_q_head_bf16"] / medians["ours_bf16"], 3),
        }
        row = results[key]
        print(
            f"{hidden:>6} {batch_size:>6} {row['reference_fp32_updates_per_s']:>10.1f}"
            f" {row['ours_fp32_updates_per_s']:>10.1f} {row['ours_bf16_updates_per_s']:>10.1f}"
            f" {row['speedup_fp32_vs_reference']:>9.2f}x {row['speedup_bf16_vs_reference']:>9.2f}x"
            f" {row['ours_bf16_q_head_bf16_updates_per_s']:>10.1f} {row['fp32_q_head_cost']:>9.3f}",
            flush=True,
        )
    return {"updates": results}


def end_to_end(args: argparse.Namespace) -> dict:
    """Env steps/s of the real trainer on hammer-v3, CAC against SAC (same seed and networks),
    and the causal step's share of CAC's wall time."""
    import tempfile

    from cac_explain.runs import open_run
    from cac_explain.training import Trainer, preset_config

    steps, starts, interval = (1500, 500, 500) if args.quick else (6000, 1000, 1000)
    figures: dict = {}
    for algo in ("cac", "sac"):
        with tempfile.TemporaryDirectory() as folder:
            config = preset_config(
                "fast",
                task_id="metaworld/hammer-v3",
                algo=algo,
                total_steps=steps,
                learning_starts=starts,
                causal_interval=interval,
                causal_samples=interval,
                record_causal_weights=False,
                eval_episodes=0,
                checkpoint_every=steps,
                train_log_every=interval,
                torch_threads=torch.get_num_threads(),
            )
            result = Trainer(config, f"{folder}/run").run()
            train = open_run(f"{folder}/run").train_scalars
            # Steps/s once updates run (the warm-up window without updates is left out).
            updating = train[train["step"] > starts + interval]
            figures[f"{algo}_env_steps_per_s"] = float(updating["steps_per_s"].median())
            figures[f"{algo}_wall_s"] = result.wall_seconds
            figures[f"{algo}_causal_share"] = result.causal_seconds / result.wall_seconds
    figures["cac_wall_over_sac"] = figures["cac_wall_s"] / figures["sac_wall_s"]
    print(
        f"end to end, hammer-v3, fast preset, {steps} steps: "
        f"CAC {figures['cac_env_steps_per_s']:.1f} env steps/s, "
        f"SAC {figures['sac_env_steps_per_s']:.1f}; CAC wall / SAC wall "
        f"{figures['cac_wall_over_sac']:.3f}; causal step {100 * figures['cac_causal_share']:.2f}% "
        "of CAC's wall time"
    )
    return figures


MEASUREMENTS: list[Callable[[argparse.Namespace], dict]] = [update_throughput, end_to_end]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short run (noisier figures)")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: all)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    args.warmup, args.seconds, args.rounds = (0.5, 0.7, 3) if args.quick else (2.0, 2.0, 5)
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, "
        f"obs {OBS_DIM}, act {ACT_DIM}; median of {args.rounds} interleaved rounds of "
        f"{args.seconds}s"
    )
    print(
        f"{'hidden':>6} {'batch':>6} {'ref fp32':>10} {'ours fp32':>10} {'ours bf16':>10}"
        f" {'fp32/ref':>10} {'bf16/ref':>10} {'bf16 head':>10} {'head cost':>9}   (updates/s)"
    )
    summary = {
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "quick": args.quick,
    }
    for measurement in MEASUREMENTS:
        summary.update(measurement(args))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
