// The first screen's summary of what is served: the design in one line, the comparison's result
// in words (P(X > Y) with its interval, what that many seeds can detect, which success signal),
// which run is on screen and why, and how to read a weight. It reads GET /api/comparison, the
// compare card's own source, so the two never disagree.

import { ApiError, comparison, getJSON } from "./api.js";
import { count, formatNumber, formatStep } from "./format.js";
import { Panel } from "./panel.js";
import { coalesce } from "./timers.js";

// The comparison re-reads every run: a growing run's summary follows at most this often.
const REFRESH_DELAY_MS = 5000;
const SIGNALS = {
  success_rate: "final success (the training-time evaluations' success rate over the last 10 % " +
    "of the budget, deterministic policy)",
  return: "final normalised return (over the last 10 % of the budget)",
};

export class SummaryPanel extends Panel {
  constructor(card) {
    super();
    this.card = card;
    this.design = card.querySelector("#summary-design");
    this.result = card.querySelector("#summary-result");
    this.shown = card.querySelector("#summary-shown");
    this.toSeeds = card.querySelector("#summary-to-seeds");
    this.toCompare = card.querySelector("#summary-to-compare");
    this.runs = [];
    this.groups = [];
    this.runId = null;
    this.scheduleRefresh = coalesce(() => this.refresh(), REFRESH_DELAY_MS);
    this.toSeeds.addEventListener("click", () => document.getElementById("group-card").scrollIntoView());
    this.toCompare.addEventListener("click", () => document.getElementById("compare-card").scrollIntoView());
  }

  async runsListed(runs) {
    this.runs = runs;
    try {
      this.groups = await getJSON("/api/groups");
    } catch (error) {
      console.error("summary, groups:", error);
    }
    this.renderShown();
    this.scheduleRefresh(); // runs joined: the design and the result follow
  }

  selectRun(runId) {
    this.runId = runId;
    this.renderShown();
  }

  runGrew(summary) {
    const known = this.runs.findIndex((run) => run.id === summary.id);
    if (known >= 0) this.runs[known] = summary;
    this.scheduleRefresh();
  }

  async refresh() {
    if (!this.runs.some((run) => run.evaluations > 0)) {
      // /api/comparison answers 409 until some run has an evaluation: nothing to ask yet.
      this.design.textContent = `${count(this.runs.length, "run")} served; no evaluation yet, ` +
        "so nothing to compare.";
      this.result.textContent = "";
      this.card.dataset.ready = "true";
      return;
    }
    try {
      const view = await comparison.get();
      this.design.textContent = designLine(view);
      this.result.textContent = resultLines(view).join(" ");
    } catch (error) {
      this.design.textContent = error instanceof ApiError ? error.message : `could not compare: ${error.message}`;
      this.result.textContent = "";
    }
    this.card.dataset.ready = "true";
  }

  renderShown() {
    const run = this.runs.find((r) => r.id === this.runId);
    const group = this.groups.find((g) => g.run_ids.includes(this.runId));
    this.toSeeds.hidden = !group;
    if (!run) {
      this.shown.textContent = "";
      return;
    }
    const why = group && group.median_run_id === run.id
      ? `, the median of its ${count(group.run_ids.length, "seed")} by final success (the seeds card picks another)`
      : group ? ` (one of ${count(group.run_ids.length, "seed")}: the seeds card shows them all)` : "";
    this.shown.textContent = `On screen: ${run.name}${why}.`;
  }
}

// "6 runs: metaworld/hammer-v3; cac and sac, 3 seeds each (0, 1, 2); a budget of 500,000 steps."
function designLine(view) {
  const seeds = new Map(view.variants.map((variant) => [variant, new Set()]));
  for (const run of view.runs) seeds.get(run.variant)?.add(run.seed);
  const counts = [...seeds.values()].map((s) => s.size);
  const same = counts.every((n) => n === counts[0]);
  const variants = same
    ? `${joinWords(view.variants)}, ${count(counts[0], "seed")} each`
    : view.variants.map((v) => `${v} (${count(seeds.get(v).size, "seed")})`).join(", ");
  const budgets = [...new Set(Object.values(view.budget_steps))];
  const budget = budgets.length === 1 ? `a budget of ${formatStep(budgets[0])} steps` : "budgets per task";
  return `${count(view.runs.length, "run")}: ${view.tasks.join(", ")}; ${variants}; ${budget}.`;
}

// What the comparison shows, in the words the README uses: for each pair of variants whether one
// is shown better (its P(X > Y) interval clear of 0.5), the means with what their interval is, a
// caveat where the aggregates coincide, and what these seeds can detect.
function resultLines(view) {
  const signal = SIGNALS[view.score_metric];
  const lines = [];
  for (const p of view.improvement) {
    if (p.variant_x > p.variant_y) continue; // one of each pair: P(Y > X) = 1 - P(X > Y)
    const [x, y] = [p.variant_x, p.variant_y];
    const verdict = p.low > 0.5 ? `${x} is ahead of ${y}`
      : p.high < 0.5 ? `${y} is ahead of ${x}`
        : `${x} is not shown to be better than ${y}, nor ${y} than ${x}`;
    lines.push(`On ${p.n_x} and ${p.n_y} seeds ${verdict}: P(${x} > ${y}) = ` +
      `${fixed(p.probability)} [${fixed(p.low)}, ${fixed(p.high)}] (${p.interval}), on ${signal}.`);
    const means = [x, y].map((v) => view.aggregates.find((a) => a.variant === v && a.metric === "Mean"));
    if (means.every(Boolean)) {
      const [a, b] = means;
      lines.push(`Mean ${fixed(a.estimate)} against ${fixed(b.estimate)} (${a.interval} ` +
        `[${fixed(a.low)}, ${fixed(a.high)}] and [${fixed(b.low)}, ${fixed(b.high)}])${coincide(view, [x, y])}.`);
    }
    const power = view.seeds_needed.find((s) => s.variant_x === x && s.variant_y === y) ??
      view.seeds_needed.find((s) => s.variant_x === y && s.variant_y === x);
    if (power && power.detectable_difference !== null) {
      lines.push(`These seeds detect only differences of ${formatNumber(power.detectable_difference)} ` +
        `or more (80 % power); one of 0.1 would need ${power.seeds_for_0_1 ?? "—"} seeds per variant.`);
    }
  }
  return lines;
}

// Where Median, IQM and Mean are one number for every variant (one task, few seeds), said once.
function coincide(view, variants) {
  const same = variants.every((variant) => {
    const values = ["Median", "IQM", "Mean"]
      .map((metric) => view.aggregates.find((a) => a.variant === variant && a.metric === metric)?.estimate);
    return values.every((value) => value !== undefined && Math.abs(value - values[0]) < 1e-9);
  });
  return same ? "; Median and IQM are the same numbers here" : "";
}

// Probabilities and rates as the README gives them: three decimals, so 1 reads 1.000.
const fixed = (value) => Number(value).toFixed(3);

function joinWords(words) {
  return words.length <= 1 ? words.join("") : `${words.slice(0, -1).join(", ")} and ${words.at(-1)}`;
}
