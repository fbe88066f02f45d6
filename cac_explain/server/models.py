"""Response models of the dashboard API: what each endpoint promises, shown in /docs.

The explain layer's results (`Stage`, `GroupStage`, `StagePair`, `StageChecks`,
`InterventionResult`) are served as they are: they are pydantic models themselves, defined once
in `cac_explain.explain`.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

from cac_explain.explain.groups import GroupStage
from cac_explain.explain.intervention import InterventionResult
from cac_explain.explain.stage_checks import StageChecks
from cac_explain.explain.stages import Stage


class ErrorMessage(BaseModel):
    detail: str = Field(description="what was wrong with the request, in words")


class RunSummary(BaseModel):
    id: str = Field(description="opaque id of the run on this server; use it in every other URL")
    name: str = Field(description="the run directory's name")
    task_id: str
    algo: str
    seed: int | None
    action_names: list[str]
    total_steps: int | None = Field(description="the configured length of the run")
    last_step: int | None = Field(description="the newest step written to any stream")
    intervals: int = Field(description="causal intervals on the timeline so far")
    evaluations: int
    checkpoints: int
    version: int = Field(description="bumped each time the run grows; see /api/events")
    training: bool = Field(False, description="a trainer is writing the run right now")
    provenance: str | None = Field(
        None, description="where a run our trainer did not write came from (null: ours)"
    )
    error: str | None = Field(description="why the run could not be read lately, if it could not")


class RunDetail(RunSummary):
    observation_names: list[str]
    reward_component_names: list[str] = Field(description="the task's progress signals")
    config: dict
    created: str | None
    warnings: list[str] = Field(description="corrupt lines the reader skipped")


class Timeline(BaseModel):
    """Column-oriented: one list per dimension, aligned with ``steps`` (ready for plot traces)."""

    steps: list[int]
    step_unit: str = Field(
        "environment steps",
        description="what the steps count: environment steps, or for an imported dataset its "
        "transitions or the values of the column its windows were grouped by",
    )
    action_names: list[str]
    weights: dict[str, list[float]] = Field(description="action name -> weight per interval")
    weights_lo: dict[str, list[float | None]] | None = Field(
        None, description="lower end of each weight's bootstrap interval (null: none recorded)"
    )
    weights_hi: dict[str, list[float | None]] | None = Field(
        None, description="upper end of each weight's bootstrap interval"
    )
    ci_level: float | None = Field(None, description="the intervals' level, e.g. 0.9")
    applied: list[bool | None] = Field(description="whether the agent used the interval's weights")
    fallback_reasons: list[str | None] = Field(description="why an interval fell back to uniform")


class EvalMetrics(BaseModel):
    steps: list[int]
    mean_return: list[float | None]
    success_rate: list[float | None] = Field(description="null where the suite has no success")
    reward_components: dict[str, list[float | None]] = Field(
        description="progress signal name -> mean over the evaluation episodes"
    )
    training_episodes: list[int] = Field(
        description="training episodes that ended after the evaluation before, up to this one"
    )
    training_success: list[float | None] = Field(
        description="the share of those training episodes that succeeded; null where none ended "
        "or the suite has no success"
    )


class PosthocProtocol(BaseModel):
    """One protocol's post hoc evaluations (`cac-explain evaluate`), per evaluated checkpoint."""

    steps: list[int]
    episodes: list[int] = Field(description="episodes played at the checkpoint")
    successes: list[int | None] = Field(description="of them, those that succeeded; null where "
                                        "the task has no success signal")  # fmt: skip
    mean_return: list[float]


class PosthocEvaluations(BaseModel):
    """The checkpoints replayed after training: ``stochastic`` (the policy's own sampling on the
    run's configuration) and ``held-out`` (the deterministic policy on configurations no run
    trained on); empty where none was run."""

    protocols: dict[str, PosthocProtocol]


