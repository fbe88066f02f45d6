// Number formats and the colour of each action dimension, shared by every panel.

// The server writes palette.js from cac_explain/export/style.py: the page and the paper figures
// draw each dimension in the same colour (Okabe & Ito's palette).
import { PALETTE } from "./palette.js";

export const dimensionColor = (index) => PALETTE[index % PALETTE.length];

// A palette colour as a translucent fill (confidence bands).
export function bandColor(hex, alpha) {
  const n = parseInt(hex.slice(1), 16);
  return `rgba(${(n >> 16) & 255}, ${(n >> 8) & 255}, ${n & 255}, ${alpha})`;
}

export const formatStep = (step) => Number(step).toLocaleString("en-US");

// Steps where labels are crowded (one axis category per stage): 255000 as "255k".
export function formatStepShort(step) {
  const n = Number(step);
  if (Math.abs(n) >= 1e6) return `${+(n / 1e6).toPrecision(4)}M`;
  if (Math.abs(n) >= 1e3) return `${+(n / 1e3).toPrecision(4)}k`;
  return String(n);
}

export function formatNumber(value, digits = 3) {
  if (value === null || value === undefined || Number.isNaN(value)) return "–";
  return Number(value).toPrecision(digits);
}

// "1 task", "3 tasks".
export const count = (n, noun) => `${n} ${noun}${n === 1 ? "" : "s"}`;
