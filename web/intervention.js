// The interventional check of the current checkpoint (POST/GET /api/runs/{id}/interventions):
// perturb one action dimension at a time with noise at the policy's own scale and set the change
// in return beside that stage's causal weights, with their Spearman rank correlation.

import { getJSON, runPath, withoutPolicy } from "./api.js";
import { FONT, PLOT_CONFIG, categoryTicks } from "./charts.js";
import { dimensionColor, formatNumber, formatStep } from "./format.js";
import { Panel } from "./panel.js";
import { debounce } from "./timers.js";

const POLL_MS = 1000;

export class InterventionPanel extends Panel {
  constructor(card) {
    super();
    this.title = card.querySelector("#intervention-title");
    this.status = card.querySelector("#intervention-status");
    this.firstCheckpoint = null; // the run's first checkpoint: what a step before it waits for
    this.summaries = new Map(); // run id -> its GET /api/runs entry
    this.button = card.querySelector("#intervention-run");
    this.episodes = card.querySelector("#intervention-episodes");
    this.plot = card.querySelector("#intervention-plot");
    this.runId = null;
    // The checkpoint shown: undefined before a view, null for an interval before any checkpoint.
    this.step = undefined;
    this.schedulePoll = debounce(() => this.followCheck().catch((error) => {
      this.status.textContent = error.message;
    }), POLL_MS);
    // Until the user picks a number of episodes the server chooses: a check stored in the run
    // at this checkpoint (a study's stage checks), else its default.
    this.episodesChosen = false;
    // Nothing to check before a run with a checkpoint is shown (an empty folder has none).
    this.button.disabled = true;
    this.button.addEventListener("click", () => this.start());
    this.episodes.addEventListener("change", () => {
      this.episodesChosen = true;
      this.showCheckpoint(this.step, true);
    });
  }

  url() {
    const episodes = this.episodesChosen ? `&episodes=${this.episodes.value}` : "";
    return `${runPath(this.runId)}/interventions?step=${this.step}${episodes}`;
  }

  runsListed(runs) {
    this.summaries = new Map(runs.map((run) => [run.id, run]));
  }

  selectRun(runId) {
    this.runId = runId;
    this.step = undefined;
  }

  show(view) {
    this.firstCheckpoint = view.first_checkpoint_step;
    return this.showCheckpoint(view.checkpoint_step);
  }

  async showCheckpoint(step, force = false) {
    if (step === this.step && !force) return;
    this.schedulePoll.cancel();
    this.step = step;
    Plotly.purge(this.plot);
    this.plot.hidden = true; // no empty axes until there is a result to draw
    if (step === null) {
      this.title.textContent = "";
      this.status.textContent = withoutPolicy(this.summaries.get(this.runId))
        ? "no policy to perturb: the run was imported without one"
        : this.firstCheckpoint === null ? "no checkpoint yet"
          : `no checkpoint at or before this step (the first is at ${formatStep(this.firstCheckpoint)})`;
      this.button.disabled = true;
      return;
    }
    this.title.textContent = `checkpoint ${formatStep(step)}`;
    this.button.disabled = false;
    await this.followCheck();
  }

  async start() {
    if (this.runId === null || this.step === null || this.step === undefined) return;
    this.button.disabled = true;
    try {
      await getJSON(this.url(), { method: "POST" });
    } catch (error) {
      this.status.textContent = error.message;
    }
    await this.followCheck();
  }

  // Asks where the check of the shown checkpoint stands, draws it once done, polls until then.
  async followCheck() {
    const asked = this.url();
    this.schedulePoll.cancel(); // one poll at a time, whoever asked
    let job;
    try {
      job = await getJSON(asked);
    } catch (error) {
      this.status.textContent = error.message;
      return;
    }
    if (asked !== this.url()) return; // the slider moved on meanwhile
    if (!this.episodesChosen) this.episodes.value = String(job.episodes);
    if (job.state === "not_started" || job.state === "cancelled") {
      this.status.textContent = "not checked yet: each dimension is perturbed in paired episodes (tens of seconds)";
      this.button.disabled = false;
      return;
    }
    if (job.state === "queued" || job.state === "running") {
      const where = job.state === "queued"
        ? `queued${job.ahead ? ` behind ${job.ahead} check${job.ahead > 1 ? "s" : ""}` : ""}`
        : `running: ${job.detail ?? "starting"} (${Math.round(100 * job.progress)} %)`;
      this.status.textContent = `${where} · ${job.episodes} episodes per dimension`;
      this.button.disabled = true;
      this.schedulePoll();
      return;
    }
    this.button.disabled = false;
    if (job.state === "failed") {
      this.status.textContent = `the check failed: ${job.error}`;
      return;
    }
    this.draw(job.result, job.detail);
  }

  draw(result, detail) {
    const names = result.action_names;
    const rho = result.spearman_rho === null ? "undefined (constant weights or effects)"
      : `${formatNumber(result.spearman_rho, 2)} (exact p ${formatNumber(result.spearman_p, 2)})`;
    const stage = result.timeline_step === null ? "no causal interval yet"
      : `weights of step ${formatStep(result.timeline_step)}${result.weights_applied ? "" : " (recorded, not applied)"}`;
    const stored = detail === "stored in the run" ? " (stored in the run)" : "";
    this.status.textContent = `Spearman ρ(weight, |Δ return|) = ${rho} · ${stage} · ${result.settings.episodes} episodes, ${formatNumber(result.seconds, 2)} s${stored}`;
    this.plot.hidden = false;
    const colors = names.map((_, i) => dimensionColor(i));
    // Two panels over one dimension axis, each on its own scale: weights near 1 and effects of
    // hundreds of return never share an axis. Each panel's title says what it shows.
    const traces = [{
      type: "bar", x: names, y: result.weights ?? names.map(() => null), marker: { color: colors },
      hovertemplate: "%{x}: weight %{y:.3f}<extra></extra>",
    }, {
      type: "bar", x: names, y: result.return_effects, xaxis: "x2", yaxis: "y2",
      marker: { color: colors, opacity: 0.55, line: { color: colors, width: 1.5 } },
      error_y: { type: "data", symmetric: false, color: "#444",
        array: result.return_ci.map(([, high], i) => high - result.return_effects[i]),
        arrayminus: result.return_ci.map(([low], i) => result.return_effects[i] - low) },
      hovertemplate: "%{x}: Δ return %{y:.1f}<extra></extra>",
    }];
    const weightsShown = result.weights_applied ? "causal weight" : "causal weight (not applied)";
    const layout = {
      font: FONT, margin: { l: 56, r: 12, t: 22, b: 10 }, showlegend: false, bargap: 0.35,
      grid: { rows: 2, columns: 1, pattern: "independent", roworder: "top to bottom", ygap: 0.28 },
      xaxis: { showticklabels: false, matches: "x2" },
      xaxis2: { automargin: true, ...categoryTicks(names, this.plot.clientWidth - 80) },
      yaxis: { rangemode: "tozero", zeroline: true, automargin: true, nticks: 4 },
      yaxis2: { zeroline: true, zerolinecolor: "#888", automargin: true, nticks: 5 },
      annotations: [
        { text: weightsShown, xref: "paper", yref: "paper", x: 0, y: 1, yanchor: "bottom", xanchor: "left", showarrow: false, font: { size: 11 } },
        { text: "Δ return when the dimension is perturbed (95% CI)", xref: "paper", yref: "y2 domain", x: 0, y: 1, yanchor: "bottom", xanchor: "left", showarrow: false, font: { size: 11 } },
      ],
    };
    Plotly.react(this.plot, traces, layout, PLOT_CONFIG);
  }
}