class Exploration(BaseModel):
    """The paper's mechanism made visible: how much each action dimension still explores."""

    steps: list[int]
    algo: str
    action_names: list[str]
    weights_applied: bool = Field(
        description="true for CAC; SAC and TD3 runs record causal weights without using them"
    )
    alpha: list[float | None] = Field(description="the temperature at each train record")
    entropy: list[float | None] = Field(description="the policy entropy, summed over dimensions")
    weighted_entropy: list[float | None] = Field(description="H_c: each dimension's times w")
    entropy_per_dim: dict[str, list[float | None]] = Field(
        description="action name -> -E[log pi(a_i|s)] on the actor's batch (null: not recorded)"
    )
    log_std_per_dim: dict[str, list[float | None]] = Field(
        description="action name -> mean log std of the pre-tanh Gaussian"
    )


class RewardTermsDeclared(BaseModel):
    """What the run's task declares of its reward's terms (`envs.RewardTerms`)."""

    names: list[str]
    components: dict[str, str] = Field(
        description="term -> the key the task reports its value under"
    )
    combination: str = Field(description="how the terms make the reward, in words")
    additive: bool = Field(
        description="true: the reward is the terms' weighted sum, so the split decomposes the "
        "total; false: they combine otherwise (hammer's product), and the split is by term, not "
        "a sum"
    )
    source: str = Field(description="the suite's file the declaration was read from")


class FitColumns(BaseModel):
    """One reward's causal fit (the total or a term) at each step of a source, column-oriented:
    each list aligned with the source's ``steps``, each dict action name -> one value per step
    (null: not fitted there, or no interval recorded)."""

    weights: dict[str, list[float | None]]
    weights_lo: dict[str, list[float | None]] = Field(
        description="lower end of the weight's bootstrap interval over the resamples of the "
        "step's transitions (not over seeds)"
    )
    weights_hi: dict[str, list[float | None]]
    coefficients: dict[str, list[float | None]] = Field(
        description="the raw action -> reward coefficients, in the reward's units per unit of "
        "action: what terms compare by (a term's weights follow its range)"
    )
    coefficients_lo: dict[str, list[float | None]]
    coefficients_hi: dict[str, list[float | None]]
    n_failed_resamples: list[int | None]
    fallback_reasons: list[str | None] = Field(
        description="why a fit has no numbers: a NaN or constant term, a total that fell back, "
        "a term not fitted at that step"
    )


class TermColumns(FitColumns):
    variance_share: list[float | None] = Field(
        description="corr(term, reward)^2 over the transitions: the share of the reward's "
        "variance a linear function of the term accounts for (shares need not sum to 1)"
    )
    variance_share_lo: list[float | None]
    variance_share_hi: list[float | None]


class TermFitSeries(BaseModel):
    """The reward-term fits of one source, one entry per step: ``training`` (the run's causal
    steps, on D_c) or ``post hoc`` (a checkpoint's own exploring rollouts, `cac-explain
    term-weights`)."""

    steps: list[int] = Field(description="training: the causal steps; post hoc: the checkpoints")
    n_samples: list[int | None] = Field(description="N_c: the transitions each fit rests on")
    n_resamples: list[int | None] = Field(
        description="the bootstrap's resamples of those transitions (null: no intervals)"
    )
    ci_level: list[float | None] = Field(description="the intervals' level, e.g. 0.9")
    method: list[str | None]
    total: FitColumns = Field(description="the total reward's fit on the same transitions")
    terms: dict[str, TermColumns] = Field(description="term name -> its fit, declared order")


class RewardTermsView(BaseModel):
    """The reward's declared terms and, per source and step, each term's causal weights."""

    action_names: list[str]
    declared: RewardTermsDeclared | None = Field(
        description="the task's declaration: run.json's, else the one its post hoc fits used "
        "(null: neither records one)"
    )
    reason: str | None = Field(description="why the run has no term fits (null: it has some)")
    training: TermFitSeries
    post_hoc: TermFitSeries


class Checkpoint(BaseModel):
    step: int


