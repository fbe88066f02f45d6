// The Export menu: plain download links to /api/runs/{run}/exports, grouped for a paper's needs.
// The server lists what each run can be exported as; the menu shows the subset people ask for.

import { getJSON, runPath } from "./api.js";
import { Panel } from "./panel.js";

const GROUPS = [
  {
    title: "Paper figure",
    items: ["pdf", "svg", "png"].flatMap((format) => [
      { what: "timeline", format, size: "single", label: `${format.toUpperCase()} single column` },
      { what: "timeline", format, size: "double", label: `${format.toUpperCase()} double column` },
    ]),
  },
  {
    title: "Timeline data",
    items: [
      { what: "timeline", format: "csv", label: "CSV" },
      { what: "timeline", format: "parquet", label: "Parquet" },
      { what: "timeline", format: "json", label: "JSON" },
    ],
  },
  { title: "Metrics", items: [{ what: "curves", format: "csv", label: "CSV" }] },
  {
    title: "Stages",
    items: [
      { what: "stages", format: "txt", label: "TXT (sentences)" },
      { what: "stages", format: "json", label: "JSON" },
    ],
  },
  { title: "Rerun", items: [{ what: "timeline", format: "rrd", label: "timeline .rrd" }] },
];

// The server names the file (Content-Disposition); `download` keeps the page where it is.
export function downloadLink(href, label) {
  const link = document.createElement("a");
  link.href = href;
  link.download = "";
  link.textContent = label;
  return link;
}

// A download that takes the server seconds to encode (a GIF of a whole rollout): fetched here
// so the link can say it is being prepared, then saved under the server's name.
export function slowDownloadLink(href, label) {
  const link = downloadLink(href, label);
  link.addEventListener("click", async (event) => {
    event.preventDefault();
    if (link.dataset.busy) return;
    link.dataset.busy = "1";
    link.textContent = `${label} (preparing…)`;
    try {
      const response = await fetch(href);
      if (!response.ok) throw new Error(`${response.status} ${response.statusText}`);
      const disposition = response.headers.get("content-disposition") ?? "";
      const name = /filename\*=UTF-8''([^;]+)/.exec(disposition)?.[1];
      const save = Object.assign(document.createElement("a"), {
        href: URL.createObjectURL(await response.blob()),
        download: name ? decodeURIComponent(name) : "",
      });
      save.click();
      URL.revokeObjectURL(save.href);
      link.textContent = label;
    } catch (error) {
      link.textContent = `${label} (failed: ${error.message})`;
    } finally {
      delete link.dataset.busy;
    }
  });
  return link;
}

export class ExportMenu extends Panel {
  constructor(menu) {
    super();
    this.menu = menu;
    this.list = menu.querySelector(".export-list");
    this.runId = null;
    this.options = new Map(); // `${what}.${format}` -> ExportOption
    // A click elsewhere (or on a link: the download has started) closes the menu.
    document.addEventListener("click", (event) => {
      if (!menu.contains(event.target) || event.target instanceof HTMLAnchorElement) {
        menu.open = false;
      }
    });
  }

  async selectRun(runId) {
    this.runId = runId;
    try {
      const options = await getJSON(`${runPath(runId)}/exports`);
      if (runId !== this.runId) return;
      this.options = new Map(options.map((o) => [`${o.what}.${o.format}`, o]));
      this.render();
    } catch (error) {
      console.error("export menu:", error);
    }
  }

  render() {
    this.list.replaceChildren();
    for (const group of GROUPS) {
      const items = group.items.filter((item) => this.options.has(`${item.what}.${item.format}`));
      if (!items.length) continue;
      const heading = document.createElement("div");
      heading.className = "export-group";
      heading.textContent = group.title;
      this.list.append(heading);
      for (const item of items) {
        const option = this.options.get(`${item.what}.${item.format}`);
        const query = item.size ? `?size=${item.size}` : "";
        this.list.append(downloadLink(option.url + query, item.label));
      }
    }
  }
}
