// The scene panel: the rollout of the checkpoint nearest the slider, as frames and per-step plot.
// Rollouts not rendered yet get a background job; the panel shows its progress and polls.

import { ApiError, getJSON, runPath, withoutPolicy } from "./api.js";
import { PLOT_CONFIG_BARE } from "./charts.js";
import { downloadLink, slowDownloadLink } from "./exports.js";
import { dimensionColor, formatNumber, formatStep } from "./format.js";
import { Latest } from "./latest.js";
import { Panel } from "./panel.js";
import { showPlayState } from "./icons.js";

const POLL_MS = 500;
const RETRY_MS = 3000;
const FRAME_MS = 50;
const SHOW_3D_KEY = "cac-explain.show-3d";
const VISER_PAGE_WIDTH = 640; // the width the Viser client lays its page out for (style.css)

// WebGL drawn by the CPU (SwiftShader, llvmpipe: a machine without a GPU, CI) holds the whole
// page back; the 3D view then starts off until the user turns it on.
// What the shown episode is and, where the evaluation at the same checkpoint played another one,
// that it did and how the two differ: the replay runs the stored checkpoint from the seed of the
// evaluation's first episode, the evaluation ran the training-time policy.
function replayLine(status, evaluation) {
  const outcome = status.succeeded === null ? "" : status.succeeded ? " · success" : " · no success";
  const how = [status.policy_dtype && `${status.policy_dtype} weights`, "deterministic",
    status.reset_seed !== null && `reset seed ${status.reset_seed}`].filter(Boolean).join(", ");
  let line = `${status.n_frames} frames · return ${formatNumber(status.episode_return, 4)}${outcome} ` +
    `(the saved checkpoint replayed: ${how})`;
  if (!evaluation || evaluation.step !== status.checkpoint_step) return line;
  const evalSuccess = evaluation.success_rate;
  const differs = (status.succeeded !== null && evalSuccess !== null && status.succeeded !== evalSuccess > 0) ||
    Math.abs(evaluation.mean_return - status.episode_return) > 0.01 * Math.max(1, Math.abs(evaluation.mean_return));
  if (differs) {
    const success = evalSuccess === null ? "" : `, success ${formatNumber(evalSuccess, 2)}`;
    const saved = status.policy_dtype ? `the saved ${status.policy_dtype} weights` : "the saved checkpoint";
    line += ` · the evaluation at this step, from the same seed, returned ` +
      `${formatNumber(evaluation.mean_return, 4)}${success}: it ran the training-time policy, not ` +
      `${saved}, and played another episode`;
  }
  return line;
}

function softwareWebGL() {
  try {
    const gl = document.createElement("canvas").getContext("webgl");
    if (!gl) return true;
    const info = gl.getExtension("WEBGL_debug_renderer_info");
    const renderer = info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : "";
    return /swiftshader|llvmpipe|software/i.test(String(renderer));
  } catch {
    return true;
  }
}

export class ScenePanel extends Panel {
  constructor(card) {
    super();
    this.body = card.querySelector("#scene-body");
    this.status = card.querySelector("#scene-status");
    this.title = card.querySelector("#scene-title");
    this.exports = card.querySelector("#scene-exports");
    this.plot = card.querySelector("#rollout-plot"); // the rollout's actions and reward per frame
    this.runId = null;
    this.step = undefined;
    this.frame = 0;
    this.latest = new Latest(); // a newer show() makes older polls and fetches stop
    this.evaluation = null; // the interval view's latest evaluation: the replay is set beside it
    this.asked = undefined; // the checkpoint whose render this page asked for, until it is shown
    this.summaries = new Map(); // run id -> its GET /api/runs entry
    this.playTimer = null;
    this.viserBusy = false; // one pose request at a time; the newest waiting frame goes next
    this.viserPending = null;
    // One Viser client for the page's lifetime: its iframe is never moved or re-created, so a
    // new checkpoint updates the scene instead of reloading the Viser app.
    this.viser = card.querySelector("#viser-frame");
    this.viserBox = card.querySelector("#viser-box");
    new ResizeObserver(() => {
      const scale = this.viserBox.clientWidth / VISER_PAGE_WIDTH;
      this.viserBox.style.setProperty("--viser-scale", String(scale));
    }).observe(this.viserBox);
    this.show3d = card.querySelector("#show-3d");
    this.note3d = card.querySelector("#scene-3d-note");
    const remembered = localStorage.getItem(SHOW_3D_KEY);
    const software = softwareWebGL();
    this.show3d.checked = remembered === null ? !software : remembered === "on";
    this.note3d.textContent = remembered === null && software
      ? "(off: this browser draws WebGL in software, which slows the page)" : "";
    this.show3d.addEventListener("change", () => {
      localStorage.setItem(SHOW_3D_KEY, this.show3d.checked ? "on" : "off");
      this.note3d.textContent = "";
      this.viserBox.hidden = !this.show3d.checked || !this.rollout;
      if (this.show3d.checked && this.rollout) this.syncViser(this.frame);
      // Off, the client is unloaded: its websocket closes and it stops drawing unseen.
      if (!this.show3d.checked) this.unloadViser();
    });
  }

