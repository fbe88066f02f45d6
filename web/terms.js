// The reward-terms card: at the slider's interval, each action dimension's causal weight split by
// the reward's declared terms (a bar per term beside the total's, with bootstrap whiskers), from
// the run's own causal step there (training's D_c) or else the latest post hoc checkpoint fit at
// or before the step; and one chosen term's weights over training. Each figure says the
// transitions it rests on and what its intervals are; a run without terms says why in one line.

import { getJSON, runPath } from "./api.js";
import { FONT, PLOT_CONFIG, categoryTicks, intervalBars, moveCursor, stepPlotLayout } from "./charts.js";
import { bandColor, count, dimensionColor, formatNumber, formatStep } from "./format.js";
import { Latest } from "./latest.js";
import { Panel } from "./panel.js";
import { COMPONENT_COLORS } from "./palette.js";

// The total's bars in grey: the terms take the reward components' colours, which start away from
// the first actions' (a term's bar should not read as an action dimension).
const TOTAL_COLOR = "#b4bac4";
const termColor = (i) => COMPONENT_COLORS[i % COMPONENT_COLORS.length];

// The fit shown at `step`: the run's causal step there, else the latest post hoc checkpoint at or
// before it (a policy that existed then, as the scene's checkpoint is); null where neither is.
function fitAt(terms, step) {
  const index = terms.training.steps.indexOf(step);
  if (index >= 0) return { source: "training", series: terms.training, index };
  const earlier = terms.post_hoc.steps.findLastIndex((s) => s <= step);
  return earlier < 0 ? null : { source: "post hoc", series: terms.post_hoc, index: earlier };
}

// `text` with its `code` spans (command lines) set as code.
function setText(element, text) {
  element.replaceChildren(...text.split("`").map((part, i) => {
    if (i % 2 === 0) return part;
    const code = document.createElement("code");
    code.textContent = part;
    return code;
  }));
}

const percent = (level) => `${Math.round(level * 100)}%`;

// "100" or "100–5,000": the values a series' fits were made with.
function spread(values) {
  const known = values.filter((v) => v !== null);
  if (!known.length) return "?";
  const [low, high] = [Math.min(...known), Math.max(...known)];
  return low === high ? formatStep(low) : `${formatStep(low)}–${formatStep(high)}`;
}

// What an interval rests on, in words: the bootstrap's resamples of the fit's own transitions.
function intervalWords(levels, resamples, mark) {
  const level = levels.find((v) => v !== null);
  if (level === undefined) return "No intervals: the fits were not bootstrapped.";
  return `${mark}: the ${percent(level)} bootstrap interval over ${spread(resamples)} resamples of those transitions, not over seeds.`;
}

// Where the split at the slider's step comes from, for the card's title and its figure.
function sourceWords(fit, step) {
  const at = fit.series.steps[fit.index];
  if (fit.source === "training") return [`training's D_c at step ${formatStep(at)}`, `Training's D_c at step ${formatStep(at)}`];
  const which = at === step ? "" : `, the latest at or before step ${formatStep(step)}`;
  return [`post hoc: checkpoint ${formatStep(at)}`, `Post hoc fit of checkpoint ${formatStep(at)}${which}, on its own exploring rollouts`];
}

// How the terms make the reward, and so what the split is.
function combinationWords(declared) {
  if (declared === null) return "How these terms make the reward is not recorded.";
  if (!declared.additive) {
    return `Split by term, not a sum: the terms do not add up to the reward, which is ${declared.combination} (${declared.source}).`;
  }
  return `The reward is the terms' sum, ${declared.combination} (${declared.source}), so the split decomposes the total.`;
}

const interval = (lo, hi) => (lo === null || hi === null ? "no interval" : `[${formatNumber(lo, 3)}, ${formatNumber(hi, 3)}]`);

// One bar trace per reward (the total first, then each term) over the action dimensions.
function splitTraces(terms, fit) {
  const names = terms.action_names;
  const i = fit.index;
  const rewards = [["total reward", fit.series.total, TOTAL_COLOR, null]];
  Object.entries(fit.series.terms).forEach(([term, columns], k) => {
    rewards.push([term, columns, termColor(k), columns]);
  });
  return rewards.map(([label, columns, color, term]) => {
    const reason = columns.fallback_reasons[i];
    const share = term?.variance_share[i] ?? null;
    const legend = reason ? `${label} (not fitted: ${reason})` : share === null ? label : `${label} (share ${formatNumber(share, 2)})`;
    const at = (field) => names.map((name) => columns[field][name][i]);
    const [weights, lo, hi] = [at("weights"), at("weights_lo"), at("weights_hi")];
    const [coefficients, clo, chi] = [at("coefficients"), at("coefficients_lo"), at("coefficients_hi")];
    const shareText = term === null ? "" : `<br>variance share ${formatNumber(share, 3)} ${interval(term.variance_share_lo[i], term.variance_share_hi[i])}`;
    return {
      type: "bar", name: legend, x: names, y: weights, marker: { color },
      error_y: intervalBars(weights.map((w, d) => [w, lo[d], hi[d]])),
      customdata: names.map((_, d) => [interval(lo[d], hi[d]), formatNumber(coefficients[d], 3), interval(clo[d], chi[d])]),
      hovertemplate: `${label} · %{x}: weight %{y:.3f} %{customdata[0]}<br>raw coefficient %{customdata[1]} %{customdata[2]}${shareText}<extra></extra>`,
    };
  });
}