class StageList(BaseModel):
    source: Literal["detected", "none"] = Field(
        description="'detected': stages found by cac_explain.explain; 'none': no detector "
        "installed or too few intervals, so the slider steps through the intervals alone"
    )
    reason: str | None = Field(description="why there are no detected stages")
    stages: list[Stage]


class DimensionWeight(BaseModel):
    name: str
    weight: float
    weight_lo: float | None = Field(None, description="bootstrap interval of the weight")
    weight_hi: float | None = None
    coefficient: float | None = Field(description="the reward row of the adjacency, this action")


class ObservationCoefficient(BaseModel):
    name: str
    coefficient: float


class ObservationEffect(BaseModel):
    """A standardized effect on the reward: reward sds per sd of the column (or level/change)."""

    name: str
    kind: str = Field(description="single, level, change (a quantity and its previous frame) "
                      "or group (columns the data shows to be collinear)")  # fmt: skip
    value: float
    lo: float | None = Field(description="bootstrap interval (null: none recorded)")
    hi: float | None


class EvalPoint(BaseModel):
    step: int
    mean_return: float | None
    success_rate: float | None


class IntervalView(BaseModel):
    """Everything the panels show at one slider position."""

    step: int
    index: int = Field(description="position of the interval on the timeline, from 0")
    weights: list[DimensionWeight]
    top_observations: list[ObservationCoefficient] = Field(
        description="the raw observation -> reward coefficients largest in magnitude, largest first"
    )
    top_effects: list[ObservationEffect] | None = Field(
        None,
        description="the standardized, de-collinearised effects largest in magnitude (null: the "
        "run recorded none; then the raw coefficients are all there is)",
    )
    ci_level: float | None = None
    n_resamples: int | None = None
    n_samples: int | None
    method: str | None
    fallback_reason: str | None
    evaluation: EvalPoint | None = Field(description="the latest evaluation at or before step")
    checkpoint_step: int | None = Field(
        description="the policy shown for this step: the latest checkpoint at or before it; "
        "null when none is that early"
    )
    first_checkpoint_step: int | None = Field(
        description="the run's first checkpoint (null without one): what a step before it waits for"
    )
    stage: Stage | None = Field(description="the detected stage holding step, if any")


class RunEvent(BaseModel):
    """The data of one server-sent event."""

    kind: Literal["run", "runs"] = Field(
        description="'run': a run grew (summary attached); 'runs': the list of runs changed"
    )
    run: RunSummary | None = None


class RenderJob(BaseModel):
    id: str
    state: Literal["queued", "running", "done", "failed", "cancelled"]
    progress: float = Field(description="0..1")
    phase: str | None = Field(None, description="recording (the rollout) or rendering (frames)")
    ahead: int | None = Field(None, description="render jobs queued before this one")
    error: str | None


class SceneStatus(BaseModel):
    available: bool = Field(description="whether this server can record and render at all")
    reason: str | None = Field(description="why not, when it cannot")
    checkpoint_step: int
    recorded: bool = False
    rendered: bool = Field(False, description="frames are cached and can be fetched")
    n_frames: int | None = None
    width: int | None = None
    height: int | None = None
    episode_return: float | None = None
    succeeded: bool | None = None
    reset_seed: int | None = Field(
        None, description="the episode's reset seed: the run's first evaluation episode's"
    )
    policy_dtype: str | None = Field(
        None, description="how the replayed checkpoint stores its weights (null: not recorded)"
    )
    job: RenderJob | None = Field(None, description="the background job, while not rendered")


class RolloutData(BaseModel):
    """Per-step series of one recorded rollout, aligned with its frames."""

    checkpoint_step: int
    n_frames: int
    actions: dict[str, list[float]] = Field(description="action name -> value per frame")
    rewards: list[float]
    reward_components: dict[str, list[float]]
    success: list[bool] | None


class ViserScene(BaseModel):
    page: str = Field(description="the 3D view's page on this server (its websocket beside it)")
    checkpoint_step: int
    frame: int


