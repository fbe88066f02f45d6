"""Training throughput: our SAC/CAC update against a plain fp32 PyTorch SAC update, in one run.

    .venv/bin/python benchmarks/training_throughput.py [--quick] [--threads N]

The reference is written here, CleanRL style (two separate critic MLPs, plain Adam, no
autocast), with the backbone of the `paper` preset (the ACE code's model/model.py and
model/algorithm.py: 3 hidden layers, ELU then ReLU, log std clamped into [-20, 2]; critics every
update, actor, temperature and target critics every 2nd), so it does the same algorithmic work
per update as ours. Both sample from the same replay buffer of Meta-World hammer's sizes
(39 observations, 4 actions). Ours runs as training runs it (bf16 autocast with fp32 Q heads
where the hardware has bf16, else fp32), compiled (`compile_losses`), and either in fp32 and with
bf16 Q heads (native bf16: the gain of bf16, the cost of the fp32 heads) or with bf16 forced (no
native bf16: what emulated bf16 would cost). Variants run in interleaved rounds, each round
starting at the next variant, so that load from other processes on the shared cores and a
variant's place in the order hit all of them alike; each figure is the median over rounds.
Then the parts of one env step, and the trainer end to end against a plain CleanRL-style loop.
Last line of output: one JSON object with every figure.
"""

from __future__ import annotations

import argparse
import dataclasses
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

from cac_explain.agents import CausalSAC, ReplayBuffer, SACConfig, native_bf16
from cac_explain.runs.run_info import machine_description
from cac_explain.training import preset_config

OBS_DIM, ACT_DIM = 39, 4  # metaworld/hammer-v3
SIZES = ((512, 512), (256, 256))  # (hidden width, batch size); 512/512 is paper Table 1
DEPTH = 3  # hidden layers, as SACConfig's default
POLICY_EVERY = 2  # actor, temperature and targets every 2nd update, as SACConfig's default
NATIVE_BF16 = native_bf16(torch.device("cpu"))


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


def our_variants(hidden: int, batch_size: int) -> dict[str, CausalSAC]:
    """Our agent as training runs it ("ours": bf16 where the hardware has it, else fp32),
    compiled, and: with native bf16, in fp32 and with bf16 Q heads (the cost of the fp32 heads);
    without, with bf16 forced (what emulated bf16 would cost)."""
    base = SACConfig(hidden_sizes=(hidden,) * DEPTH, batch_size=batch_size)
    configs = {"ours": base, "ours_compiled": dataclasses.replace(base, compile_losses=True)}
    if NATIVE_BF16:
        configs["ours_fp32"] = dataclasses.replace(base, bf16=False)
        configs["ours_bf16_q_head_bf16"] = dataclasses.replace(base, critic_head_fp32=False)
    else:
        # "ours" already runs fp32 here (a bf16 request falls back to it), so an "ours_fp32"
        # would time the same computation twice.
        configs["ours_bf16_emulated"] = base
    agents = {name: CausalSAC(OBS_DIM, ACT_DIM, config, seed=0) for name, config in configs.items()}
    if not NATIVE_BF16:
        agents["ours_bf16_emulated"].bf16 = True
    for agent in agents.values():
        agent.set_causal_weights(np.array([2.0, 1.0, 0.5, 0.5]))  # CAC's work, not SAC's
    return agents


def update_throughput(args: argparse.Namespace) -> dict:
    """Updates/s of the reference and of our variants at each size, in interleaved rounds."""
    replay = filled_replay()
    generator = torch.Generator().manual_seed(0)
    results = {}
    for hidden, batch_size in SIZES:
        reference = ReferenceSAC(hidden)
        variants = {
            "reference_fp32": lambda ref=reference, b=batch_size: ref.update(
                *replay.sample(b, generator)
            ),
            **{
                name: lambda a=agent, b=batch_size: a.update(replay.sample(b, generator))
                for name, agent in our_variants(hidden, batch_size).items()
            },
        }
        for update in variants.values():
            for _ in range(3):  # compiles the compiled variant; the first steps of all
                update()
            updates_per_second(update, args.warmup)
        rounds: dict[str, list[float]] = {name: [] for name in variants}
        names = list(variants)
        for index in range(args.rounds):
            # Each round starts at the next variant: a place in the order that runs faster or
            # slower (measured: up to 8 % between two copies of one agent) then hits all alike.
            for name in names[index % len(names) :] + names[: index % len(names)]:
                rounds[name].append(updates_per_second(variants[name], args.seconds))
        medians = {name: statistics.median(rates) for name, rates in rounds.items()}
        row = {f"{name}_updates_per_s": round(rate, 2) for name, rate in medians.items()}
        for name in medians:
            if name != "reference_fp32":
                row[f"{name}_vs_reference"] = round(medians[name] / medians["reference_fp32"], 2)
        results[f"h{hidden}_b{batch_size}"] = row
        print(
            f"{hidden:>6} {batch_size:>6} "
            + " ".join(
                f"{name.removeprefix('ours_') if name != 'ours' else 'ours'}"
                f" {rate:.1f}" + ("" if name == "reference_fp32" else
                                  f" ({medians[name] / medians['reference_fp32']:.2f}x)")
                for name, rate in medians.items()
            ),
            flush=True,
        )  # fmt: skip
    return {"updates": results}


