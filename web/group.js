// The seeds card: when the shown run is one seed of a group (the runs of one task and variant,
// GET /api/groups), the group's mean weights with their bootstrap band, each seed's own line
// (click its legend entry to show or hide it), the stages of the mean with the number of seeds
// that show each change, success over seeds, and a seed picker that the rest of the page follows.
// In the interventional check's card, the group's stage checks: the rank correlation of every
// (seed, stage) pair stored in the runs and their mean with its bootstrap interval over pairs (dark
// band) and over seeds (light, dotted).

import { getJSON, runPath, runStages } from "./api.js";
import { FONT, PLOT_CONFIG, cursorShape } from "./charts.js";
import { bandColor, dimensionColor, formatStepShort } from "./format.js";
import { downloadLink } from "./exports.js";
import { Latest } from "./latest.js";
import { Panel } from "./panel.js";
import { coalesce } from "./timers.js";

const MARGIN = { l: 52, r: 12, t: 12, b: 40 };
// While seeds train, the card is redrawn at most this often (each redraw recomputes the bands).
const REDRAW_MS = 10000;
const GROUP_FILES = [
  ["pdf", "figure .pdf"], ["pdf?size=double", "full width .pdf"], ["svg", ".svg"], ["png", ".png"],
  ["csv", "weights .csv"], ["txt", "stages .txt"],
];
const SEED_SYMBOLS = ["circle", "square", "diamond", "triangle-up", "x", "star", "cross", "pentagon"];

export class GroupPanel extends Panel {
  // `checksBox`: the group's stage checks, in the interventional check's card; `showRun(runId)`:
  // the page shows another seed's run (its own run picker does the same).
  constructor(card, checksBox, showRun) {
    super();
    this.card = card;
    this.checksBox = checksBox;
    this.checksTitle = checksBox.querySelector("#intervention-group-title");
    this.checksSentence = checksBox.querySelector("#intervention-group-sentence");
    this.checksPlot = checksBox.querySelector("#intervention-group-plot");
    this.title = card.querySelector("#group-title");
    this.seedPicker = card.querySelector("#group-seed");
    this.plot = card.querySelector("#group-plot");
    this.progress = card.querySelector("#group-progress");
    this.stages = card.querySelector("#group-stages");
    this.files = card.querySelector("#group-files");
    this.groups = [];
    this.marks = []; // the group's stage marks on its weights plot
    this.step = null; // the slider's step, marked on that plot
    this.names = new Map(); // run id -> its name, as the page's run picker lists it
    this.shown = null; // the group id on screen
    this.latest = new Latest(); // a newer selection wins over a slower earlier response
    this.scheduleRedraw = coalesce(() => {
      this.shown = null;
      this.selectRun(this.seedPicker.value);
    }, REDRAW_MS);
    this.seedPicker.addEventListener("change", () => showRun(this.seedPicker.value));
  }

  async runsListed(runs) {
    this.names = new Map(runs.map((run) => [run.id, run.name]));
    try {
      this.groups = await getJSON("/api/groups");
    } catch (error) {
      console.error("groups:", error);
    }
  }

  groupOf(runId) {
    return this.groups.find((group) => group.run_ids.includes(runId)) ?? null;
  }

  // The run a page opened without naming one shows: a group's median seed.
  defaultRun(runId) {
    return this.groupOf(runId)?.median_run_id ?? runId;
  }

  // A seed of the shown group grew (a live run): redraw the card soon.
  runGrew(summary) {
    const group = this.groups.find((g) => g.id === this.shown);
    if (group && group.run_ids.includes(summary.id)) this.scheduleRedraw();
  }

  selectRun(runId) {
    return this.showRun(runId).catch((error) => console.error("seeds card:", error));
  }