// One scale for every step's bars: the run's whole range of weights, 1 (uniform) always in it.
function weightRange(terms) {
  const values = [terms.training, terms.post_hoc].flatMap((series) =>
    [series.total, ...Object.values(series.terms)].flatMap((columns) =>
      ["weights", "weights_hi"].flatMap((field) => Object.values(columns[field]).flat())))
    .filter(Number.isFinite);
  return [Math.min(0, ...values), Math.max(1.2, ...values) * 1.08];
}

function splitLayout(names, range, widthPx) {
  return {
    font: FONT,
    margin: { l: 48, r: 52, t: 8, b: 48 },
    paper_bgcolor: "rgba(0,0,0,0)",
    plot_bgcolor: "#fff",
    barmode: "group",
    bargap: 0.25,
    yaxis: { title: { text: "weight" }, range, gridcolor: "#eef0f3", zeroline: false },
    xaxis: { automargin: true, ...categoryTicks(names, widthPx - 100) },
    legend: { orientation: "h", x: 0, y: 1.02, yanchor: "bottom", font: { size: 10 } },
    shapes: [{
      type: "line", xref: "paper", x0: 0, x1: 1, y0: 1, y1: 1,
      line: { color: "#888", width: 1, dash: "dash" },
    }],
    annotations: [{
      xref: "paper", x: 1, y: 1, xanchor: "left", text: "uniform",
      showarrow: false, font: { size: 10, color: "#888" },
    }],
  };
}

// The chosen term's weights per action dimension: training's causal steps as lines with bands,
// post hoc checkpoints as diamonds with whiskers.
function termTraces(terms, term) {
  const traces = [];
  terms.action_names.forEach((name, i) => {
    const color = dimensionColor(i);
    const training = terms.training.terms[term];
    if (terms.training.steps.length && training) {
      const steps = terms.training.steps;
      traces.push(
        { type: "scatter", mode: "lines", x: steps, y: training.weights_hi[name], line: { width: 0 },
          showlegend: false, hoverinfo: "skip" },
        { type: "scatter", mode: "lines", x: steps, y: training.weights_lo[name], line: { width: 0 },
          fill: "tonexty", fillcolor: bandColor(color, 0.16), showlegend: false, hoverinfo: "skip" },
        { type: "scatter", mode: steps.length > 60 ? "lines" : "lines+markers", name, x: steps,
          y: training.weights[name], line: { color, width: 1.8 }, marker: { size: 5 }, legendgroup: name,
          hovertemplate: `${name}: %{y:.3f}<extra>training, step %{x:,}</extra>` },
      );
    }
    const posthoc = terms.post_hoc.terms[term];
    if (terms.post_hoc.steps.length && posthoc) {
      const weights = posthoc.weights[name];
      traces.push({
        type: "scatter", mode: "lines+markers", name: `${name} (post hoc)`, x: terms.post_hoc.steps, y: weights,
        legendgroup: name, marker: { color, size: 9, symbol: "diamond" }, line: { color, width: 1, dash: "dot" },
        error_y: intervalBars(weights.map((w, k) => [w, posthoc.weights_lo[name][k], posthoc.weights_hi[name][k]])),
        hovertemplate: `${name}: %{y:.3f}<extra>post hoc, checkpoint %{x:,}</extra>`,
      });
    }
  });
  return traces;
}

function termLayout(stages, step, extent) {
  // A little room past the first and last steps, where the markers and whiskers would be cut.
  const pad = Math.max((extent[1] - extent[0]) * 0.03, 1);
  return {
    ...stepPlotLayout(stages, step, 8),
    // Invisible outside ticks set the step labels below the corners, as on the exploration card.
    xaxis: {
      range: [extent[0] - pad, extent[1] + pad], gridcolor: "#eef0f3", zeroline: false,
      ticks: "outside", ticklen: 6, tickcolor: "rgba(0,0,0,0)",
    },
    yaxis: { title: { text: "weight" }, gridcolor: "#eef0f3", zeroline: false, automargin: true },
    legend: { orientation: "h", x: 0, y: -0.18, font: { size: 10 } },
  };
}