def step_breakdown(args: argparse.Namespace) -> dict:
    """Microseconds per env step of each part of the trainer's step on hammer-v3 (fast preset):
    the suite env's own step (physics and Meta-World's reward), our Task wrapper around it,
    acting, storing, sampling and the update; the remainder of the trainer's measured step is
    bookkeeping (`end_to_end`)."""
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE

    from cac_explain.envs import make

    fast = preset_config("fast", task_id="metaworld/hammer-v3").agent_config()
    rng = np.random.default_rng(0)
    # Both with the fixed configuration of seed 0 (the trainer's default task variation).
    suite_env = ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE["hammer-v3-goal-observable"](seed=0)
    task = make("metaworld/hammer-v3", seed=0, max_episode_steps=200)
    agent = CausalSAC(OBS_DIM, ACT_DIM, fast, seed=0)
    replay = filled_replay(transitions=2000)
    generator = torch.Generator().manual_seed(0)
    observation = np.zeros(OBS_DIM, np.float32)
    action = np.zeros(ACT_DIM, np.float32)

    def episodes(env, step):
        count = 0

        def one_step():
            nonlocal count
            count += 1
            if count % 200 == 1:
                env.reset()
            step(rng.uniform(-1.0, 1.0, ACT_DIM).astype(np.float32))

        return one_step

    parts = {
        "suite_env_step": (episodes(suite_env, suite_env.step), 2000),
        "task_step": (episodes(task, task.step), 2000),
        "act": (lambda: agent.act(observation), 2000),
        "replay_add": (lambda: replay.add(observation, action, 0.0, observation, False), 2000),
        "replay_sample": (lambda: replay.sample(fast.batch_size, generator), 2000),
        "update": (lambda: agent.update(replay.sample(fast.batch_size, generator)), 200),
    }
    figures = {}
    for name, (call, count) in parts.items():
        call()
        started = time.perf_counter()
        for _ in range(count):
            call()
        figures[f"{name}_us"] = 1e6 * (time.perf_counter() - started) / count
    print(
        "per env step (us): "
        + ", ".join(f"{name.removesuffix('_us')} {us:.0f}" for name, us in figures.items())
    )
    return {"step_breakdown": figures}


def reference_loop_steps_per_s(steps: int, starts: int, hidden: int, batch_size: int) -> float:
    """CleanRL's sac_continuous_action.py loop on Meta-World hammer-v3 (the suite's own env class,
    200-step episodes as ACE's envs/make_env.py): eager fp32, one `ReferenceSAC` update per env
    step after `starts`, a NumPy replay buffer, actions from the actor's sample. Env steps/s
    once updates run."""
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE

    # One configuration for every episode, the suite's default and our trainer's `fixed`.
    env = ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE["hammer-v3-goal-observable"](seed=0)
    agent = ReferenceSAC(hidden)
    rng = np.random.default_rng(0)
    buffer = {
        "obs": np.zeros((steps, OBS_DIM), np.float32),
        "actions": np.zeros((steps, ACT_DIM), np.float32),
        "rewards": np.zeros(steps, np.float32),
        "next_obs": np.zeros((steps, OBS_DIM), np.float32),
        "terminated": np.zeros(steps, np.float32),
    }
    obs, _ = env.reset()
    episode_step, started = 0, 0.0
    for step in range(steps):
        if step == starts + 1:
            started = time.perf_counter()
        if step < starts:
            action = rng.uniform(-1.0, 1.0, ACT_DIM).astype(np.float32)
        else:
            with torch.no_grad():
                action = agent.actor.sample(torch.as_tensor(obs, dtype=torch.float32)[None])[0]
            action = action[0].numpy()
        next_obs, reward, terminated, truncated, _ = env.step(action)
        episode_step += 1
        for name, value in zip(buffer, (obs, action, reward, next_obs, terminated), strict=True):
            buffer[name][step] = value
        if terminated or truncated or episode_step >= 200:
            obs, _ = env.reset()
            episode_step = 0
        else:
            obs = next_obs
        if step >= starts:
            index = rng.integers(0, step + 1, batch_size)
            agent.update(*(torch.as_tensor(column[index]) for column in buffer.values()))
    return (steps - starts - 1) / (time.perf_counter() - started)