  runsListed(runs) {
    this.summaries = new Map(runs.map((run) => [run.id, run]));
  }

  selectRun(runId) {
    this.dropAsked();
    this.runId = runId;
    this.step = undefined;
    this.latest.cancel(); // polls and fetches of the previous run's scene stop (no scenes/undefined)
    // The previous run's frames go at once: they would pass for this run's until its scene came.
    this.title.textContent = "";
    this.status.textContent = "";
    this.exports.replaceChildren();
    this.message("Loading this run's scene…");
  }

  message(text) {
    this.stopFrames();
    this.rollout = null;
    this.viserBox.hidden = true;
    this.hidePlot();
    this.body.className = "scene-body empty";
    this.body.textContent = text;
  }

  hidePlot() {
    Plotly.purge(this.plot);
    this.plot.hidden = true;
  }

  async show(view) {
    const step = view.checkpoint_step;
    this.evaluation = view.evaluation; // the latest at or before the slider's step
    if (step === this.step) return;
    if (this.asked !== step) this.dropAsked();
    this.stopFrames(); // a playing rollout stops when the slider moves to another checkpoint
    this.step = step;
    const ticket = this.latest.begin();
    this.exports.replaceChildren();
    if (step === null) {
      this.title.textContent = "";
      this.status.textContent = "";
      const first = view.first_checkpoint_step;
      if (first === null) {
        this.message(withoutPolicy(this.summaries.get(this.runId))
          ? "No policy: the run was imported without one, so there is no rollout to show."
          : "No policy checkpoint yet: the scene appears with the first one.");
        return;
      }
      // Whether the run has a scene at all, asked of its first checkpoint (nothing renders).
      const status = await getJSON(`${runPath(this.runId)}/scenes/${first}`).catch(() => null);
      if (!this.latest.isCurrent(ticket)) return;
      // A later checkpoint would show a policy training had not reached at this step.
      this.message(status && !status.available ? status.reason
        : `No policy checkpoint this early in training: the first is at step ${formatStep(first)}.`);
      return;
    }
    this.title.textContent = `· checkpoint ${formatStep(step)}`;
    await this.poll(ticket, true);
  }

  // Asks where the checkpoint's rollout stands and follows it until it is shown.
  // A lost connection or a server error (a restarted server, a full disk) can pass: the panel
  // says so and asks again. A 4xx answer is about this request, and asking again cannot mend it.
  async poll(ticket, submitIfMissing) {
    if (!this.latest.isCurrent(ticket)) return;
    try {
      await this.follow(ticket, await getJSON(this.url("")), submitIfMissing);
    } catch (error) {
      if (!this.latest.isCurrent(ticket)) return;
      const passing = !(error instanceof ApiError) || error.status >= 500;
      this.message(`Scene unavailable: ${error.message}${passing ? " (asking again)" : ""}`);
      if (passing) setTimeout(() => this.poll(ticket, submitIfMissing), RETRY_MS);
    }
  }

  // The render this page asked for and has not seen finish, dropped from the server's queue
  // once the slider has moved past its checkpoint: only where the slider stops is rendered
  // (what was recorded and rendered before the cancel stays in the server's cache).
  dropAsked() {
    if (this.asked === undefined) return;
    const url = `${runPath(this.runId)}/scenes/${this.asked}/cancel`;
    this.asked = undefined;
    fetch(url, { method: "POST" }).catch(() => {}); // a lost cancel costs one render, no more
  }

  url(suffix) {
    return `${runPath(this.runId)}/scenes/${this.step}${suffix}`;
  }

