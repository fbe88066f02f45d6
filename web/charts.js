// What the page's plots share: plotly's settings and font, the stage bands and the cursor of the
// plots over training steps, and the helpers of category axes and interval bars.

// plotly.js 4 offers "Share chart..." (an upload of the plot's data to Plotly's cloud) by
// default: the page keeps a run's data on this machine, so no cloud action is shown.
export const PLOT_CONFIG = {
  displaylogo: false,
  responsive: true,
  showSendToCloud: false,
  modeBarButtonsToRemove: ["lasso2d", "select2d"],
};
// A small plot (the scene's per-frame one) goes without the mode bar over it.
export const PLOT_CONFIG_BARE = { ...PLOT_CONFIG, displayModeBar: false };
export const FONT = { family: "system-ui, DejaVu Sans, sans-serif", size: 12, color: "#1d2330" };
// A label's width on screen in the plots' font, measured, not guessed from a character count.
const measure = document.createElement("canvas").getContext("2d");
export function textPx(text, size = FONT.size) {
  measure.font = `${size}px ${FONT.family}`;
  return measure.measureText(text).width;
}
const STAGE_FILLS = ["rgba(47, 111, 222, 0.07)", "rgba(255, 160, 40, 0.08)"];
const CURSOR_COLOR = "#2f6fde";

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

export function cursorShape(step) {
  return {
    type: "line", xref: "x", yref: "paper", x0: step, x1: step, y0: 0, y1: 1,
    line: { color: CURSOR_COLOR, width: 2 },
  };
}

// What the two plots over training steps (timeline, exploration) share: margins, the cursor, the
// stages.
export function stepPlotLayout(stages, cursorStep, top) {
  return {
    font: FONT,
    margin: { l: 56, r: 56, t: top, b: 30 },
    paper_bgcolor: "rgba(0,0,0,0)",
    plot_bgcolor: "#fff",
    hovermode: "x unified",
    shapes: [...stageShapes(stages), cursorShape(cursorStep)],
  };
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

// Asymmetric error bars from [value, lo, hi] triples; none where no interval was recorded.
export function intervalBars(triples) {
  if (!triples.some(([, lo, hi]) => lo !== null && lo !== undefined && hi !== null && hi !== undefined)) {
    return { visible: false };
  }
  return {
    type: "data", symmetric: false, visible: true, color: "#444", thickness: 1.2, width: 5,
    array: triples.map(([value, , hi]) => (hi === null || hi === undefined ? 0 : hi - value)),
    arrayminus: triples.map(([value, lo]) => (lo === null || lo === undefined ? 0 : value - lo)),
  };
}
