// The timeline card: the causal weights over training, with their bootstrap bands, the success
// and return of the evaluations (and the post hoc ones), the reward's components on request
// ("progress signals"), the detected stages as bands and a cursor at the slider's step. A click
// on the plot moves the slider there.

import { getJSON, runPath } from "./api.js";
import { PLOT_CONFIG, moveCursor, stepPlotLayout, textPx } from "./charts.js";
import { bandColor, dimensionColor } from "./format.js";
import { Latest } from "./latest.js";
import { Panel } from "./panel.js";

// Each weight's bootstrap interval as a band behind its line (runs that recorded one).
function weightBands(timeline) {
  if (!timeline.weights_lo || !timeline.weights_hi) return [];
  const level = timeline.ci_level ? `${Math.round(timeline.ci_level * 100)}% ` : "";
  return timeline.action_names.flatMap((name, i) => [
    {
      type: "scatter", mode: "lines", x: timeline.steps, y: timeline.weights_hi[name],
      line: { width: 0 }, showlegend: false, hoverinfo: "skip", legendgroup: "bands",
    },
    {
      type: "scatter", mode: "lines", x: timeline.steps, y: timeline.weights_lo[name],
      line: { width: 0 }, fill: "tonexty", fillcolor: bandColor(dimensionColor(i), 0.16),
      name: `${name} ${level}CI`, showlegend: false, hoverinfo: "skip", legendgroup: "bands",
    },
  ]);
}

// The post hoc protocols of `cac-explain evaluate` (docs/evaluation.md), as the timeline names them.
const POSTHOC_SIGNALS = [
  ["stochastic", "post hoc: stochastic policy, own configuration", "circle-open"],
  ["held-out", "post hoc: deterministic, held-out configurations", "x-thin-open"],
];

function timelineTraces(timeline, metrics, showSignals) {
  const traces = weightBands(timeline);
  traces.push(...timeline.action_names.map((name, i) => ({
    type: "scatter",
    mode: timeline.steps.length > 60 ? "lines" : "lines+markers",
    name,
    x: timeline.steps,
    y: timeline.weights[name],
    line: { color: dimensionColor(i), width: 2 },
    marker: { size: 5 },
    legendgroup: "weights",
    hovertemplate: `${name}: %{y:.3f}<extra>step %{x:,}</extra>`,
  })));
  const hasSuccess = metrics.success_rate.some((value) => value !== null);
  if (hasSuccess) {
    // Every success signal is named by what it measures: this one is the deterministic policy's
    // training-time evaluation, under a fixed task configuration one episode repeated.
    traces.push({
      type: "scatter", mode: "lines+markers", name: "evaluation success (deterministic)", x: metrics.steps,
      y: metrics.success_rate, yaxis: "y2", legendgroup: "eval",
      line: { color: "#222", width: 1.5, dash: "dash" }, marker: { size: 6, symbol: "diamond" },
      hovertemplate: "evaluation success (deterministic policy): %{y:.2f}<extra>step %{x:,}</extra>",
    });
  }
  for (const [protocol, label, symbol] of POSTHOC_SIGNALS) {
    const series = metrics.posthoc?.[protocol];
    if (!series || series.successes.every((value) => value === null)) continue;
    traces.push({
      type: "scatter", mode: "markers", name: label, x: series.steps,
      y: series.successes.map((k, i) => (k === null ? null : k / series.episodes[i])), yaxis: "y2",
      legendgroup: "eval", customdata: series.successes.map((k, i) => [k, series.episodes[i]]),
      marker: { size: 8, symbol, color: "#222", line: { width: 1.2, color: "#222" } },
      hovertemplate: `${label}: %{customdata[0]} of %{customdata[1]} episodes<extra>step %{x:,}</extra>`,
    });
  }
  if (metrics.training_success.some((value) => value !== null)) {
    // The exploring policy's training episodes since the evaluation before: many episodes per
    // point where an evaluation under a fixed task configuration repeats one.
    traces.push({
      type: "scatter", mode: "lines", name: "training-episode success", x: metrics.steps,
      y: metrics.training_success, yaxis: "y2", legendgroup: "eval", customdata: metrics.training_episodes,
      line: { color: "#222", width: 1.2, shape: "vh" }, opacity: 0.55,
      hovertemplate: "training-episode success: %{y:.2f} of %{customdata} episodes<extra>step %{x:,}</extra>",
    });
  }
  traces.push({
    type: "scatter", mode: "lines+markers", name: "return", x: metrics.steps,
    y: metrics.mean_return, yaxis: "y3", legendgroup: "eval",
    line: { color: "#999", width: 1.5, dash: "dot" }, marker: { size: 5, symbol: "square" },
    hovertemplate: "return: %{y:.1f}<extra>step %{x:,}</extra>",
  });
  if (showSignals) {
    // Each signal scaled by its largest magnitude onto the 0-1 axis (values above 1, such as
    // Meta-World's in-place reward, would be cut off), the scale named in the legend.
    const dashes = ["dot", "dashdot", "longdash", "dash", "longdashdot"];
    Object.entries(metrics.reward_components).forEach(([name, values], i) => {
      const finite = values.filter(Number.isFinite);
      const scale = Math.max(...finite.map(Math.abs), 0) || 1;
      const label = name.replaceAll("_", " ");
      traces.push({
        type: "scatter", mode: "lines", name: scale === 1 ? label : `${label} (÷ ${scale.toPrecision(3)})`,
        x: metrics.steps, y: values.map((v) => (v === null ? null : v / scale)), yaxis: "y2",
        legendgroup: "signals", customdata: values,
        line: { width: 1.3, dash: dashes[i % dashes.length], color: dimensionColor(i + 4) }, opacity: 0.85,
        hovertemplate: `${label}: %{customdata:.3f}<extra>step %{x:,}</extra>`,
      });
    });
  }
  return traces;
}