  async showRun(runId) {
    const group = this.groupOf(runId);
    this.card.hidden = group === null;
    if (group === null) {
      this.shown = null;
      await this.showRunChecks(runId, this.latest.begin());
      return;
    }
    this.seedPicker.replaceChildren(...group.run_ids.map((id, i) => {
      const option = document.createElement("option");
      option.value = id;
      const median = id === group.median_run_id ? " (median by final success)" : "";
      option.textContent = `seed ${group.seeds[i] ?? "?"}: ${this.names.get(id) ?? id}${median}`;
      return option;
    }));
    this.seedPicker.value = runId;
    if (this.shown === group.id) return;
    const ticket = this.latest.begin();
    const view = await getJSON(`/api/groups/${group.id}`);
    if (!this.latest.isCurrent(ticket)) return; // another run was picked meanwhile
    this.shown = group.id;
    const seeds = group.run_ids.length;
    this.title.textContent = `${group.task_id} · ${group.variant} · ${seeds} seeds, ` +
      `mean with its band (${view.interval}); each seed's own lines: click it in the legend`;
    await this.drawWeights(view);
    await this.drawProgress(view);
    this.checksBox.hidden = false;
    // The group's stages are cut on the mean over seeds: named "group stage k", never taken
    // for the shown run's "Stage k" under the slider.
    await this.drawChecks(view.checks, view.stages,
      `${view.group.variant}, ${view.group.run_ids.length} seeds`, "group stage");
    this.stages.replaceChildren(...view.stages.map((stage, i) => {
      const item = document.createElement("li");
      item.textContent = `Group stage ${i + 1}: ${stage.sentence}`;
      return item;
    }));
    // The group for a paper: what `cac-explain export RUN --what group` writes.
    const base = `/api/groups/${group.id}/export`;
    this.files.replaceChildren("For a paper: ", ...GROUP_FILES.map(([query, label]) =>
      downloadLink(`${base}.${query}`, label)));
  }

  drawWeights(view) {
    const traces = [];
    view.action_names.forEach((name, i) => {
      const color = dimensionColor(i);
      // The band: its upper edge, then the lower edge filled up to it.
      traces.push(
        { x: view.steps, y: view.high[name], mode: "lines", line: { width: 0 }, hoverinfo: "skip",
          legendgroup: name, showlegend: false },
        { x: view.steps, y: view.low[name], mode: "lines", line: { width: 0 }, fill: "tonexty",
          fillcolor: bandColor(color, 0.18), hoverinfo: "skip", legendgroup: name, showlegend: false },
        { x: view.steps, y: view.mean[name], mode: "lines", name, legendgroup: name,
          line: { color, width: 2.5 }, hovertemplate: `${name}: %{y:.3f} (mean)<extra></extra>` },
      );
    });
    // After every dimension, so that the legend lists the dimensions first, then the seeds: one
    // entry per seed (on its first dimension) shows or hides all its lines.
    Object.entries(view.per_seed).forEach(([runId, weights], s) => {
      view.action_names.forEach((name, i) => {
        traces.push({
          x: view.steps, y: weights[name], mode: "lines", name: `seed ${view.group.seeds[s]}`,
          legendgroup: `seed ${runId}`, showlegend: i === 0, visible: "legendonly",
          line: { color: dimensionColor(i), width: 1, dash: "dot" },
          hovertemplate: `${name}, seed ${view.group.seeds[s]}: %{y:.3f}<extra></extra>`,
        });
      });
    });
    const marks = view.stages.slice(1).map((stage) => ({
      type: "line", xref: "x", yref: "paper", x0: stage.start_step, x1: stage.start_step, y0: 0, y1: 1,
      line: { color: "#7a8190", width: 1, dash: "dash" },
    }));
    const labels = view.stages.slice(1).map((stage) => ({
      xref: "x", yref: "paper", x: stage.start_step, y: 1, yanchor: "bottom", showarrow: false,
      text: `${stage.seeds_showing} of ${stage.n_seeds}`, font: { size: 10, color: "#4a5160" },
    }));
    this.marks = marks;
    const layout = {
      font: FONT, margin: MARGIN, paper_bgcolor: "rgba(0,0,0,0)", plot_bgcolor: "#fff",
      xaxis: { title: { text: "env step" }, gridcolor: "#eef0f3" },
      yaxis: { title: { text: "weight" }, gridcolor: "#eef0f3", zeroline: false },
      legend: { orientation: "h", y: -0.25 }, shapes: this.shapes(), annotations: labels,
    };
    return Plotly.react(this.plot, traces, layout, PLOT_CONFIG);
  }