class ComparedRun(BaseModel):
    run_id: str | None = Field(description="the run's id on this server")
    run: str = Field(description="its folder, with as many parents as tell the compared runs apart")
    task_id: str
    variant: str = Field(description="the algorithm and the hyperparameters its runs differ in")
    algo: str
    seed: int | None
    last_eval_step: int | None
    final_success_rate: float | None
    final_return: float | None
    final_training_success: float | None = Field(
        description="the share of the training episodes that ended in the same window that "
        "succeeded"
    )
    final_stochastic_success: float | None = Field(
        None,
        description="the post hoc episodes of the stochastic policy on the run's own "
        "configuration at the checkpoints in the same window (cac-explain evaluate)",
    )
    final_held_out_success: float | None = Field(
        None,
        description="the post hoc episodes of the deterministic policy on held-out "
        "configurations at the checkpoints in the same window",
    )
    score: float | None = Field(description="what the aggregates score, in [0, 1]")


class ComparisonCurve(BaseModel):
    """A variant's learning curve on a task: mean over seeds and its band."""

    task_id: str
    variant: str
    metric: Literal["success_rate", "training_success", "mean_return"]
    n_seeds: int
    interval: str = Field(description='the band: "seeds\' range", or e.g. "95% CI"')
    steps: list[int]
    mean: list[float | None]
    low: list[float | None]
    high: list[float | None]


class AggregateEstimate(BaseModel):
    variant: str
    metric: str = Field(description="Median, IQM, Mean or Optimality Gap (rliable)")
    estimate: float
    low: float
    high: float
    n_tasks: int
    n_runs: int
    interval: str = Field(
        description='"seeds\' range" (below the seed count at which a bootstrap interval '
        'covers: the metric of each task\'s lowest and highest runs), or e.g. "95% CI"'
    )


class ImprovementProbability(BaseModel):
    variant_x: str
    variant_y: str
    probability: float = Field(description="P(X > Y), averaged over tasks")
    low: float
    high: float
    interval: str = Field(
        description="what [low, high] is: a percentile bootstrap interval, "
        "each variant's seeds resampled, and whether it under-covers"
    )
    n_x: int = Field(description="the fewest seeds of X on a task")
    n_y: int


class SeedsNeeded(BaseModel):
    """A power analysis of two variants' final scores on a task (two-sided Student t-test at
    level 0.05, 80 % power; Colas et al. 2018)."""

    task_id: str
    variant_x: str
    variant_y: str
    n_x: int
    n_y: int
    mean_x: float
    mean_y: float
    pooled_sd: float | None
    detectable_difference: float | None = Field(
        description="the smallest difference of mean scores these seeds detect with 80 % power"
    )
    seeds_for_0_1: int | None = Field(description="seeds per variant for a difference of 0.1")
    seeds_for_0_2: int | None
    seeds_for_0_3: int | None


class ComputeTime(BaseModel):
    task_id: str
    variant: str
    n_runs: int
    steps: float
    wall_hours: float | None
    wall_hours_std: float | None
    causal_hours: float | None
    wall_hours_per_1m_steps: float | None


class ComparisonView(BaseModel):
    """Runs grouped by task and variant: curves, the paper's Fig. 4 aggregates, Fig. 8 times."""

    run_ids: list[str]
    score_metric: Literal["success_rate", "return"]
    budget_steps: dict[str, int] = Field(description="per task: the step budget of its scores")
    settings: dict
    warnings: list[str]
    tasks: list[str]
    variants: list[str]
    runs: list[ComparedRun]
    curves: list[ComparisonCurve]
    aggregates: list[AggregateEstimate]
    improvement: list[ImprovementProbability]
    seeds_needed: list[SeedsNeeded]
    compute_time: list[ComputeTime]
    files: list[str] = Field(description="names to GET under /api/comparison/files/")


