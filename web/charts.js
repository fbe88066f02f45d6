// The plotly panels: the timeline with its cursor and stage bands, and the two bar charts.

import { bandColor, dimensionColor } from "./format.js";

export const PLOT_CONFIG = { displaylogo: false, responsive: true, modeBarButtonsToRemove: ["lasso2d", "select2d"] };
// A small plot (the scene's per-frame one) goes without the mode bar over it.
export const PLOT_CONFIG_BARE = { ...PLOT_CONFIG, displayModeBar: false };
export const FONT = { family: "system-ui, DejaVu Sans, sans-serif", size: 12, color: "#1d2330" };
// A label's width on screen in the plots' font, measured, not guessed from a character count.
const measure = document.createElement("canvas").getContext("2d");
function textPx(text, size = FONT.size) {
  measure.font = `${size}px ${FONT.family}`;
  return measure.measureText(text).width;
}
const STAGE_FILLS = ["rgba(47, 111, 222, 0.07)", "rgba(255, 160, 40, 0.08)"];
const CURSOR_COLOR = "#2f6fde";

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

export function timelineTraces(timeline, metrics, showSignals) {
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

function stageShapes(stages) {
  return stages.flatMap((stage, i) => {
    const band = {
      type: "rect", xref: "x", yref: "paper", x0: stage.start_step, x1: stage.end_step,
      y0: 0, y1: 1, fillcolor: STAGE_FILLS[i % 2], line: { width: 0 }, layer: "below",
    };
    const marker = {
      type: "line", xref: "x", yref: "paper", x0: stage.start_step, x1: stage.start_step,
      y0: 0, y1: 1, line: { color: "rgba(60, 60, 60, 0.35)", width: 1, dash: "dot" },
    };
    return i === 0 ? [band] : [band, marker];
  });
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

export function cursorShape(step) {
  return {
    type: "line", xref: "x", yref: "paper", x0: step, x1: step, y0: 0, y1: 1,
    line: { color: CURSOR_COLOR, width: 2 },
  };
}

// What the two step-axis plots (weights, exploration) share: margins, the cursor, the stages.
function stepPlotLayout(stages, cursorStep, top) {
  return {
    font: FONT,
    margin: { l: 56, r: 56, t: top, b: 30 },
    paper_bgcolor: "rgba(0,0,0,0)",
    plot_bgcolor: "#fff",
    hovermode: "x unified",
    shapes: [...stageShapes(stages), cursorShape(cursorStep)],
  };
}

// The timeline's margins: the weights' axis on the left, success and return axes on the right.
const TIMELINE_MARGIN = { l: 56, r: 64 };
// Room between the plot and the return axis for the success axis's ticks and title.
const SUCCESS_AXIS_PX = 58;

export function timelineLayout(stages, cursorStep, hasSuccess, widthPx) {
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
    xaxis: { title: { text: "environment steps", standoff: 4 }, domain: [0, end], gridcolor: "#eef0f3", zeroline: false },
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

export function drawTimeline(element, timeline, metrics, stages, cursorStep, showSignals) {
  const hasSuccess = metrics.success_rate.some((value) => value !== null);
  return Plotly.react(
    element,
    timelineTraces(timeline, metrics, showSignals),
    timelineLayout(stages, cursorStep, hasSuccess, element.clientWidth),
    PLOT_CONFIG,
  );
}

export function moveCursor(element, stages, step) {
  if (!element.data) return Promise.resolve(); // not drawn yet
  return Plotly.relayout(element, { shapes: [...stageShapes(stages), cursorShape(step)] });
}

// Category tick labels on two lines ("end-effector<br>dx") where one line would run into its
// neighbour: `widthPx` is the axis's length on screen.
export function categoryTicks(names, widthPx) {
  const longest = Math.max(...names.map((name) => textPx(name)), 1);
  const wrap = (widthPx / Math.max(names.length, 1)) < longest + 10;
  return {
    tickmode: "array", tickvals: names,
    ticktext: wrap ? names.map((name) => name.replace(" ", "<br>")) : names,
  };
}

export function drawWeights(element, view, weightRange) {
  const names = view.weights.map((w) => w.name);
  const trace = {
    type: "bar",
    x: names,
    y: view.weights.map((w) => w.weight),
    marker: { color: names.map((_, i) => dimensionColor(i)) },
    text: view.weights.map((w) => w.weight.toFixed(3)),
    textposition: "outside",
    error_y: intervalBars(view.weights.map((w) => [w.weight, w.weight_lo, w.weight_hi])),
    cliponaxis: false,
    hovertemplate: "%{x}: %{y:.4f}<extra></extra>",
  };
  const layout = {
    font: FONT,
    margin: { l: 48, r: 52, t: 16, b: 48 },
    paper_bgcolor: "rgba(0,0,0,0)",
    plot_bgcolor: "#fff",
    yaxis: { title: { text: "weight" }, range: weightRange, gridcolor: "#eef0f3", zeroline: false },
    xaxis: { automargin: true, ...categoryTicks(names, element.clientWidth - 100) },
    shapes: [{
      type: "line", xref: "paper", x0: 0, x1: 1, y0: 1, y1: 1,
      line: { color: "#888", width: 1, dash: "dash" },
    }],
    // Right of the plot, where no bar's value label can run into it.
    annotations: [{
      xref: "paper", x: 1, y: 1, xanchor: "left", text: "uniform",
      showarrow: false, font: { size: 10, color: "#888" },
    }],
    bargap: 0.35,
  };
  return Plotly.react(element, [trace], layout, PLOT_CONFIG);
}

// Asymmetric error bars from [value, lo, hi] triples; none where no interval was recorded.
function intervalBars(triples) {
  if (!triples.some(([, lo, hi]) => lo !== null && lo !== undefined && hi !== null && hi !== undefined)) {
    return { visible: false };
  }
  return {
    type: "data", symmetric: false, visible: true, color: "#444", thickness: 1.2, width: 5,
    array: triples.map(([value, , hi]) => (hi === null || hi === undefined ? 0 : hi - value)),
    arrayminus: triples.map(([value, lo]) => (lo === null || lo === undefined ? 0 : value - lo)),
  };
}

export function drawObservations(element, view) {
  // Standardized, de-collinearised effects with their intervals where the run recorded them;
  // else the raw coefficients (older runs).
  if (view.top_effects && view.top_effects.length) return drawEffects(element, view);
  // Largest magnitude on top: plotly draws horizontal bars bottom-up.
  const rows = [...view.top_observations].reverse();
  const trace = {
    type: "bar",
    orientation: "h",
    y: rows.map((row) => row.name),
    x: rows.map((row) => row.coefficient),
    marker: { color: rows.map((row) => (row.coefficient >= 0 ? "#2f6fde" : "#d6453d")) },
    hovertemplate: "%{y}: %{x:.4f}<extra></extra>",
  };
  const layout = {
    font: FONT,
    margin: { l: 150, r: 16, t: 16, b: 36 },
    paper_bgcolor: "rgba(0,0,0,0)",
    plot_bgcolor: "#fff",
    xaxis: { title: { text: "coefficient on reward", standoff: 2 }, gridcolor: "#eef0f3", zerolinecolor: "#999" },
    yaxis: { automargin: true },
    bargap: 0.3,
    annotations: rows.length ? [] : [{
      text: "no observation coefficients recorded", showarrow: false, xref: "paper", yref: "paper", x: 0.5, y: 0.5,
    }],
  };
  return Plotly.react(element, [trace], layout, PLOT_CONFIG);
}

export function onTimelineClick(element, handler) {
  element.on("plotly_click", (event) => {
    const point = event.points && event.points[0];
    if (point) handler(point.x);
  });
}


// Per-dimension policy entropy over training, beside the weights: under CAC a dimension with a
// higher weight should keep more exploration (Eq. 2.1). The temperature on a log axis.
export function explorationTraces(exploration) {
  const traces = exploration.action_names.map((name, i) => ({
    type: "scatter", mode: "lines", name: `${name} entropy`, x: exploration.steps,
    y: exploration.entropy_per_dim[name], line: { color: dimensionColor(i), width: 1.6 },
    legendgroup: "entropy",
    hovertemplate: `${name}: %{y:.3f} nats<extra>step %{x:,}</extra>`,
  }));
  traces.push({
    type: "scatter", mode: "lines", name: "temperature α", x: exploration.steps,
    y: exploration.alpha, yaxis: "y2", line: { color: "#555", width: 1.4, dash: "dash" },
    hovertemplate: "α: %{y:.4f}<extra>step %{x:,}</extra>",
  });
  return traces;
}

export function explorationLayout(stages, cursorStep) {
  return {
    ...stepPlotLayout(stages, cursorStep, 10),
    legend: { orientation: "h", x: 0, y: -0.2, font: { size: 10 } },
    // Invisible outside ticks set the step labels below the corners, where both entropy axes'
    // lowest labels reach under the plot.
    xaxis: {
      gridcolor: "#eef0f3", zeroline: false, ticks: "outside", ticklen: 6, tickcolor: "rgba(0,0,0,0)",
    },
    yaxis: { title: { text: "entropy (nats)" }, gridcolor: "#eef0f3", zeroline: false, automargin: true },
    yaxis2: {
      title: { text: "α" }, overlaying: "y", side: "right", type: "log", showgrid: false,
      zeroline: false, automargin: true,
    },
    uirevision: "exploration",
  };
}

// Why a run shows no per-dimension exploration, or null when it has some to draw.
export function explorationMissing(exploration) {
  const recorded = exploration.action_names.some((name) =>
    exploration.entropy_per_dim[name].some((value) => value !== null));
  if (recorded) return null;
  return exploration.algo === "td3"
    ? "TD3's policy is deterministic: it explores by added noise, not by entropy."
    : "This run's train records carry no per-dimension entropy (written before it was recorded).";
}

export function drawExploration(element, exploration, stages, cursorStep) {
  return Plotly.react(element, explorationTraces(exploration), explorationLayout(stages, cursorStep), PLOT_CONFIG);
}

function drawEffects(element, view) {
  const rows = [...view.top_effects].reverse();
  const level = view.ci_level ? `${Math.round(view.ci_level * 100)}% CI` : "CI";
  const trace = {
    type: "bar",
    orientation: "h",
    y: rows.map((row) => row.name),
    x: rows.map((row) => row.value),
    marker: { color: rows.map((row) => (row.value >= 0 ? "#2f6fde" : "#d6453d")) },
    error_x: intervalBars(rows.map((row) => [row.value, row.lo, row.hi])),
    customdata: rows.map((row) => [row.lo ?? NaN, row.hi ?? NaN]),
    hovertemplate: `%{y}: %{x:.3f} (${level} %{customdata[0]:.3f} to %{customdata[1]:.3f})<extra></extra>`,
  };
  const layout = {
    font: FONT,
    margin: { l: 16, r: 16, t: 16, b: 40 },
    paper_bgcolor: "rgba(0,0,0,0)",
    plot_bgcolor: "#fff",
    // What the bars' unit is; the card's title says it is standardized and which interval.
    xaxis: {
      title: { text: "effect on reward (sd of r per sd)", standoff: 2 },
      gridcolor: "#eef0f3", zerolinecolor: "#999",
    },
    yaxis: { automargin: true },
    bargap: 0.3,
  };
  return Plotly.react(element, [trace], layout, PLOT_CONFIG);
}