  async follow(ticket, status, submitIfMissing) {
    if (!this.latest.isCurrent(ticket)) return;
    if (!status.available) {
      this.status.textContent = "";
      this.message(status.reason);
      return;
    }
    if (status.rendered) {
      await this.showRollout(ticket, status);
      return;
    }
    const job = status.job;
    // Asking again for a queued job puts it first: the checkpoint under the slider goes next.
    const ask = !job || job.state === "failed" || job.state === "cancelled" ||
      (submitIfMissing && job.state === "queued");
    if (ask) {
      if (job && job.state === "failed" && !submitIfMissing) {
        this.message(`Rendering failed: ${job.error}`);
        return;
      }
      status = await getJSON(this.url("/render"), { method: "POST" });
      this.asked = this.step;
      if (!this.latest.isCurrent(ticket)) return;
    }
    this.showProgress(status.job);
    setTimeout(() => this.poll(ticket, false), POLL_MS);
  }

  showProgress(job) {
    this.stopFrames();
    this.hidePlot();
    this.body.className = "scene-body empty";
    this.body.innerHTML = "";
    const label = document.createElement("span");
    let where = "queued";
    if (job && job.state === "queued" && job.ahead) where = `queued behind ${job.ahead} other checkpoint${job.ahead > 1 ? "s" : ""}`;
    else if (job && job.state === "running") where = job.phase === "recording" ? "recording the episode" : "rendering its frames";
    label.textContent = `This checkpoint's rollout: ${where} `;
    const bar = document.createElement("progress");
    bar.max = 1;
    bar.value = job ? job.progress : 0;
    this.body.append(label, bar);
    this.status.textContent = `${Math.round((job ? job.progress : 0) * 100)} %`;
  }

  async showRollout(ticket, status) {
    if (this.asked === this.step) this.asked = undefined;
    let rollout;
    try {
      rollout = await getJSON(this.url("/rollout"));
    } catch (error) {
      if (error instanceof ApiError && this.latest.isCurrent(ticket)) this.message(error.message);
      return;
    }
    if (!this.latest.isCurrent(ticket)) return;
    this.rollout = rollout;
    this.status.textContent = replayLine(status, this.evaluation);
    this.showExports();
    this.buildPanel();
    this.setFrame(Math.min(this.frame, rollout.n_frames - 1));
  }

  // Only once rendered: the export encodes the cached frames (the server answers 409 before).
  showExports() {
    const href = (format) => `${runPath(this.runId)}/exports/rollout.${format}?step=${this.step}`;
    this.exports.replaceChildren(
      "download ", downloadLink(href("mp4"), "MP4"), " · ", slowDownloadLink(href("gif"), "GIF"),
    );
  }

  buildPanel() {
    this.stopFrames();
    this.body.className = "scene-body";
    this.body.innerHTML = "";
    const box = document.createElement("div");
    box.className = "frame-box";
    this.image = document.createElement("img");
    this.image.alt = "rendered frame";
    this.image.id = "scene-frame";
    const controls = document.createElement("div");
    controls.className = "frame-controls";
    this.playButton = document.createElement("button");
    this.playButton.type = "button";
    showPlayState(this.playButton, false);
    this.playButton.title = "play the rollout";
    this.playButton.addEventListener("click", () => this.toggleFrames());
    this.frameInput = document.createElement("input");
    this.frameInput.type = "range";
    this.frameInput.min = "0";
    this.frameInput.max = String(this.rollout.n_frames - 1);
    this.frameInput.setAttribute("aria-label", "frame");
    this.frameInput.addEventListener("input", () => {
      this.stopFrames();
      this.setFrame(Number(this.frameInput.value));
    });
    this.frameInput.addEventListener("keydown", (event) => event.stopPropagation());
    this.frameLabel = document.createElement("span");
    this.frameLabel.className = "muted";
    controls.append(this.playButton, this.frameInput, this.frameLabel);
    box.append(this.image, controls);
    this.body.append(box);
    this.viserBox.hidden = !this.show3d.checked;
    this.plot.hidden = false; // drawn once shown: plotly sizes a plot by its box
    this.drawPlot();
  }

  unloadViser() {
    this.viser.src = "about:blank";
    delete this.viser.dataset.src;
  }

