// The dashboard: the address, the run picker, the slider and the event stream. One slider
// position (a causal interval) drives every card; the cards are the `panels` list below, each
// driven only through the Panel protocol (panel.js).

import { comparison, getJSON, runPath, runStages, sweeps } from "./api.js";
import { ComparePanel } from "./compare.js";
import { ExplorationPanel } from "./exploration.js";
import { ExportMenu } from "./exports.js";
import { GroupPanel } from "./group.js";
import { InterventionPanel } from "./intervention.js";
import { formatNumber, formatStep } from "./format.js";
import { Latest } from "./latest.js";
import { ObservationsPanel } from "./observations.js";
import { ScenePanel } from "./scene.js";
import { SummaryPanel } from "./summary.js";
import { TermsPanel } from "./terms.js";
import { TimelinePanel } from "./timeline.js";
import { debounce } from "./timers.js";
import { showPlayState } from "./icons.js";
import { WeightsPanel } from "./weights.js";

const PLAY_INTERVAL_MS = 600;
const LIVE_RECHECK_MS = 15000;

const $ = (id) => document.getElementById(id);
const elements = {
  picker: $("run-picker"), meta: $("run-meta"), live: $("live"),
  slider: $("slider"), play: $("play"), prevStage: $("prev-stage"), nextStage: $("next-stage"),
  position: $("position"), sentence: $("stage-sentence"), notice: $("notice"),
  welcome: $("welcome"), pickerLabel: $("run-picker").closest("label"), facts: $("interval-facts"),
};

const state = {
  runs: [],
  sweepOf: new Map(), // run id -> the name of the sweep it belongs to
  runId: null,
  version: -1,
  timeline: { steps: [] },
  stages: [],
  index: 0,
  playTimer: null,
  views: new Map(), // `${runId}/${version}/${step}` -> interval view
  newest: new Map(), // run id -> the newest summary heard of it, from events or a list of runs
};
const positionRequests = new Latest(); // newer slider moves win over slower earlier responses
const recheckRunsLater = debounce(() => guard(inTurn(onRunsChanged), "run list"), LIVE_RECHECK_MS);

// What changes the shown run (opening one, following one that grows) happens one change at a
// time, in the order the changes came: two overlapping loads of a growing run can finish out of
// order and leave the page on the older one, and growth heard while a run opens would be lost.
let changes = Promise.resolve();
function inTurn(change) {
  const turn = changes.then(change);
  changes = turn.catch(() => {});
  return turn;
}

// A run's summary as the page keeps it: events and lists of runs arrive in any order, so the
// one with the newer version wins.
function remember(summary) {
  const known = state.newest.get(summary.id);
  if (!known || summary.version >= known.version) state.newest.set(summary.id, summary);
  return state.newest.get(summary.id);
}

// What the timeline asks of the page on a click: the interval at `step`.
function moveSliderTo(step) {
  const index = steps().indexOf(step);
  if (index >= 0) showPosition(index);
}

// Every card of the page, each its element's Panel, in the order the page calls them: a new
// card is its module, its element in index.html and one row here (docs/extending.md).
const panels = [
  new ExportMenu($("export-menu")),
  new TimelinePanel($("timeline-card"), moveSliderTo),
  new WeightsPanel($("weights-card")),
  new ScenePanel($("scene-card")),
  new ObservationsPanel($("observations-card")),
  new ExplorationPanel($("exploration-card")),
  new TermsPanel($("terms-card")),
  new InterventionPanel($("intervention-card")),
  new GroupPanel($("group-card"), $("intervention-group"), (runId) => guard(inTurn(() => switchRun(runId)), "seed")),
  new ComparePanel($("compare-card")),
  new SummaryPanel($("summary-card")),
];

function steps() {
  return state.timeline.steps;
}

function atLastPosition() {
  return state.index >= steps().length - 1;
}

function renderMeta() {
  const run = state.runs.find((r) => r.id === state.runId);
  if (!run) return;
  const progress = run.total_steps ? ` / ${formatStep(run.total_steps)}` : "";
  elements.meta.innerHTML = "";
  const parts = [
    ["task", run.task_id], ["algo", run.algo.toUpperCase()], ["seed", run.seed],
    ["steps", `${formatStep(run.last_step ?? 0)}${progress}`],
    ["intervals", run.intervals], ["checkpoints", run.checkpoints],
  ];
  for (const [label, value] of parts) {
    const span = document.createElement("span");
    span.append(`${label} `);
    const bold = document.createElement("b");
    bold.textContent = String(value);
    span.append(bold, "   ");
    elements.meta.append(span);
  }
  if (run.provenance) elements.meta.append(` · ${run.provenance}`);
  if (run.error) elements.meta.append(` · ${run.error}`);
  // "live" while a trainer writes the run (its writer lock), from the first view on; a run that
  // stops growing is re-asked now and then, so the badge goes when training ends.
  elements.live.hidden = !run.training;
  if (run.training) recheckRunsLater();
  else recheckRunsLater.cancel();
}