  // The group's stage marks and, as on the timeline, the slider's step.
  shapes() {
    return this.step === null ? this.marks : [...this.marks, cursorShape(this.step)];
  }

  moveTo(step) {
    this.step = step;
    if (this.plot.data) Plotly.relayout(this.plot, { shapes: this.shapes() });
  }

  // A run in no group: its own stage checks (one seed's stages), or one line saying none are
  // stored and how to store them. Each check names its stage by its index in the run's /stages.
  async showRunChecks(runId, ticket) {
    this.checksBox.hidden = true;
    const [own, { stages }] = await Promise.all([
      getJSON(`${runPath(runId)}/stage-checks`), runStages.get(runId),
    ]);
    if (!this.latest.isCurrent(ticket) || own.checks.expected === 0) return;
    this.checksBox.hidden = false;
    await this.drawChecks(own.checks, stages, "this run's stages, one seed");
  }

  drawChecks(checks, stages, title, kind = "stage") {
    this.checksTitle.textContent = title +
      (checks.weights_applied === false ? " · weights recorded, not applied" : "");
    if (checks.done === 0) {
      this.checksSentence.textContent = `no stage checks stored yet (${checks.expected} ` +
        "(seed, stage) pairs to check): `cac-explain stage-checks FOLDER` runs and stores them";
      this.checksPlot.hidden = true;
      return Promise.resolve();
    }
    this.checksSentence.textContent = checks.sentence;
    this.checksPlot.hidden = false;
    const rated = checks.pairs.filter((pair) => pair.rho !== null);
    const seeds = [...new Set(rated.map((pair) => pair.run_id))];
    // Seeds by marker shape in one ink: the page's colours already stand for action dimensions.
    // Numbered from 1, as the timeline's "Stage k of n" numbers them.
    const label = (index) => {
      const stage = stages[index];
      return `${kind} ${index + 1}<br>${formatStepShort(stage.start_step)}-${formatStepShort(stage.end_step)}`;
    };
    const traces = seeds.map((runId, s) => {
      const pairs = rated.filter((pair) => pair.run_id === runId);
      return {
        x: pairs.map((pair) => label(pair.stage)), y: pairs.map((pair) => pair.rho),
        mode: "markers", type: "scatter", name: `seed ${pairs[0].seed ?? "?"}`,
        marker: { size: 9, color: "#1d2330", symbol: SEED_SYMBOLS[s % SEED_SYMBOLS.length] },
        hovertemplate: pairs.map((pair) =>
          `seed ${pair.seed}, checkpoint ${pair.checkpoint}: ρ %{y:.2f}<extra></extra>`),
      };
    });
    const shapes = [{ type: "line", xref: "paper", x0: 0, x1: 1, y0: 0, y1: 0, line: { color: "#7a8190", width: 1 } }];
    if (checks.seed_ci) {
      // Whole seeds resampled: the wider, honest interval when a seed's stages agree with each
      // other more than with the other seeds'.
      shapes.push({ type: "rect", xref: "paper", x0: 0, x1: 1, y0: checks.seed_ci[0], y1: checks.seed_ci[1],
        fillcolor: bandColor("#1d2330", 0.05), line: { color: "#9aa1ad", width: 1, dash: "dot" } });
    }
    if (checks.ci) {
      shapes.push(
        { type: "rect", xref: "paper", x0: 0, x1: 1, y0: checks.ci[0], y1: checks.ci[1],
          fillcolor: bandColor("#1d2330", 0.1), line: { width: 0 } },
        { type: "line", xref: "paper", x0: 0, x1: 1, y0: checks.mean_rho, y1: checks.mean_rho,
          line: { color: "#1d2330", width: 2, dash: "dash" } },
      );
    }
    // Legend entries for the bands (shapes have none): empty traces drawn as their swatches.
    const swatch = (name, fill, edge) => ({
      x: [null], y: [null], mode: "markers", type: "scatter", name, hoverinfo: "skip",
      marker: { symbol: "square", size: 12, color: fill, line: { color: edge, width: 1 } },
    });
    if (checks.ci) traces.push(swatch("mean, 95% CI over pairs", bandColor("#1d2330", 0.25), "#1d2330"));
    if (checks.seed_ci) traces.push(swatch(`over seeds (${checks.seed_interval})`, bandColor("#1d2330", 0.08), "#9aa1ad"));
    const layout = {
      font: FONT, margin: MARGIN, paper_bgcolor: "rgba(0,0,0,0)", plot_bgcolor: "#fff",
      // One full slot per stage, so that the first and last labels stay inside the plot.
      xaxis: { gridcolor: "#eef0f3", categoryorder: "array", categoryarray: stages.map((_, i) => label(i)),
        range: [-0.5, stages.length - 0.5] },
      yaxis: { title: { text: "Spearman ρ" }, range: [-1.1, 1.1], gridcolor: "#eef0f3", zeroline: false },
      legend: { orientation: "h", y: 1.15 }, shapes,
    };
    return Plotly.react(this.checksPlot, traces, layout, PLOT_CONFIG);
  }

