// The "Compare runs" card: every served run grouped by task and variant (GET /api/comparison):
// learning curves with bootstrap bands over seeds, the paper's Fig. 4 aggregates, Fig. 8's
// training time, and the sweeps that made the runs (GET /api/sweeps).

import { ApiError, comparison, sweeps } from "./api.js";
import { FONT, PLOT_CONFIG } from "./charts.js";
import { bandColor, count, dimensionColor, formatNumber, formatStep } from "./format.js";
import { Panel } from "./panel.js";
import { coalesce } from "./timers.js";

const AGGREGATES = ["Median", "IQM", "Mean", "Optimality Gap"];
// The learning curves /api/comparison draws, in panel order; every one but the return is a rate.
const CURVE_TITLES = {
  success_rate: "success rate", training_success: "training-episode success", mean_return: "return",
};
// Below this width the curve panels stack, each at its own height.
const STACK_BELOW_PX = 720;
const STACKED_PANEL_PX = 230;
// A training run reports every 0.5 s; a comparison re-reads every run, so it follows more slowly.
const REFRESH_DELAY_MS = 5000;

export class ComparePanel extends Panel {
  constructor(card) {
    super();
    this.card = card;
    this.task = card.querySelector("#compare-task");
    this.status = card.querySelector("#compare-status");
    this.files = card.querySelector("#compare-files");
    this.curves = card.querySelector("#compare-curves");
    this.aggregates = card.querySelector("#compare-aggregates");
    this.intervals = card.querySelector("#compare-intervals");
    this.seedStats = card.querySelector("#compare-seed-stats");
    this.time = card.querySelector("#compare-time");
    this.sweeps = card.querySelector("#sweeps");
    this.view = null;
    this.evaluated = new Set(); // the served runs with an evaluation: nothing compares before one
    // Runs that grow or join: one reload per REFRESH_DELAY_MS, however many events came.
    this.scheduleRefresh = coalesce(() => this.refresh(), REFRESH_DELAY_MS);
    this.task.addEventListener("change", () => this.drawCurves());
  }

  // The served runs may have changed: the comparison follows, at most once per REFRESH_DELAY_MS.
  runsListed(runs) {
    this.evaluated = new Set(runs.filter((run) => run.evaluations > 0).map((run) => run.id));
    this.scheduleRefresh();
  }

  runGrew(summary) {
    if (summary.evaluations > 0) this.evaluated.add(summary.id);
    this.scheduleRefresh();
  }

  async refresh() {
    try {
      if (!this.evaluated.size) {
        // /api/comparison answers 409 until some run has an evaluation: the card says so
        // itself rather than asking (a refused request is an error in the console).
        this.view = null;
        this.status.textContent = "nothing to compare until a run has an evaluation";
        this.renderSweeps(await sweeps.get());
        this.card.dataset.ready = "true";
        return;
      }
      const [view, sweepList] = await Promise.all([comparison.get(), sweeps.get()]);
      this.view = view;
      this.renderStatus();
      this.renderTasks();
      this.drawCurves();
      this.drawAggregates();
      this.renderSeedStatistics();
      this.drawTime();
      this.renderFiles();
      this.renderSweeps(sweepList);
      this.card.dataset.ready = "true";
    } catch (error) {
      this.status.textContent = error instanceof ApiError ? error.message : `could not compare: ${error.message}`;
      this.card.dataset.ready = "true";
    }
  }

  colors() {
    return new Map(this.view.variants.map((v, i) => [v, dimensionColor(i)]));
  }

  renderStatus() {
    const { runs, tasks, variants, score_metric: metric, warnings } = this.view;
    const scored = metric === "success_rate" ? "success rate" : "normalised return";
    this.status.textContent = `${count(runs.length, "run")} · ${count(tasks.length, "task")} · ` +
      `${count(variants.length, "variant")} · aggregates of final ${scored}`;
    this.status.title = warnings.join("\n");
  }

  renderTasks() {
    const previous = this.task.value;
    this.task.replaceChildren(...this.view.tasks.map((t) => new Option(t, t)));
    if (this.view.tasks.includes(previous)) this.task.value = previous;
  }

