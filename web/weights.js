// The weights card: the action weights at the slider's interval, with their bootstrap intervals,
// against the uniform weight, on one scale over the whole run so that bars compare across steps.

import { FONT, PLOT_CONFIG, categoryTicks, intervalBars } from "./charts.js";
import { dimensionColor } from "./format.js";
import { Panel } from "./panel.js";

// The scale of every interval's bars: the run's whole range of weights, 1 (uniform) always in it.
function weightRange(timeline) {
  const values = Object.values(timeline.weights).flat().filter(Number.isFinite);
  if (!values.length) return [0, 2];
  const top = Math.max(1.2, ...values) * 1.12;
  return [Math.min(0, ...values), top];
}

function drawWeights(element, view, weightRange) {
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

export class WeightsPanel extends Panel {
  constructor(card) {
    super();
    this.plot = card.querySelector("#weights-plot");
    this.range = [0, 2];
  }

  runLoaded(run) {
    this.range = weightRange(run.timeline);
  }

  show(view) {
    return drawWeights(this.plot, view, this.range);
  }
}