// A folder with no run yet shows one card that says how to fill it; every control that needs a
// run is hidden and disabled, and nothing is asked of the server about a run.
function renderEmpty() {
  const empty = !state.runs.length;
  document.body.classList.toggle("no-runs", empty);
  elements.welcome.hidden = !empty;
  elements.pickerLabel.hidden = empty;
  for (const control of [elements.slider, elements.play, elements.prevStage, elements.nextStage]) {
    control.disabled = empty;
  }
  if (empty) elements.meta.textContent = "";
}

function renderPicker() {
  // A sweep's runs are grouped under its name; runs outside any sweep come first.
  const picker = elements.picker;
  picker.innerHTML = "";
  const groups = new Map([[null, picker]]);
  for (const run of state.runs) {
    const sweep = state.sweepOf.get(run.id) ?? null;
    if (!groups.has(sweep)) {
      const group = document.createElement("optgroup");
      group.label = `sweep ${sweep}`;
      picker.append(group);
      groups.set(sweep, group);
    }
    const option = document.createElement("option");
    option.value = run.id;
    option.textContent = `${run.name} — ${run.task_id} (${run.algo})`;
    groups.get(sweep).append(option);
  }
  picker.value = state.runId ?? "";
  picker.disabled = state.runs.length < 2;
}

async function loadRuns() {
  const [runs, sweepList] = await Promise.all([getJSON("/api/runs"), sweeps.get().catch(() => [])]);
  state.runs = runs.map(remember);
  state.sweepOf = new Map(sweepList.flatMap((sweep) =>
    sweep.trials.filter((t) => t.run_id).map((t) => [t.run_id, sweep.name])));
  // Grouped runs are listed together, each group in the order the server found its runs.
  const order = (run) => (state.sweepOf.has(run.id) ? 1 : 0);
  state.runs.sort((a, b) => order(a) - order(b) || String(state.sweepOf.get(a.id) ?? "").localeCompare(String(state.sweepOf.get(b.id) ?? "")));
  renderEmpty();
  renderPicker();
  renderMeta();
  if (state.runs.length) await Promise.all(panels.map((panel) => panel.runsListed(state.runs)));
}

// The shown run's intervals (the slider's steps) and stages, then every card's own data of it.
async function loadRunData() {
  const [timeline, stages] = await Promise.all([
    getJSON(`${runPath(state.runId)}/timeline`), runStages.get(state.runId),
  ]);
  state.timeline = timeline;
  state.stages = stages.stages;
  elements.slider.max = String(Math.max(0, timeline.steps.length - 1));
  elements.prevStage.disabled = elements.nextStage.disabled = state.stages.length < 2;
  const run = { id: state.runId, timeline, stages: state.stages };
  await Promise.all(panels.map((panel) => panel.runLoaded(run)));
}

async function openFromHash(wanted) {
  notify("");
  const known = state.runs.some((r) => r.id === wanted.run);
  if (wanted.run && !known) {
    notify(`No run "${wanted.run}" on this server; showing ${state.runs[0].id}.`);
  }
  const runId = known
    ? wanted.run
    : (state.runId ?? panels.reduce((chosen, panel) => panel.defaultRun(chosen), state.runs[0].id));
  if (runId !== state.runId) {
    await selectRun(runId, wanted.step);
    return;
  }
  const index = intervalFor(wanted.step);
  if (index !== null && index !== state.index) await showPosition(index);
}

// An async handler's failure is shown, not swallowed: without this an API error stops updates
// silently (an unhandled rejection).
function guard(promise, what) {
  return promise.catch((error) => {
    notify(`Could not update the ${what}: ${error.message}`);
    console.error(what, error);
  });
}

async function selectRun(runId, step = null) {
  stopPlaying();
  state.runId = runId;
  state.version = state.newest.get(runId)?.version ?? -1;
  // Not awaited: what a card reads of the run alone (the export menu's list) loads beside the
  // run's data.
  for (const panel of panels) panel.selectRun(runId);
  await loadRunData();
  const index = intervalFor(step) ?? -1;
  renderPicker();
  renderMeta();
  await showPosition(index >= 0 ? index : steps().length - 1);
}

// Another run or seed picked: the same step there (its nearest interval), and the keyboard back
// on the slider, so that scrubbing goes on where it was.
async function switchRun(runId) {
  const step = state.runId === null ? undefined : steps()[state.index];
  await selectRun(runId, step === undefined ? null : String(step));
  elements.slider.focus();
}