  // The Viser scene lives in the server; ask it to pose the frame, then (once) point the iframe.
  async syncViser(frame) {
    if (this.viserBusy) {
      this.viserPending = frame;
      return;
    }
    this.viserBusy = true;
    const ticket = this.latest.join();
    try {
      const checkpoint = this.rollout?.checkpoint_step ?? this.step;
      const shown = await getJSON(`${runPath(this.runId)}/scenes/${checkpoint}/viser/${frame}`, { method: "POST" });
      // Through this server's own port: one forwarded port (SSH) carries the 3D view too.
      const src = shown.page;
      if (this.latest.isCurrent(ticket) && this.viser.dataset.src !== src) {
        this.viser.dataset.src = src; // set once: later checkpoints pose the same client
        this.viser.src = src;
      }
    } catch (error) {
      this.viserBox.hidden = true;
      this.note3d.textContent = `(unavailable: ${error.message})`;
    } finally {
      this.viserBusy = false;
    }
    if (this.viserPending !== null && this.show3d.checked) {
      const next = this.viserPending;
      this.viserPending = null;
      this.syncViser(next);
    }
  }

  drawPlot() {
    const frames = [...Array(this.rollout.n_frames).keys()];
    const traces = Object.entries(this.rollout.actions).map(([name, values], i) => ({
      type: "scatter", mode: "lines", name, x: frames, y: values,
      line: { color: dimensionColor(i), width: 1.3 },
      hovertemplate: `${name}: %{y:.2f}<extra>frame %{x}</extra>`,
    }));
    traces.push({
      type: "scatter", mode: "lines", name: "reward", x: frames, y: this.rollout.rewards,
      yaxis: "y2", line: { color: "#222", width: 1.6 },
      hovertemplate: "reward: %{y:.3f}<extra>frame %{x}</extra>",
    });
    const layout = {
      font: { family: "system-ui, DejaVu Sans, sans-serif", size: 11 },
      margin: { l: 40, r: 48, t: 10, b: 30 },
      paper_bgcolor: "rgba(0,0,0,0)", plot_bgcolor: "#fff",
      legend: { orientation: "h", y: -0.3, font: { size: 10 } },
      xaxis: { title: { text: "frame", standoff: 4 }, gridcolor: "#eef0f3", automargin: true },
      // The actions' bounds inside the axis, so "−1" stays clear of the frame axis's "0".
      yaxis: {
        title: { text: "action" }, range: [-1.35, 1.35], tickvals: [-1, 0, 1], gridcolor: "#eef0f3",
        zeroline: false, automargin: true,
      },
      yaxis2: {
        title: { text: "reward" }, overlaying: "y", side: "right", showgrid: false, zeroline: false,
        automargin: true, nticks: 4,
      },
      shapes: [this.cursor(0)],
    };
    Plotly.react(this.plot, traces, layout, PLOT_CONFIG_BARE);
    this.plot.removeAllListeners("plotly_click"); // the element outlives its rollouts
    this.plot.on("plotly_click", (event) => {
      if (event.points?.length) this.setFrame(event.points[0].x);
    });
  }

  cursor(frame) {
    return {
      type: "line", xref: "x", yref: "paper", x0: frame, x1: frame, y0: 0, y1: 1,
      line: { color: "#2f6fde", width: 2 },
    };
  }

  setFrame(frame) {
    if (!this.rollout) return;
    this.frame = Math.min(Math.max(frame, 0), this.rollout.n_frames - 1);
    // The shown rollout's own checkpoint: this.step may already name the next one.
    this.image.src = `${runPath(this.runId)}/scenes/${this.rollout.checkpoint_step}/frames/${this.frame}`;
    this.frameInput.value = String(this.frame);
    const reward = this.rollout.rewards[this.frame];
    this.frameLabel.textContent = `frame ${this.frame} · reward ${formatNumber(reward, 3)}`;
    Plotly.relayout(this.plot, { shapes: [this.cursor(this.frame)] });
    if (this.show3d.checked) this.syncViser(this.frame);
  }

  toggleFrames() {
    if (this.playTimer !== null) {
      this.stopFrames();
      return;
    }
    if (this.frame >= this.rollout.n_frames - 1) this.setFrame(0);
    showPlayState(this.playButton, true);
    this.playTimer = setInterval(() => {
      // Playback waits for the frame on screen: on a busy server it slows down rather than
      // queue (and abort) requests for frames it never shows.
      if (!this.image.complete) return;
      if (this.frame >= this.rollout.n_frames - 1) this.stopFrames();
      else this.setFrame(this.frame + 1);
    }, FRAME_MS);
  }

  stopFrames() {
    if (this.playTimer !== null) clearInterval(this.playTimer);
    this.playTimer = null;
    if (this.playButton) showPlayState(this.playButton, false);
  }
}
