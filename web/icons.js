// The play button's two states as inline SVG: Debian's Chromium ships no font with the pause
// glyph (U+23F8), which it drew as an empty box, so neither state depends on a font.

const SVG_NS = "http://www.w3.org/2000/svg";
const SHAPES = {
  play: [["path", { d: "M3 1.5 L13 8 L3 14.5 Z" }]],
  pause: [["rect", { x: 3, y: 2, width: 3.5, height: 12 }], ["rect", { x: 9.5, y: 2, width: 3.5, height: 12 }]],
};

// Shows "play" or "pause" on `button` and says so to screen readers.
export function showPlayState(button, playing) {
  const name = playing ? "pause" : "play";
  const svg = document.createElementNS(SVG_NS, "svg");
  svg.setAttribute("viewBox", "0 0 16 16");
  svg.setAttribute("width", "14");
  svg.setAttribute("height", "14");
  svg.setAttribute("aria-hidden", "true");
  svg.setAttribute("fill", "currentColor");
  for (const [tag, attributes] of SHAPES[name]) {
    const shape = document.createElementNS(SVG_NS, tag);
    for (const [key, value] of Object.entries(attributes)) shape.setAttribute(key, String(value));
    svg.append(shape);
  }
  button.replaceChildren(svg);
  button.setAttribute("aria-label", name);
}