// What the term's points rest on: each source's N_c and intervals.
function termBasis(terms, term) {
  const parts = [];
  for (const [series, where, line] of [
    [terms.training, "training's D_c at each causal step", "Bands"],
    [terms.post_hoc, "each checkpoint's own exploring rollouts, post hoc", "Whiskers"],
  ]) {
    if (!series.steps.length || !series.terms[term]) continue;
    parts.push(`${count(series.steps.length, "fit")} on ${where}, N_c = ${spread(series.n_samples)} transitions each. ` +
      intervalWords(series.ci_level, series.n_resamples, line));
  }
  return `${term}: ${parts.join(" ")}`;
}

export class TermsPanel extends Panel {
  constructor(card) {
    super();
    this.source = card.querySelector("#terms-source");
    this.empty = card.querySelector("#terms-empty");
    this.body = card.querySelector("#terms-body");
    this.combination = card.querySelector("#terms-combination");
    this.splitPlot = card.querySelector("#terms-split-plot");
    this.splitBasis = card.querySelector("#terms-split-basis");
    this.termPicker = card.querySelector("#terms-term");
    this.termLabel = this.termPicker.closest("label");
    this.termPlot = card.querySelector("#terms-timeline-plot");
    this.termBasis = card.querySelector("#terms-timeline-basis");
    this.terms = null;
    this.stages = [];
    this.extent = [0, 1];
    this.range = [0, 2];
    this.step = null; // the slider's
    this.latest = new Latest(); // a run opened since drops what was asked for an earlier one
    this.termPicker.addEventListener("change", () => this.drawTerm());
  }

  selectRun(_runId) {
    this.latest.cancel();
    this.terms = null;
    this.say("Reading the reward terms…");
  }

  async runLoaded(run) {
    const ticket = this.latest.begin();
    let terms;
    try {
      terms = await getJSON(`${runPath(run.id)}/terms`);
    } catch (error) {
      if (this.latest.isCurrent(ticket)) this.say(`Could not read the reward terms: ${error.message}`);
      return;
    }
    if (!this.latest.isCurrent(ticket)) return;
    if (terms.reason !== null) {
      this.terms = null;
      this.say(terms.reason);
      return;
    }
    this.terms = terms;
    this.stages = run.stages;
    const steps = [...run.timeline.steps, ...terms.training.steps, ...terms.post_hoc.steps];
    this.extent = [Math.min(...steps), Math.max(...steps)];
    this.range = weightRange(terms);
    this.say(null);
    this.combination.textContent = combinationWords(terms.declared);
    const names = [...new Set([...Object.keys(terms.training.terms), ...Object.keys(terms.post_hoc.terms)])];
    const chosen = names.includes(this.termPicker.value) ? this.termPicker.value : names[0];
    this.termPicker.replaceChildren(...names.map((name) => new Option(name, name, false, name === chosen)));
    await Promise.all([this.drawTerm(), this.step === null ? null : this.drawSplit(this.step)]);
  }

  // The card's one line instead of its figures (a run without terms, a failed read); null: the
  // figures.
  say(line) {
    const figures = line === null;
    setText(this.empty, line ?? "");
    this.empty.hidden = figures;
    this.body.hidden = !figures;
    this.termLabel.hidden = !figures;
    if (!figures) {
      this.source.textContent = "";
      Plotly.purge(this.splitPlot);
      Plotly.purge(this.termPlot);
    }
  }

  moveTo(step) {
    this.step = step;
    if (this.terms) moveCursor(this.termPlot, this.stages, step);
  }

  show(view) {
    this.step = view.step;
    return this.terms ? this.drawSplit(view.step) : undefined;
  }

  drawSplit(step) {
    const fit = fitAt(this.terms, step);
    this.splitPlot.hidden = fit === null;
    if (fit === null) {
      const first = Math.min(...this.terms.training.steps, ...this.terms.post_hoc.steps);
      this.source.textContent = `(no fit at or before step ${formatStep(step)})`;
      setText(this.splitBasis, `No term fit at or before step ${formatStep(step)}: the first is at step ${formatStep(first)}; \`cac-explain term-weights RUN --steps\` fits other checkpoints.`);
      Plotly.purge(this.splitPlot);
      return undefined;
    }
    const [title, basis] = sourceWords(fit, step);
    const series = fit.series;
    this.source.textContent = `(${title})`;
    this.splitBasis.textContent = `${basis}: N_c = ${spread([series.n_samples[fit.index]])} transitions. ` +
      intervalWords([series.ci_level[fit.index]], [series.n_resamples[fit.index]], "Whiskers") +
      " Compare terms by their raw coefficients and variance shares (hover): a term's weights follow its range.";
    return Plotly.react(this.splitPlot, splitTraces(this.terms, fit),
      splitLayout(this.terms.action_names, this.range, this.splitPlot.clientWidth), PLOT_CONFIG);
  }

  drawTerm() {
    const term = this.termPicker.value;
    this.termBasis.textContent = termBasis(this.terms, term);
    return Plotly.react(this.termPlot, termTraces(this.terms, term),
      termLayout(this.stages, this.step ?? this.extent[1], this.extent), PLOT_CONFIG);
  }
}
