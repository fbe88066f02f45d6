"""A copy of the dashboard's page with a toy card added by the recipe of docs/extending.md ("A new
panel"): its module, its element in index.html and its row in app.js's `panels` list, nothing
else. `cac-explain serve --page` serves such a copy."""

from __future__ import annotations

import shutil
from pathlib import Path

from cac_explain.server.app import web_dir

# The card's module: the run it was shown and the step of the slider's interval.
TOY_PANEL = """\
import { Panel } from "./panel.js";

export class ToyPanel extends Panel {
  constructor(card) {
    super();
    this.text = card.querySelector("#toy-step");
    this.runId = null;
  }

  selectRun(runId) {
    this.runId = runId;
  }

  show(view) {
    this.text.textContent = `${this.runId} at step ${view.step}`;
  }
}
"""
TOY_CARD = (
    '<section class="card run-only" id="toy-card"><h2>Toy</h2><p id="toy-step"></p></section>'
)
TOY_IMPORT = 'import { ToyPanel } from "./toy.js";\n'
TOY_ROW = '  new ToyPanel($("toy-card")),\n'


def page_with_toy_panel(folder: Path) -> Path:
    """The installed page copied to ``folder``, the toy card added: ``folder``."""
    shutil.copytree(web_dir(), folder)
    (folder / "toy.js").write_text(TOY_PANEL)
    index = folder / "index.html"
    html = index.read_text()
    assert html.count("</main>") == 1
    index.write_text(html.replace("</main>", f"  {TOY_CARD}\n  </main>"))
    app = folder / "app.js"
    script = app.read_text()
    first_import = script.index("\nimport ") + 1
    script = script[:first_import] + TOY_IMPORT + script[first_import:]
    # The row goes last in the list, before the line that closes it.
    list_end = script.index("\n];\n", script.index("const panels = [\n")) + 1
    app.write_text(script[:list_end] + TOY_ROW + script[list_end:])
    return folder