// Stage labels that fit: "stage N" where the stage is wide enough on screen, "N" where only the
// number fits, none where even that would run into its neighbour (the sentence under the
// slider names every stage). `pxPerStep`: the step axis's scale on screen.
function stageLabels(stages, pxPerStep) {
  const LABEL_SIZE = 11;
  const GAP_PX = 6;
  let freeFrom = -Infinity; // the pixel where the last label placed ends
  const labels = [];
  stages.forEach((stage, i) => {
    const width = (stage.end_step - stage.start_step) * pxPerStep;
    const center = ((stage.start_step + stage.end_step) / 2) * pxPerStep;
    const text = [`stage ${i + 1}`, `${i + 1}`]
      .find((t) => textPx(t, LABEL_SIZE) + GAP_PX <= width) ?? `${i + 1}`;
    const half = textPx(text, LABEL_SIZE) / 2;
    if (center - half < freeFrom + GAP_PX) return;
    freeFrom = center + half;
    labels.push({
      x: (stage.start_step + stage.end_step) / 2, xref: "x", y: 1.0, yref: "paper",
      yanchor: "bottom", showarrow: false, text, font: { size: LABEL_SIZE, color: "#6b7385" },
    });
  });
  return labels;
}

// The timeline's margins: the weights' axis on the left, success and return axes on the right.
const TIMELINE_MARGIN = { l: 56, r: 64 };
// Room between the plot and the return axis for the success axis's ticks and title.
const SUCCESS_AXIS_PX = 58;

