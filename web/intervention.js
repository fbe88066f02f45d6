// The interventional check of the current checkpoint (POST/GET /api/runs/{id}/interventions):
// perturb one action dimension at a time with noise at the policy's own scale and set the change
// in return beside that stage's causal weights, with their Spearman rank correlation.

import { ApiError, getJSON, runPath } from "./api.js";
import { FONT, PLOT_CONFIG } from "./charts.js";
import { dimensionColor, formatNumber, formatStep } from "./format.js";

const POLL_MS = 1000;

export class InterventionPanel {
  constructor(card) {
    this.title = card.querySelector("#intervention-title");
    this.status = card.querySelector("#intervention-status");
    this.button = card.querySelector("#intervention-run");
    this.episodes = card.querySelector("#intervention-episodes");
    this.plot = card.querySelector("#intervention-plot");
    this.runId = null;
    this.step = null;
    this.poll = null;
    this.button.addEventListener("click", () => this.start());
    this.episodes.addEventListener("change", () => this.show(this.step, true));
  }

  url() {
    return `${runPath(this.runId)}/interventions?step=${this.step}&episodes=${this.episodes.value}`;
  }

  selectRun(runId) {
    this.runId = runId;
    this.step = null;
  }

  async show(step, force = false) {
    if (step === this.step && !force) return;
    clearTimeout(this.poll);
    this.step = step;
    Plotly.purge(this.plot);
    this.plot.hidden = true; // no empty axes until there is a result to draw
    if (step === null) {
      this.title.textContent = "";
      this.status.textContent = "no checkpoint yet";
      this.button.disabled = true;
      return;
    }
    this.title.textContent = `checkpoint ${formatStep(step)}`;
    this.button.disabled = false;
    await this.refresh();
  }

  async start() {
    this.button.disabled = true;
    try {
      await getJSON(this.url(), { method: "POST" });
    } catch (error) {
      this.status.textContent = error.message;
    }
    await this.refresh();
  }

  async refresh() {
    const asked = this.url();
    let job;
    try {
      job = await getJSON(asked);
    } catch (error) {
      if (error instanceof ApiError && error.status === 404) {
        this.status.textContent = "not checked yet: each dimension is perturbed in paired episodes (tens of seconds)";
        this.button.disabled = false;
        return;
      }
      this.status.textContent = error.message;
      return;
    }
    if (asked !== this.url()) return; // the slider moved on meanwhile
    if (job.state === "queued" || job.state === "running") {
      this.status.textContent = `${job.state}: ${job.episodes} episodes per dimension…`;
      this.button.disabled = true;
      this.poll = setTimeout(() => this.refresh(), POLL_MS);
      return;
    }
    this.button.disabled = false;
    if (job.state === "failed") {
      this.status.textContent = `the check failed: ${job.error}`;
      return;
    }
    this.draw(job.result);
  }

  draw(result) {
    const names = result.action_names;
    const rho = result.spearman_rho === null ? "undefined (constant weights or effects)"
      : `${formatNumber(result.spearman_rho, 2)} (exact p ${formatNumber(result.spearman_p, 2)})`;
    const stage = result.timeline_step === null ? "no causal interval yet"
      : `weights of step ${formatStep(result.timeline_step)}${result.weights_applied ? "" : " (recorded, not applied)"}`;
    this.status.textContent = `Spearman ρ(weight, |Δ return|) = ${rho} · ${stage} · ${result.settings.episodes} episodes, ${formatNumber(result.seconds, 2)} s`;
    this.plot.hidden = false;
    const colors = names.map((_, i) => dimensionColor(i));
    const traces = [{
      type: "bar", name: "causal weight", x: names, y: result.weights ?? names.map(() => null),
      marker: { color: colors }, offsetgroup: "w", hovertemplate: "%{x}: weight %{y:.3f}<extra></extra>",
    }, {
      type: "bar", name: "Δ return (95% CI)", x: names, y: result.return_effects, yaxis: "y2", offsetgroup: "e",
      marker: { color: colors, opacity: 0.45, line: { color: colors, width: 1.5 } },
      error_y: { type: "data", symmetric: false,
        array: result.return_ci.map(([, high], i) => high - result.return_effects[i]),
        arrayminus: result.return_ci.map(([low], i) => result.return_effects[i] - low) },
      hovertemplate: "%{x}: Δ return %{y:.1f}<extra></extra>",
    }];
    const layout = {
      font: FONT, margin: { l: 50, r: 60, t: 10, b: 40 }, barmode: "group", showlegend: true,
      legend: { orientation: "h", y: 1.15 }, yaxis: { title: { text: "causal weight" }, rangemode: "tozero" },
      yaxis2: { title: { text: "Δ return when perturbed" }, overlaying: "y", side: "right", zeroline: true },
    };
    Plotly.react(this.plot, traces, layout, PLOT_CONFIG);
  }
}
