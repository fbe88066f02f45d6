// The Export menu: plain download links to /api/runs/{run}/exports. The server lists what each run
// can be exported as, from the export table (cac_explain/export/formats.py), the menu's entries
// first with their heading, label and sizes; the menu shows those, in that order.

import { getJSON, runPath } from "./api.js";
import { Panel } from "./panel.js";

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
    this.options = []; // the ExportOptions the menu lists, in its order
    // A click elsewhere (or on a link: the download has started) closes the menu, and so does
    // Escape.
    document.addEventListener("click", (event) => {
      if (!menu.contains(event.target) || event.target instanceof HTMLAnchorElement) {
        menu.open = false;
      }
    });
    document.addEventListener("keydown", (event) => {
      if (event.key === "Escape") menu.open = false;
    });
  }

  async selectRun(runId) {
    this.runId = runId;
    try {
      const options = await getJSON(`${runPath(runId)}/exports`);
      if (runId !== this.runId) return;
      this.options = options.filter((option) => option.menu);
      this.render();
    } catch (error) {
      console.error("export menu:", error);
    }
  }

  render() {
    this.list.replaceChildren();
    let heading = null;
    for (const option of this.options) {
      if (option.menu !== heading?.textContent) {
        heading = document.createElement("div");
        heading.className = "export-group";
        heading.textContent = option.menu;
        this.list.append(heading);
      }
      // A figure comes at each width it is offered in: "PDF single column", "PDF double column".
      const sized = option.sizes.length > 1;
      for (const size of option.sizes) {
        const label = sized ? `${option.label} ${size} column` : option.label;
        this.list.append(downloadLink(sized ? `${option.url}?size=${size}` : option.url, label));
      }
    }
  }
}