def end_to_end(args: argparse.Namespace) -> dict:
    """Env steps/s of the real trainer on hammer-v3 with the fast preset, CAC against SAC (same
    seed and networks), and of the plain reference loop at the same sizes, in one run; the
    causal step's share of CAC's wall time. SAC here records no weights, so CAC's wall over
    SAC's is the whole cost of causal discovery; the full run keeps the paper's proportion (one
    causal step of N_c = 5000 per 5000 env steps), --quick does not (I = N_c = 1000)."""
    import tempfile

    from cac_explain.runs import open_run
    from cac_explain.training import Trainer

    steps, starts, interval, log_every = (
        (1500, 500, 1000, 250) if args.quick else (6000, 1000, 5000, 500)
    )
    fast = preset_config("fast", task_id="metaworld/hammer-v3").agent_config()
    figures: dict = {
        "reference_env_steps_per_s": reference_loop_steps_per_s(
            steps, starts, fast.hidden_sizes[0], fast.batch_size
        )
    }
    # Twice each, in the order CAC, SAC, SAC, CAC, the faster run of each kept: drift in what
    # else the machine does (or in its clock) then hits both algorithms alike.
    for algo in ("cac", "sac", "sac", "cac"):
        with tempfile.TemporaryDirectory() as folder:
            config = preset_config(
                "fast",
                task_id="metaworld/hammer-v3",
                algo=algo,
                total_steps=steps,
                random_steps=starts,
                learning_starts=starts,
                causal_interval=interval,
                causal_samples=interval,
                record_causal_weights=False,
                eval_episodes=0,
                checkpoint_every=steps,
                train_log_every=log_every,
                torch_threads=torch.get_num_threads(),
            )
            result = Trainer(config, f"{folder}/run").run()
            train = open_run(f"{folder}/run").train_scalars
            if figures.get(f"{algo}_wall_s", float("inf")) <= result.wall_seconds:
                continue
            # Steps/s once updates run (the warm-up window without updates is left out).
            updating = train[train["step"] > starts + log_every]
            figures[f"{algo}_env_steps_per_s"] = float(updating["steps_per_s"].median())
            figures[f"{algo}_wall_s"] = result.wall_seconds
            figures[f"{algo}_causal_share"] = result.causal_seconds / result.wall_seconds
    figures["cac_wall_over_sac"] = figures["cac_wall_s"] / figures["sac_wall_s"]
    figures["cac_speedup_vs_reference"] = (
        figures["cac_env_steps_per_s"] / figures["reference_env_steps_per_s"]
    )
    print(
        f"end to end, hammer-v3, fast preset, {steps} steps: "
        f"reference loop {figures['reference_env_steps_per_s']:.1f} env steps/s, "
        f"CAC {figures['cac_env_steps_per_s']:.1f} "
        f"({figures['cac_speedup_vs_reference']:.2f}x), "
        f"SAC {figures['sac_env_steps_per_s']:.1f}; CAC wall / SAC wall "
        f"{figures['cac_wall_over_sac']:.3f}; causal step {100 * figures['cac_causal_share']:.2f}% "
        "of CAC's wall time"
    )
    return figures


MEASUREMENTS: list[Callable[[argparse.Namespace], dict]] = [
    update_throughput,
    step_breakdown,
    end_to_end,
]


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
    machine = machine_description()
    print(
        f"{machine['cpu']}, {machine['logical_cpus']} logical CPUs; native bf16: {NATIVE_BF16} "
        f"(so 'ours' runs in {'bf16' if NATIVE_BF16 else 'fp32'})"
    )
    print("hidden  batch  updates/s of each variant (x: over the plain fp32 reference)")
    summary = {
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "quick": args.quick,
        "machine": machine,
        "native_bf16": NATIVE_BF16,
    }
    for measurement in MEASUREMENTS:
        summary.update(measurement(args))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