  drawProgress(view) {
    // Success where the task has it: the evaluations' (one episode repeated, under a fixed task
    // configuration) and the training episodes' since each evaluation; else the return.
    const success = view.progress.success_rate;
    const bands = success
      ? [["evaluation success (deterministic)", success, "#1d2330"],
        ["training-episode success", view.progress.training_success, "#b8860b"],
        ["post hoc: stochastic, own configuration", view.progress.posthoc_stochastic, "#2e7d32"],
        ["post hoc: deterministic, held-out configurations", view.progress.posthoc_held_out, "#8e24aa"]]
      : [["mean return", view.progress.mean_return, "#1d2330"]];
    const shown = bands.filter(([, band]) => band);
    this.progress.hidden = !shown.length;
    if (!shown.length) return Promise.resolve();
    const traces = shown.flatMap(([name, band, color]) => [
      { x: band.steps, y: band.high, mode: "lines", line: { width: 0 }, hoverinfo: "skip",
        legendgroup: name, showlegend: false },
      { x: band.steps, y: band.low, mode: "lines", line: { width: 0 }, fill: "tonexty",
        fillcolor: bandColor(color, 0.12), hoverinfo: "skip", legendgroup: name, showlegend: false },
      // Post hoc points are a few checkpoints: markers, where the evaluations are a line.
      { x: band.steps, y: band.mean, mode: band.steps.length > 3 ? "lines" : "lines+markers",
        name: `${name} (mean over seeds)`, legendgroup: name,
        line: { color, width: 2 }, hovertemplate: `${name} at step %{x}: %{y:.3f}<extra></extra>` },
    ]);
    const layout = {
      font: FONT, margin: MARGIN, paper_bgcolor: "rgba(0,0,0,0)", plot_bgcolor: "#fff",
      xaxis: { title: { text: "env step" }, gridcolor: "#eef0f3" },
      // A rate keeps its whole scale: a run that never succeeded reads as a line along 0, not
      // as the middle of an axis from -1 to 1.
      yaxis: { title: { text: success ? "success rate" : "mean return" }, gridcolor: "#eef0f3",
        zeroline: false, ...(success ? { range: [-0.03, 1.05], dtick: 0.25 } : {}) },
      showlegend: success !== undefined, legend: { orientation: "h", y: -0.35 },
    };
    return Plotly.react(this.progress, traces, layout, PLOT_CONFIG);
  }
}