  drawCurves() {
    if (!this.view) return;
    const colors = this.colors();
    const mine = this.view.curves.filter((c) => c.task_id === this.task.value);
    const metrics = Object.keys(CURVE_TITLES).filter((m) => mine.some((c) => c.metric === m));
    const traces = [];
    metrics.forEach((metric, panel) => {
      const axis = panel === 0 ? "" : String(panel + 1);
      for (const curve of mine.filter((c) => c.metric === metric)) {
        const color = colors.get(curve.variant);
        const common = { xaxis: `x${axis}`, yaxis: `y${axis}`, legendgroup: curve.variant, hoverinfo: "skip" };
        traces.push({ ...common, type: "scatter", mode: "lines", x: curve.steps, y: curve.high, line: { width: 0 }, showlegend: false });
        traces.push({ ...common, type: "scatter", mode: "lines", x: curve.steps, y: curve.low, line: { width: 0 }, fill: "tonexty", fillcolor: bandColor(color, 0.18), showlegend: false });
        traces.push({
          ...common, type: "scatter", mode: "lines", x: curve.steps, y: curve.mean, hoverinfo: undefined,
          name: `${curve.variant} (n=${curve.n_seeds}, band: ${curve.interval})`, showlegend: panel === 0, line: { color, width: 2 },
          hovertemplate: `${curve.variant}: %{y:.3f}<extra>step %{x:,}</extra>`,
        });
      }
    });
    const panels = Math.max(metrics.length, 1);
    const stacked = this.curves.clientWidth < STACK_BELOW_PX;
    // The plot's box grows with its stacked panels (the page's layout, not only the drawing).
    this.curves.style.height = stacked ? `${STACKED_PANEL_PX * panels}px` : "";
    const layout = {
      font: FONT, margin: { l: 55, r: 15, t: 30, b: 40 }, hovermode: "x unified",
      legend: { orientation: "h", y: stacked ? 1 + 40 / (STACKED_PANEL_PX * panels) : 1.15 },
      grid: { rows: stacked ? panels : 1, columns: stacked ? 1 : panels, pattern: "independent", ygap: 0.35 },
    };
    metrics.forEach((metric, panel) => {
      const axis = panel === 0 ? "" : String(panel + 1);
      layout[`xaxis${axis}`] = { title: { text: "environment steps" } };
      layout[`yaxis${axis}`] = { title: { text: CURVE_TITLES[metric] },
        ...(metric === "mean_return" ? {} : { range: [-0.05, 1.05] }) };
    });
    Plotly.react(this.curves, traces, layout, PLOT_CONFIG);
  }

  drawAggregates() {
    const colors = this.colors();
    const traces = [];
    // Four panels side by side where they fit, two by two on a narrow screen.
    const narrow = this.aggregates.clientWidth < 520;
    const layout = { font: FONT, margin: { l: 90, r: 10, t: 30, b: 30 }, showlegend: false,
      grid: { rows: narrow ? 2 : 1, columns: narrow ? 2 : AGGREGATES.length, pattern: "independent",
        ygap: 0.45 }, annotations: [] };
    AGGREGATES.forEach((metric, panel) => {
      const axis = panel === 0 ? "" : String(panel + 1);
      const rows = this.view.aggregates.filter((a) => a.metric === metric);
      // One trace per variant: an error bar takes one colour (an array of them is invalid and
      // comes out black).
      for (const r of rows) {
        const color = colors.get(r.variant);
        traces.push({
          type: "scatter", mode: "markers", xaxis: `x${axis}`, yaxis: `y${axis}`, showlegend: false,
          x: [r.estimate], y: [r.variant], marker: { size: 9, color },
          error_x: { type: "data", symmetric: false, array: [r.high - r.estimate],
            arrayminus: [r.estimate - r.low], thickness: 2, width: 4, color },
          hovertemplate: `${r.variant}<br>${metric}: ${formatNumber(r.estimate)} [${formatNumber(r.low)}, ${formatNumber(r.high)}] (${r.interval})<extra>${count(r.n_tasks, "task")}, ${count(r.n_runs, "run")}</extra>`,
        });
      }
      layout[`yaxis${axis}`] = { showticklabels: narrow ? panel % 2 === 0 : panel === 0, automargin: true };
      // Few ticks, upright: four narrow panels otherwise rotate theirs and cut them at the bottom.
      layout[`xaxis${axis}`] = { nticks: 4, tickangle: 0, automargin: true };
      layout.annotations.push({ text: `${metric} ${metric === "Optimality Gap" ? "↓" : "↑"}`, showarrow: false,
        xref: `x${axis} domain`, yref: `y${axis} domain`, x: 0.5, y: 1.12, font: { size: 12 } });
    });
    if (!this.view.aggregates.length) {
      layout.annotations = [{ text: "no task has scores from every variant", showarrow: false, xref: "paper", yref: "paper", x: 0.5, y: 0.5 }];
    }
    Plotly.react(this.aggregates, traces, layout, PLOT_CONFIG);
  }