async function intervalView(step) {
  const key = `${state.runId}/${state.version}/${step}`;
  if (!state.views.has(key)) {
    state.views.set(key, getJSON(`${runPath(state.runId)}/intervals/${step}?top=8`));
  }
  try {
    return await state.views.get(key);
  } catch (error) {
    state.views.delete(key);
    throw error;
  }
}

function stageOf(step) {
  const index = state.stages.findIndex((s) => s.start_step <= step && step <= s.end_step);
  return index < 0 ? null : { index, stage: state.stages[index] };
}

function renderPosition(view) {
  const total = steps().length;
  const first = view.first_checkpoint_step;
  const checkpoint = view.checkpoint_step !== null ? formatStep(view.checkpoint_step)
    : first === null ? "none yet" : `none yet (first at ${formatStep(first)})`;
  elements.position.textContent =
    `step ${formatStep(view.step)} · interval ${view.index + 1} / ${total} · checkpoint ${checkpoint}`;
  const found = stageOf(view.step);
  elements.sentence.textContent = found
    ? `Stage ${found.index + 1} of ${state.stages.length}: ${found.stage.sentence}`
    : "";
  const evaluation = view.evaluation
    ? `last evaluation (step ${formatStep(view.evaluation.step)}): return ${formatNumber(view.evaluation.mean_return, 4)}` +
      (view.evaluation.success_rate === null ? "" : `, success ${formatNumber(view.evaluation.success_rate, 2)}`)
    : "no evaluation yet";
  const fallback = view.fallback_reason ? ` · uniform weights: ${view.fallback_reason}` : "";
  elements.facts.textContent =
    `${evaluation} · causal step on ${view.n_samples ?? "?"} samples (${view.method ?? "?"})${fallback}`;
}

async function showPosition(index) {
  const allSteps = steps();
  if (!allSteps.length) {
    elements.position.textContent = "no causal intervals yet: the run has just started";
    return;
  }
  state.index = Math.min(Math.max(index, 0), allSteps.length - 1);
  elements.slider.value = String(state.index);
  const step = allSteps[state.index];
  const ticket = positionRequests.begin();
  history.replaceState(null, "", `#run=${encodeURIComponent(state.runId)}&step=${step}`);
  for (const panel of panels) panel.moveTo(step);
  const view = await intervalView(step);
  if (!positionRequests.isCurrent(ticket)) return;
  renderPosition(view);
  for (const panel of panels) panel.show(view);
  // The next position is likely next: ask for it now so a step of the slider shows at once.
  const next = allSteps[state.index + 1];
  if (next !== undefined) intervalView(next).catch(() => {});
}

function stopPlaying() {
  if (state.playTimer !== null) clearInterval(state.playTimer);
  state.playTimer = null;
  showPlayState(elements.play, false);
}

function togglePlay() {
  if (state.playTimer !== null) {
    stopPlaying();
    return;
  }
  if (atLastPosition()) showPosition(0);
  showPlayState(elements.play, true);
  state.playTimer = setInterval(() => {
    if (atLastPosition()) stopPlaying();
    else showPosition(state.index + 1);
  }, PLAY_INTERVAL_MS);
}

function jumpStage(direction) {
  if (!state.stages.length) return;
  const step = steps()[state.index];
  const current = stageOf(step)?.index ?? 0;
  const target = state.stages[Math.min(Math.max(current + direction, 0), state.stages.length - 1)];
  // A stage's start_step is where its data begins (the previous stage's last interval), so its
  // first interval is the first step after it.
  const index = steps().findIndex((s) => s > target.start_step);
  if (index >= 0) showPosition(index);
}

// Something the page did on the user's behalf that they did not ask for: say it, once.
function notify(text) {
  elements.notice.textContent = text;
  elements.notice.hidden = !text;
}

function onKey(event) {
  const target = event.target;
  const toggle = target instanceof HTMLButtonElement ||
    (target instanceof HTMLInputElement && (target.type === "checkbox" || target.type === "radio"));
  const typing = target instanceof HTMLSelectElement ||
    (target instanceof HTMLInputElement && target !== elements.slider && !toggle);
  // Space belongs to a focused button or checkbox, every key to a link or menu; the arrows
  // still move the slider after a click on a checkbox or a button.
  const menu = target instanceof HTMLAnchorElement ||
    (target instanceof HTMLElement && target.closest("summary, details, nav"));
  if (typing || menu || (toggle && (event.key === " " || event.key === "Enter"))) return;
  const moves = { ArrowLeft: -1, ArrowRight: 1, ArrowDown: -1, ArrowUp: 1 };
  // A notice about what the page did for the user goes once the user moves on.
  if (event.key in moves || ["Home", "End", "PageUp", "PageDown", " "].includes(event.key)) notify("");
  if (event.key in moves) {
    event.preventDefault();
    stopPlaying();
    showPosition(state.index + moves[event.key]);
  } else if (event.key === "Home" || event.key === "End") {
    event.preventDefault();
    showPosition(event.key === "Home" ? 0 : steps().length - 1);
  } else if (event.key === "PageUp" || event.key === "PageDown") {
    event.preventDefault();
    jumpStage(event.key === "PageUp" ? -1 : 1);
  } else if (event.key === " ") {
    event.preventDefault();
    togglePlay();
  }
}