class SweepTrialView(BaseModel):
    trial_id: str
    task_id: str
    algo: str
    seed: int
    overrides: dict
    status: Literal["pending", "running", "finished", "failed"]
    checkpoint_step: int
    total_steps: int
    run_id: str | None = Field(description="the trial's run on this server, once it has one")
    error: str | None


class SweepView(BaseModel):
    name: str
    created: str
    grid: dict
    counts: dict[str, int] = Field(description="trials per status")
    trials: list[SweepTrialView]


class InterventionJob(BaseModel):
    """An interventional check (docs/intervention.md); ``result`` once ``state`` is done."""

    run_id: str
    step: int = Field(description="the checkpoint checked")
    episodes: int
    noise_scale: float
    max_episode_steps: int | None
    seed: int
    state: Literal["not_started", "queued", "running", "done", "failed", "cancelled"] = Field(
        description="not_started: nobody asked for this check yet (POST starts it)"
    )
    progress: float = Field(0.0, description="0..1, the share of rollouts done")
    detail: str | None = Field(None, description="e.g. '12 of 25 rollouts'")
    ahead: int | None = Field(None, description="checks queued before this one")
    error: str | None
    result: InterventionResult | None = Field(
        description="once done: per dimension the effects on return and reward with their "
        "intervals, the stage's weights, Spearman rho and p"
    )


class GroupSummary(BaseModel):
    """Runs of one task and variant over seeds (the variant as `cac-explain compare` names it)."""

    id: str = Field(description="opaque id of the group on this server")
    task_id: str
    variant: str = Field(description="the algorithm and what sets its runs apart, e.g. 'cac'")
    run_ids: list[str] = Field(description="its runs, by seed")
    seeds: list[int | None]
    median_run_id: str = Field(
        description="the run of the median seed by final success (then return): the default "
        "for the scene, the interval view and the interventional check"
    )


class Band(BaseModel):
    steps: list[int]
    mean: list[float]
    low: list[float]
    high: list[float]


class RunStageChecks(BaseModel):
    """The stage checks stored at the starts of a run's own stages (those of
    /api/runs/{id}/stages; each pair's `stage` indexes them), aggregated over its stages."""

    run_id: str
    checks: StageChecks


class GroupView(BaseModel):
    """The group's timeline: mean weights over seeds with a band (the seeds' range, or from
    MIN_SEEDS_FOR_CI seeds a bootstrap interval with seeds resampled) at
    the causal steps every seed has, each seed's weights, stages, and the progress metrics."""

    group: GroupSummary
    steps: list[int]
    action_names: list[str]
    level: float = Field(description="level of the bands, e.g. 0.9")
    interval: str = Field(
        description='what the bands are: "seeds\' range" below the seed count at which a '
        'bootstrap interval covers (compare.aggregates.MIN_SEEDS_FOR_CI), else e.g. "90% CI"'
    )
    mean: dict[str, list[float]]
    low: dict[str, list[float]]
    high: dict[str, list[float]]
    per_seed: dict[str, dict[str, list[float]]] = Field(description="run id -> action -> weights")
    stages: list[GroupStage]
    progress: dict[str, Band] = Field(
        description="over seeds, at the evaluation steps: success_rate, training_success (the "
        "share of training episodes that succeeded since the evaluation before) and mean_return; "
        "at the checkpoints every seed has them for, the post hoc success (cac-explain "
        "evaluate): posthoc_stochastic and posthoc_held_out"
    )
    checks: StageChecks


class ExportOption(BaseModel):
    what: str = Field(description="timeline, curves, stages or rollout")
    format: str
    media_type: str
    filename: str = Field(description="the name the download is saved under")
    url: str = Field(description="GET it for the file; add ?size=double for the wide version")
    needs_rendering: bool = Field(
        description="shows rollouts: 409 until their frames are rendered (see /scenes)"
    )
    menu: str | None = Field(
        None, description="the heading the page's Export menu lists it under (null: not listed)"
    )
    label: str | None = Field(None, description="its entry in that menu")
    sizes: list[str] = Field(description="the menu's entries: one per size (single, double)")