  // What the seeds can say: P(X > Y) with its interval and, per task, the power analysis.
  renderSeedStatistics() {
    const names = [...new Set(this.view.aggregates.map((a) => a.interval))];
    this.intervals.textContent = names.length ? `(rliable, stratified over tasks; bars: ${names.join(", ")})` : "";
    const lines = [];
    for (const p of this.view.improvement) {
      if (p.variant_x > p.variant_y) continue; // one of each pair: P(Y > X) = 1 - P(X > Y)
      lines.push(`P(${p.variant_x} > ${p.variant_y}) = ${formatNumber(p.probability)} ` +
        `[${formatNumber(p.low)}, ${formatNumber(p.high)}] (${p.interval}; ${p.n_x} and ${p.n_y} seeds)`);
    }
    for (const s of this.view.seeds_needed) {
      const detectable = s.detectable_difference === null ? "no spread to estimate power from"
        : `these seeds detect a difference of ${formatNumber(s.detectable_difference)} or more (80% power, α 0.05)`;
      const needed = [["0.1", s.seeds_for_0_1], ["0.2", s.seeds_for_0_2], ["0.3", s.seeds_for_0_3]]
        .map(([d, n]) => `${d}: ${n ?? "—"}`).join(", ");
      lines.push(`${s.task_id}, ${s.variant_x} vs ${s.variant_y}: ${detectable}; seeds per variant ` +
        `for a difference of ${needed} (pooled sd ${formatNumber(s.pooled_sd)})`);
    }
    this.seedStats.replaceChildren(...lines.map((text) => {
      const item = document.createElement("li");
      item.textContent = text;
      return item;
    }));
  }

  drawTime() {
    const colors = this.colors();
    // In the unit that keeps the numbers readable: a test run takes seconds, a study hours.
    const longest = Math.max(0, ...this.view.compute_time.map((t) => t.wall_hours ?? 0));
    const [unit, perHour] = longest >= 1 ? ["hours", 1] : longest * 60 >= 1 ? ["minutes", 60] : ["seconds", 3600];
    const traces = this.view.variants.map((variant) => {
      const rows = this.view.compute_time.filter((t) => t.variant === variant);
      return {
        type: "bar", name: variant, x: rows.map((r) => r.task_id.split("/").pop()),
        y: rows.map((r) => r.wall_hours * perHour), marker: { color: colors.get(variant) },
        error_y: { type: "data", array: rows.map((r) => (r.wall_hours_std ?? 0) * perHour), visible: true },
        hovertemplate: rows.map((r) => `${variant}: %{y:.3g} ${unit}<extra>${r.n_runs} runs, ${formatStep(Math.round(r.steps))} steps</extra>`),
      };
    });
    const layout = { font: FONT, margin: { l: 55, r: 10, t: 35, b: 40 }, barmode: "group",
      yaxis: { title: { text: `training time (${unit})` }, automargin: true, exponentformat: "none" },
      legend: { orientation: "h", y: 1.2 } };
    Plotly.react(this.time, traces, layout, PLOT_CONFIG);
  }

  renderFiles() {
    const links = this.view.files.map((name) => {
      const link = document.createElement("a");
      link.href = `/api/comparison/files/${encodeURIComponent(name)}`;
      link.textContent = name;
      link.setAttribute("download", `comparison-${name}`);
      return link;
    });
    this.files.replaceChildren(...links);
  }

  renderSweeps(sweeps) {
    if (!sweeps.length) {
      this.sweeps.replaceChildren();
      return;
    }
    const blocks = sweeps.map((sweep) => {
      const block = document.createElement("details");
      const summary = document.createElement("summary");
      const counts = Object.entries(sweep.counts).filter(([, n]) => n).map(([s, n]) => `${n} ${s}`).join(", ");
      summary.textContent = `sweep ${sweep.name}: ${sweep.trials.length} trials (${counts})`;
      const table = document.createElement("table");
      table.className = "sweep-table";
      table.innerHTML = "<thead><tr><th>trial</th><th>task</th><th>algo</th><th>seed</th><th>status</th><th>step</th></tr></thead>";
      const body = document.createElement("tbody");
      for (const trial of sweep.trials) {
        const row = body.insertRow();
        const name = row.insertCell();
        if (trial.run_id) {
          const link = document.createElement("a");
          link.href = `#run=${encodeURIComponent(trial.run_id)}`;
          link.textContent = trial.trial_id;
          name.append(link);
        } else {
          name.textContent = trial.trial_id;
        }
        for (const text of [trial.task_id, trial.algo, String(trial.seed), trial.status,
          `${formatStep(trial.checkpoint_step)} / ${formatStep(trial.total_steps)}`]) {
          row.insertCell().textContent = text;
        }
        row.dataset.status = trial.status;
        if (trial.error) row.title = trial.error;
      }
      table.append(body);
      block.append(summary, table);
      return block;
    });
    this.sweeps.replaceChildren(...blocks);
  }
}