function onRunGrew(message) {
  const summary = remember(JSON.parse(message.data).run);
  // The sweeps (each trial's status and step) and the comparison change with any run that grows.
  sweeps.forget();
  comparison.forget();
  runStages.forget(summary.id);
  const known = state.runs.findIndex((r) => r.id === summary.id);
  if (known >= 0) state.runs[known] = summary;
  for (const panel of panels) panel.runGrew(summary);
  if (summary.id === state.runId) renderMeta();
  guard(inTurn(followShownRun), "live run");
}

// The shown run read again if it grew since it was read: the slider stays at the last interval
// if it was there, else at its step.
async function followShownRun() {
  const newest = state.newest.get(state.runId);
  if (!newest || newest.version === state.version) return;
  const follow = atLastPosition();
  const step = steps()[state.index];
  state.version = newest.version;
  await loadRunData();
  const index = follow ? steps().length - 1 : Math.max(steps().indexOf(step), 0);
  await showPosition(index);
}

function listen() {
  const events = new EventSource("/api/events");
  events.addEventListener("run", onRunGrew);
  events.addEventListener("runs", () => {
    sweeps.forget();
    comparison.forget();
    runStages.forgetAll();
    guard(inTurn(onRunsChanged), "run list");
  });
}

async function onRunsChanged() {
  // Runs joined, or the stream (re)connected and may have missed growth: catch up.
  await loadRuns();
  if (!state.runId && state.runs.length) await openFirstRun(); // a folder watched from empty
  await followShownRun();
}

async function openFirstRun() {
  await openFromHash(hashParams());
  for (const panel of panels) panel.refresh(); // not awaited: the page is ready without them
}

function hashParams() {
  const params = new URLSearchParams(location.hash.slice(1));
  return { run: params.get("run"), step: params.get("step") };
}

// The interval a URL's step asks for: the nearest one, saying so when it is not exact; the
// last one, saying why, for a step that is no step. null: the URL names no step.
function intervalFor(text) {
  if (text === null || text === "") return null;
  const all = steps();
  if (!all.length) return null;
  const step = Number(text);
  if (!/^\d+$/.test(text) || !Number.isSafeInteger(step)) {
    notify(`"${text}" in the address is not a step; showing the last interval.`);
    return all.length - 1;
  }
  let best = 0;
  all.forEach((s, i) => { if (Math.abs(s - step) < Math.abs(all[best] - step)) best = i; });
  if (all[best] !== step) {
    notify(`No causal interval at step ${formatStep(step)}; showing the nearest, step ${formatStep(all[best])}.`);
  }
  return best;
}

async function main() {
  elements.slider.addEventListener("input", () => {
    notify("");
    stopPlaying();
    guard(showPosition(Number(elements.slider.value)), "slider position");
  });
  document.addEventListener("keydown", onKey);
  showPlayState(elements.play, false);
  elements.sentence.addEventListener("click", () => {
    const expanded = elements.sentence.getAttribute("aria-expanded") === "true";
    elements.sentence.setAttribute("aria-expanded", String(!expanded));
  });
  elements.play.addEventListener("click", () => { notify(""); togglePlay(); });
  elements.prevStage.addEventListener("click", () => { notify(""); jumpStage(-1); });
  elements.nextStage.addEventListener("click", () => { notify(""); jumpStage(1); });
  elements.picker.addEventListener("change", () => {
    const runId = elements.picker.value;
    guard(inTurn(() => switchRun(runId)), "run");
  });
  window.addEventListener("hashchange", () => {
    // Links such as a sweep's trials point at #run=ID; a user may edit only the step.
    const wanted = hashParams();
    guard(inTurn(() => openFromHash(wanted)), "address");
  });
  await loadRuns();
  listen();
  // A watched folder may be empty at first: the first run that starts there opens itself.
  if (state.runs.length) await inTurn(openFirstRun);
  document.body.dataset.ready = "true";
}

main().catch((error) => {
  elements.meta.textContent = `could not load the dashboard: ${error.message}`;
  console.error(error);
});
