// The exploration card: each action dimension's policy entropy over training and the temperature,
// with the stages and a cursor at the slider's step; in words where the run recorded none.

import { getJSON, runPath } from "./api.js";
import { PLOT_CONFIG, moveCursor, stepPlotLayout } from "./charts.js";
import { dimensionColor } from "./format.js";
import { Latest } from "./latest.js";
import { Panel } from "./panel.js";

// Per-dimension policy entropy over training, beside the weights: under CAC a dimension with a
// higher weight should keep more exploration (Eq. 2.1). The temperature on a log axis.
function explorationTraces(exploration) {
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

function explorationLayout(stages, cursorStep) {
  return {
    ...stepPlotLayout(stages, cursorStep, 10),
    legend: { orientation: "h", x: 0, y: -0.2, font: { size: 10 } },
    // Invisible outside ticks set the step labels below the corners, where both entropy axes'
    // lowest labels reach under the plot.
    xaxis: {
      gridcolor: "#eef0f3", zeroline: false, ticks: "outside", ticklen: 6, tickcolor: "rgba(0,0,0,0)",
    },
    yaxis: { title: { text: "entropy (nats)" }, gridcolor: "#eef0f3", zeroline: false, automargin: true },
    // Ticks at the powers of ten only, written out: plotly's default log ticks label the
    // minor ones by their first digit alone ("3, 4, 4" for 0.004-0.89).
    yaxis2: {
      title: { text: "α" }, overlaying: "y", side: "right", type: "log", showgrid: false,
      zeroline: false, automargin: true, dtick: 1, exponentformat: "none",
    },
    uirevision: "exploration",
  };
}

// Why a run shows no per-dimension exploration, or null when it has some to draw.
function explorationMissing(exploration) {
  const recorded = exploration.action_names.some((name) =>
    exploration.entropy_per_dim[name].some((value) => value !== null));
  if (recorded) return null;
  return exploration.algo === "td3"
    ? "TD3's policy is deterministic: it explores by added noise, not by entropy."
    : "This run's train records carry no per-dimension entropy (written before it was recorded).";
}

export class ExplorationPanel extends Panel {
  constructor(card) {
    super();
    this.plot = card.querySelector("#exploration-plot");
    this.note = card.querySelector("#exploration-note");
    this.empty = card.querySelector("#exploration-empty");
    this.stages = [];
    this.step = 0; // the slider's, where the cursor goes
    this.latest = new Latest(); // a run opened since drops what was asked for an earlier one
  }

  async runLoaded(run) {
    const ticket = this.latest.begin();
    let exploration;
    try {
      exploration = await getJSON(`${runPath(run.id)}/exploration`);
    } catch (error) {
      if (this.latest.isCurrent(ticket)) this.note.textContent = `(could not read the exploration: ${error.message})`;
      return;
    }
    if (!this.latest.isCurrent(ticket)) return;
    this.stages = run.stages;
    this.note.textContent = exploration.weights_applied
      ? "(CAC: the causal weights scale each dimension's entropy term)"
      : "(the causal weights above are recorded, not applied: this agent's entropy term is unweighted)";
    const missing = explorationMissing(exploration);
    this.empty.textContent = missing ?? "";
    this.empty.hidden = missing === null;
    this.plot.hidden = missing !== null;
    if (missing !== null) {
      Plotly.purge(this.plot);
      return;
    }
    await Plotly.react(this.plot, explorationTraces(exploration), explorationLayout(this.stages, this.step),
      PLOT_CONFIG);
  }

  moveTo(step) {
    this.step = step;
    moveCursor(this.plot, this.stages, step);
  }
}
