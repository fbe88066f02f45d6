"""The loop of Algorithm 1: collect, store, causal discovery every I steps, update, evaluate,
checkpoint; resumable from the newest checkpoint of its run directory.

Steps are counted in environment steps. With `s` steps done:
* for the first `random_steps` steps the actions are uniform random, the policy's after;
* every `causal_interval` steps the N_c newest transitions give new causal weights (CAC applies
  them from the next update on; SAC and TD3 only record them);
* once the replay holds more than `learning_starts` transitions, `updates_per_step` gradient
  updates follow each env step (by default from one batch on, well inside the random warm-up,
  as in ACE's main_causal.py);
* every `eval_every` steps, `eval_episodes` deterministic episodes;
* every `checkpoint_every` steps (and at the end), a policy checkpoint and a resume state.

Hooks (`training/hooks.py`, SB3's callbacks as the model) see each record as it is written.

The causal step runs inline (inline keeps runs reproducible): with the reward as a sink one fit
takes ~10 ms and the default 40 bootstrap refits ~0.5 s, every 5000 steps; docs/training.md has
the measured share of training.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from cac_explain.agents import AgentState, ReplayBuffer, make_agent, resolve_device
from cac_explain.causal.step import causal_step_record
from cac_explain.causal.terms import offers_term_fits
from cac_explain.envs import SUCCESS_KEY, make
from cac_explain.envs.seeding import episode_seed
from cac_explain.runs import RunWriter
from cac_explain.runs.config import TrainConfig
from cac_explain.training.evaluation import evaluate
from cac_explain.training.hooks import Progress, TrainingHook
from cac_explain.training.reward_terms import RewardTermLog


@dataclass
class TrainResult:
    run_dir: Path
    steps: int
    wall_seconds: float
    causal_seconds: float
    last_eval: dict[str, Any] | None
    interrupted: bool = False


class Trainer:
    """Trains one run. `Trainer(config, run_dir).run()` starts it; `Trainer.resume(run_dir)`
    continues it after a crash or an interrupt from its newest checkpoint."""

    def __init__(
        self,
        config: TrainConfig,
        run_dir: str | Path,
        *,
        hooks: Sequence[TrainingHook] = (),
        _writer: RunWriter | None = None,
    ) -> None:
        self.hooks = list(hooks)
        self.device = resolve_device(config.device)
        if config.torch_threads and self.device.type == "cpu":
            torch.set_num_threads(config.torch_threads)
        self.task = make(config.task_id, **config.task_options())
        self.eval_task = make(config.task_id, **config.task_options(evaluation=True))
        obs_dim = self.task.observation_space.shape[0]
        act_dim = self.task.action_space.shape[0]
        self.agent = make_agent(
            config.algo,
            obs_dim,
            act_dim,
            config.agent_config(),
            device=self.device,
            seed=config.seed,
        )
        self.config = config = self._record_precision(config, resuming=_writer is not None)
        # The full capacity even for short runs (untouched pages cost no memory), so a resumed run
        # may extend its budget without re-laying the ring.
        self.replay = ReplayBuffer(config.replay_capacity, obs_dim, act_dim, self.device)
        self.sample_generator = torch.Generator(device=self.device)
        self.sample_generator.manual_seed(config.seed + 1)
        self.rng = np.random.default_rng(config.seed)  # warm-up actions
        # The reward's terms where the task declares them and the causal method fits them
        # (`causal.terms`: not ACE's raw computation, not DAGMA), kept for D_c's per-term fits.
        self.declared_terms = self.task.reward_terms
        self.term_log = (
            RewardTermLog(self.declared_terms.names, config.causal_samples)
            if self.declared_terms is not None
            and (config.weights_applied or config.record_causal_weights)
            and offers_term_fits(config.causal_method, config.causal_prior)
            else None
        )
        self.writer = _writer or RunWriter.create(
            run_dir,
            task_id=config.task_id,
            algo=config.algo,
            config=config.to_dict(),
            seed=config.seed,
            action_names=self.task.action_names,
            observation_names=self.task.observation_names,
            reward_terms=None if self.term_log is None else self.declared_terms.to_record(),
        )
        self.run_dir = self.writer.path
        self.step = 0
        self.episode = 0
        self.causal_seconds = 0.0
        # Training wall time of earlier sessions up to the resumed checkpoint, so a resumed run's
        # `wall_seconds` counts its whole training (compute-time comparisons, paper Fig. 8).
        # None: resumed from a state written before this was recorded; then none is written.
        self.wall_seconds_before: float | None = 0.0
        self._session_start = time.perf_counter()
        self.current_weights = np.ones(act_dim)
        self.last_eval: dict[str, Any] | None = None
        self.last_checkpoint_step = -1
        self._stop_requested = False

    def _record_precision(self, config: TrainConfig, *, resuming: bool) -> TrainConfig:
        """The config with `agent.bf16` as the run trains, not as asked: a bf16 request runs in
        fp32 where the hardware lacks bf16 (`native_bf16`), and run.json says so. A run keeps
        its precision: one that trained in bf16 does not continue in fp32 on such a machine,
        where its numerics would change mid-run without a trace in its configuration."""
        agent_config = config.agent_config()
        if agent_config.bf16 == self.agent.bf16:
            return config
        if resuming:
            raise ValueError(
                f"this run trained with bf16 matmuls (agent.bf16 in its run.json), and this "
                f"{self.device.type} has no native bf16 (AMX, AVX512-BF16 or a bf16 CUDA GPU): "
                "continued here it would switch to fp32 mid-run; resume it on a machine with bf16"
            )
        return dataclasses.replace(config, agent=dataclasses.replace(agent_config, bf16=False))

    def request_stop(self) -> None:
        """Stop after the current step, with a checkpoint; safe to call from a signal handler."""
        self._stop_requested = True

    @classmethod
    def resume(
        cls,
        run_dir: str | Path,
        *,
        total_steps: int | None = None,
        hooks: Sequence[TrainingHook] = (),
    ) -> Trainer:
        """Continue a run; `total_steps` extends (or shortens) its budget from run.json."""
        writer, state = RunWriter.resume(run_dir)
        try:
            config = TrainConfig.from_dict(writer.config)
            if total_steps is not None:
                config = dataclasses.replace(config, total_steps=total_steps)
            trainer = cls(config, run_dir, hooks=hooks, _writer=writer)
            if state is not None:
                trainer._load_state(state.tensors, state.extra)
        except BaseException:
            writer.close()
            raise
        return trainer

    # ------------------------------------------------------------------------------ the loop
    def run(self) -> TrainResult:
        """Algorithm 1 (CAC paper, App. F), one environment step per iteration."""
        config = self.config
        self._begin_session()
        for hook in self.hooks:
            hook.on_training_start(self)
        try:
            while self.step < config.total_steps:  # for each environment step t
                self._collect()  # collect data with pi_theta, add it to D and D_c
                if self.step % config.causal_interval == 0:  # every I environment steps:
                    self._causal_step()  # B_{a->r|s} from the N_c newest transitions
                if self.step > config.learning_starts:  # for each gradient step:
                    self._gradient_steps()  # Q_phi by Eq. E.1, then pi_theta by Eq. 2.1
                self._log_evaluate_and_checkpoint()
                if self._stop_requested:
                    self.checkpoint()
                    break
        except KeyboardInterrupt:
            self.checkpoint()  # an interrupt keeps everything up to the current step
            raise
        finally:
            self.writer.close()
            for hook in self.hooks:
                hook.on_training_end(self)
        return TrainResult(
            run_dir=self.run_dir,
            steps=self.step,
            wall_seconds=time.perf_counter() - self._session_start,
            causal_seconds=self.causal_seconds,
            last_eval=self.last_eval,
            interrupted=self.step < config.total_steps,
        )

    # ------------------------------------------------------------------------------ the steps
    def _begin_session(self) -> None:
        self._session_start = time.perf_counter()
        self._window = (self._session_start, self.step)  # steps/s since the last train record
        self._finished_returns: list[float] = []
        self._finished_successes: list[bool] = []
        self._scalars: dict[str, Any] = {}
        self._start_episode()

    def _start_episode(self) -> None:
        self._observation, _ = self.task.reset(seed=episode_seed(self.config.seed, self.episode))
        self._episode_return, self._episode_success = 0.0, False

    def _collect(self) -> None:
        """One environment step: a uniform random action for the first `random_steps`, the
        policy's sample after; the transition goes into the replay buffer, whose newest N_c
        rows are the local buffer D_c."""
        if self.step < self.config.random_steps:
            action = self.rng.uniform(-1.0, 1.0, self.task.action_space.shape[0]).astype(np.float32)
        else:
            action = self.agent.act(self._observation)
        next_observation, reward, terminated, truncated, info = self.task.step(action)
        self.replay.add(self._observation, action, reward, next_observation, terminated)
        if self.term_log is not None:
            self.term_log.add(self.declared_terms.values(info))
        self.step += 1
        self._episode_return += reward
        self._episode_success = self._episode_success or bool(info.get(SUCCESS_KEY, False))
        if terminated or truncated:
            self._finished_returns.append(self._episode_return)
            self._finished_successes.append(self._episode_success)
            self.episode += 1
            self._start_episode()
        else:
            self._observation = next_observation

    def _gradient_steps(self) -> None:
        for _ in range(self.config.updates_per_step):
            batch = self.replay.sample(self.agent.config.batch_size, self.sample_generator)
            self._scalars = self.agent.update(batch)

    def _log_evaluate_and_checkpoint(self) -> None:
        config = self.config
        if self.step % config.train_log_every == 0:
            now = time.perf_counter()
            window_start, window_step = self._window
            steps_per_s = (self.step - window_step) / max(now - window_start, 1e-9)
            self._window = (now, self.step)
            self._log_train(
                self._scalars, steps_per_s, self._finished_returns, self._finished_successes
            )
            self._finished_returns, self._finished_successes = [], []
        if config.eval_episodes and self.step % config.eval_every == 0:
            self.last_eval = evaluate(
                self.agent,
                self.eval_task,
                config.eval_episodes,
                episode_seed(config.seed, 0, evaluation=True),
            )
            record = {"step": self.step, **self.last_eval}
            self.writer.append_eval(record)
            for hook in self.hooks:
                hook.on_evaluation(self, record)
        if self.step % config.checkpoint_every == 0 or self.step == config.total_steps:
            self.checkpoint()

    # ------------------------------------------------------------------------------ pieces
    def _causal_step(self) -> None:
        config = self.config
        applies = config.weights_applied
        if not (applies or config.record_causal_weights):
            return
        started = time.perf_counter()
        observations, actions, rewards = self.replay.newest(config.causal_samples)
        terms = None if self.term_log is None else self.term_log.by_name(len(rewards))
        fields, result = causal_step_record(
            observations,
            actions,
            rewards,
            self.task.observation_names,
            method=config.causal_method,
            prior=config.causal_prior,
            bootstrap=config.causal_bootstrap,
            level=config.causal_ci_level,
            random_state=[config.seed, self.step],  # reproducible across resumes
            terms=terms,
        )
        record: dict[str, Any] = {"step": self.step, "applied": applies, **fields}
        self.causal_seconds += time.perf_counter() - started
        if applies:
            self.agent.set_causal_weights(result.weights)
            self.current_weights = result.weights
        self.writer.append_timeline(record)
        for hook in self.hooks:
            hook.on_causal_step(self, record)

    def _log_train(
        self,
        scalars: dict[str, Any],
        steps_per_s: float,
        episode_returns: list[float],
        episode_successes: list[bool],
    ) -> None:
        record: dict[str, Any] = {
            "step": self.step,
            "steps_per_s": steps_per_s,
            "episodes": self.episode,
            "updates": self.agent.num_updates,
            "causal_seconds_total": self.causal_seconds,
            # bf16 as run, not as asked: `config.bf16` applies only where the hardware has it.
            "bf16_matmuls": float(self.agent.bf16),
            **scalars,
        }
        if self.wall_seconds_before is not None:
            record["wall_seconds"] = self._wall_seconds()
        if episode_returns:
            record["episode_return"] = float(np.mean(episode_returns))
            if self.task.has_success:
                record["episode_success"] = float(np.mean(episode_successes))
        self.writer.append_train(record)
        if self.hooks:
            progress = self._progress(steps_per_s)
            for hook in self.hooks:
                hook.on_train_record(self, record, progress)

    def _wall_seconds(self) -> float:
        assert self.wall_seconds_before is not None
        return self.wall_seconds_before + time.perf_counter() - self._session_start

    def _progress(self, steps_per_s: float) -> Progress:
        weights = None
        if self.config.weights_applied:
            weights = dict(zip(self.task.action_names, self.current_weights.tolist(), strict=True))
        return Progress(
            step=self.step,
            total_steps=self.config.total_steps,
            steps_per_s=steps_per_s,
            success_rate=None if self.last_eval is None else self.last_eval["success_rate"],
            mean_return=None if self.last_eval is None else self.last_eval["mean_return"],
            weights=weights,
        )

    # ------------------------------------------------------------------------------ checkpoints
    def checkpoint(self) -> None:
        """A policy checkpoint and a resume state at the current step (once per step)."""
        if self.step <= self.last_checkpoint_step:
            return
        self.writer.save_policy(
            self.step, self.agent.policy_state_dict(), {"policy": self.agent.policy_config()}
        )
        agent_state = self.agent.state_dict()
        tensors = {f"agent.{k}": v for k, v in agent_state.tensors.items()}
        tensors.update({f"replay.{k}": v for k, v in self.replay.state_dict().items()})
        if self.term_log is not None:
            tensors.update({f"terms.{k}": v for k, v in self.term_log.state_dict().items()})
        tensors["sample_generator"] = self.sample_generator.get_state()
        extra = {
            "step": self.step,
            "episode": self.episode,
            "causal_seconds": self.causal_seconds,
            "current_weights": self.current_weights.tolist(),
            "agent_meta": agent_state.meta,
            "numpy_rng": _jsonable_rng_state(self.rng.bit_generator.state),
            "last_eval": self.last_eval,
        }
        if self.wall_seconds_before is not None:
            extra["wall_seconds"] = self._wall_seconds()
        self.writer.save_resume_state(self.step, tensors, extra)
        self.last_checkpoint_step = self.step
        for hook in self.hooks:
            hook.on_checkpoint(self, self.step)

    def _load_state(self, tensors: dict[str, torch.Tensor], extra: dict[str, Any]) -> None:
        def part(prefix: str) -> dict[str, torch.Tensor]:
            return {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}

        self.agent.load_state_dict(AgentState(tensors=part("agent."), meta=extra["agent_meta"]))
        self.replay.load_state_dict(part("replay."))
        # A state written before terms were kept has none: the log starts empty, and the term
        # fits of the next N_c steps record that D_c's older terms are missing.
        if self.term_log is not None and (terms := part("terms.")):
            self.term_log.load_state_dict(terms)
        self.sample_generator.set_state(tensors["sample_generator"])
        self.rng.bit_generator.state = _rng_state_from_json(extra["numpy_rng"])
        self.step = int(extra["step"])
        self.episode = int(extra["episode"])
        self.causal_seconds = float(extra["causal_seconds"])
        self.current_weights = np.asarray(extra["current_weights"], dtype=np.float64)
        self.last_eval = extra.get("last_eval")
        self.wall_seconds_before = extra.get("wall_seconds")
        self.last_checkpoint_step = self.step


def _jsonable_rng_state(state: dict[str, Any]) -> dict[str, Any]:
    # PCG64's 128-bit integers exceed what JSON readers elsewhere keep exactly: store as strings.
    inner = state["state"]
    return {
        **state,
        "state": {"state": str(inner["state"]), "inc": str(inner["inc"])},
    }


def _rng_state_from_json(state: dict[str, Any]) -> dict[str, Any]:
    inner = state["state"]
    return {**state, "state": {"state": int(inner["state"]), "inc": int(inner["inc"])}}
