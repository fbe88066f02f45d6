// The observations card: the observations whose effect on the reward is largest at the slider's
// interval: standardized effects with their intervals where the run recorded them, else the raw
// regression coefficients (older runs).

import { FONT, PLOT_CONFIG, intervalBars } from "./charts.js";
import { Panel } from "./panel.js";

function drawObservations(element, view) {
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

export class ObservationsPanel extends Panel {
  constructor(card) {
    super();
    this.title = card.querySelector("#observations-title");
    this.plot = card.querySelector("#observations-plot");
  }

  show(view) {
    this.title.textContent = view.top_effects?.length
      ? `Top observation → reward effects (standardized${view.ci_level ? `, ${Math.round(100 * view.ci_level)}% CI of ${view.n_resamples ?? "?"} resamples` : ""})`
      : "Top observation → reward coefficients (raw, not standardized)";
    return drawObservations(this.plot, view);
  }
}