function timelineLayout(stages, cursorStep, hasSuccess, widthPx, stepUnit) {
  const plotPx = Math.max(widthPx - TIMELINE_MARGIN.l - TIMELINE_MARGIN.r, 100);
  const end = 1 - SUCCESS_AXIS_PX / plotPx; // the step axis's share of the plot's width
  const first = stages.length ? stages[0].start_step : 0;
  const last = stages.length ? stages.at(-1).end_step : 1;
  const base = stepPlotLayout(stages, cursorStep, 22);
  return {
    ...base,
    margin: { ...base.margin, ...TIMELINE_MARGIN },
    showlegend: true,
    legend: { orientation: "h", x: 0, y: -0.2, font: { size: 11 }, traceorder: "normal" },
    xaxis: { title: { text: stepUnit, standoff: 4 }, domain: [0, end], gridcolor: "#eef0f3", zeroline: false },
    yaxis: { title: { text: "causal weight" }, gridcolor: "#eef0f3", zeroline: false, automargin: true },
    yaxis2: {
      title: { text: hasSuccess ? "success rate" : "progress" }, automargin: true, overlaying: "y", side: "right",
      anchor: "x", range: [-0.03, 1.05], dtick: 0.25, showgrid: false, zeroline: false,
    },
    yaxis3: {
      title: { text: "return", font: { color: "#888" } }, overlaying: "y", side: "right",
      anchor: "free", position: 1.0, showgrid: false, zeroline: false, tickfont: { color: "#888" },
    },
    annotations: stageLabels(stages, (plotPx * end) / Math.max(last - first, 1)),
    uirevision: "timeline",
  };
}

// Whether the timeline carries any bootstrap interval of a weight.
function hasBands(timeline) {
  return Boolean(timeline.weights_lo) &&
    Object.values(timeline.weights_lo).some((values) => values.some((value) => value !== null));
}

export class TimelinePanel extends Panel {
  // `moveSlider(step)`: the page shows the causal interval at `step` (a click on the plot).
  constructor(card, moveSlider) {
    super();
    this.plot = card.querySelector("#timeline-plot");
    this.note = card.querySelector("#timeline-note");
    this.showSignals = card.querySelector("#show-signals");
    this.moveSlider = moveSlider;
    this.run = null;
    this.metrics = null;
    this.step = 0; // the slider's, where the cursor goes
    this.latest = new Latest(); // a run opened since drops the metrics asked for an earlier one
    this.clickBound = false;
    // Nothing to toggle before a run is drawn (an empty folder has none).
    this.showSignals.disabled = true;
    this.showSignals.addEventListener("change", () => this.draw().catch((error) => {
      console.error("timeline:", error);
    }));
  }

  async runLoaded(run) {
    const ticket = this.latest.begin();
    const base = runPath(run.id);
    let metrics;
    let posthoc;
    try {
      [metrics, posthoc] = await Promise.all([getJSON(`${base}/metrics`), getJSON(`${base}/posthoc`)]);
    } catch (error) {
      if (this.latest.isCurrent(ticket)) this.note.textContent = `(could not read the metrics: ${error.message})`;
      return;
    }
    if (!this.latest.isCurrent(ticket)) return;
    this.run = run;
    // The checkpoints replayed after training (cac-explain evaluate) are drawn with the metrics.
    this.metrics = { ...metrics, posthoc: posthoc.protocols };
    // A card shows what the run recorded, and says so in words where it recorded nothing.
    this.note.textContent = hasBands(run.timeline)
      ? ""
      : "(no bootstrap intervals recorded: the weights are shown without their uncertainty)";
    this.showSignals.disabled = false;
    await this.draw();
    if (!this.clickBound) {
      // plotly adds .on() to the element with its first plot.
      this.plot.on("plotly_click", (event) => {
        const point = event.points && event.points[0];
        if (point) this.moveSlider(point.x);
      });
      this.clickBound = true;
    }
  }

  moveTo(step) {
    this.step = step;
    if (this.run) moveCursor(this.plot, this.run.stages, step);
  }

  draw() {
    if (!this.run) return Promise.resolve();
    const { timeline, stages } = this.run;
    const hasSuccess = this.metrics.success_rate.some((value) => value !== null);
    return Plotly.react(
      this.plot,
      timelineTraces(timeline, this.metrics, this.showSignals.checked),
      timelineLayout(stages, this.step, hasSuccess, this.plot.clientWidth, this.run.timeline.step_unit),
      PLOT_CONFIG,
    );
  }
}
