"""The page's cards are one list: app.js's `panels` is the only place in web/*.js that makes a
Panel (web/panel.js), every Panel is made there, and every card of web/index.html is the element
of one of its rows. A card outside the list would be drawn by nothing the page drives."""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path

from support.page import TOY_CARD, TOY_PANEL, TOY_ROW, page_with_toy_panel

from cac_explain.server.app import web_dir

# The page's own cards, which app.js draws itself: the slider that drives the panels, and the
# card an empty folder shows instead of them.
PAGE_CARDS = {"slider-card", "welcome"}
PANEL_CLASS = re.compile(r"^export class (\w+) extends Panel\b", re.M)
PANEL_LIST = re.compile(r"^const panels = \[\n(.*?)^\];", re.M | re.S)
ROW = re.compile(r'^  new (\w+)\(\$\("([\w-]+)"\)', re.M)


class _Cards(HTMLParser):
    """The ids of an HTML page's elements, and of those with the class "card" (None: no id)."""

    def __init__(self) -> None:
        super().__init__()
        self.ids: set[str] = set()
        self.cards: list[str | None] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        attributes = dict(attrs)
        if attributes.get("id"):
            self.ids.add(attributes["id"])
        if "card" in (attributes.get("class") or "").split():
            self.cards.append(attributes.get("id"))


def panel_problems(scripts: dict[str, str], index_html: str) -> list[str]:
    """What breaks the one list of panels, given the page's scripts (file name -> text) and its
    index.html: a second list or a Panel made outside the list, a Panel in no row, a row whose
    element is not in the page, a card no row draws."""
    problems: list[str] = []
    classes = {name: file for file, text in scripts.items() for name in PANEL_CLASS.findall(text)}
    lists = [(file, found) for file, text in scripts.items() for found in PANEL_LIST.finditer(text)]
    if len(lists) != 1:
        places = ", ".join(file for file, _ in lists) or "none"
        return [f"{len(lists)} lists of panels (`const panels = [`) in web/*.js: {places}"]
    ((list_file, panel_list),) = lists
    for file, text in scripts.items():
        for made in re.finditer(r"\bnew (\w+)\(", text):
            inside = file == list_file and panel_list.start() <= made.start() < panel_list.end()
            if made.group(1) in classes and not inside:
                line = text.count("\n", 0, made.start()) + 1
                problems.append(f"{file}:{line}: a {made.group(1)} made outside the panels list")
    rows = ROW.findall(panel_list.group(1))
    registered = {name for name, _ in rows}
    for name, file in classes.items():
        if name not in registered:
            problems.append(f"{file}: {name} is in no row of the panels list")
    page = _Cards()
    page.feed(index_html)
    for name, element in rows:
        if element not in page.ids:
            problems.append(f"{list_file}: the row of {name} names #{element}, not in index.html")
    drawn = {element for _, element in rows} | PAGE_CARDS
    for card in page.cards:
        if card is None:
            problems.append("index.html: a card without an id, which no row can name")
        elif card not in drawn:
            problems.append(f"index.html: the card #{card} is drawn by no panel of the list")
    return problems


def _page(folder: Path) -> tuple[dict[str, str], str]:
    scripts = {path.name: path.read_text() for path in sorted(folder.glob("*.js"))}
    return scripts, (folder / "index.html").read_text()


def test_every_card_of_the_page_is_a_row_of_the_one_panels_list():
    scripts, index_html = _page(web_dir())
    assert panel_problems(scripts, index_html) == []
    (panel_list,) = PANEL_LIST.findall(scripts["app.js"])
    # The cards app.js drew itself before they were panels are rows too.
    assert {"TimelinePanel", "WeightsPanel", "ObservationsPanel", "ExplorationPanel"} <= {
        name for name, _ in ROW.findall(panel_list)
    }


def test_the_check_finds_a_second_list_a_stray_panel_and_a_card_no_panel_draws():
    scripts, index_html = _page(web_dir())
    second = {**scripts, "extra.js": 'const panels = [\n  new ScenePanel($("scene-card")),\n];\n'}
    assert panel_problems(second, index_html) == [
        "2 lists of panels (`const panels = [`) in web/*.js: app.js, extra.js"
    ]
    made_elsewhere = {**scripts, "extra.js": 'const more = [new ScenePanel($("scene-card"))];\n'}
    assert panel_problems(made_elsewhere, index_html) == [
        "extra.js:1: a ScenePanel made outside the panels list"
    ]
    unlisted = {**scripts, "toy.js": TOY_PANEL}
    assert panel_problems(unlisted, index_html) == [
        "toy.js: ToyPanel is in no row of the panels list"
    ]
    card = index_html.replace("</main>", f"{TOY_CARD}</main>")
    assert panel_problems(scripts, card) == [
        "index.html: the card #toy-card is drawn by no panel of the list"
    ]
    nameless = index_html.replace("</main>", '<section class="card"></section></main>')
    assert panel_problems(scripts, nameless) == [
        "index.html: a card without an id, which no row can name"
    ]
    row = {
        **scripts,
        "app.js": scripts["app.js"].replace("const panels = [\n", f"const panels = [\n{TOY_ROW}"),
    }
    assert panel_problems({**row, "toy.js": TOY_PANEL}, index_html) == [
        "app.js: the row of ToyPanel names #toy-card, not in index.html"
    ]


def test_the_recipe_for_a_new_panel_keeps_the_one_list(tmp_path):
    """A card added as docs/extending.md says (its module, its element, its row) passes."""
    scripts, index_html = _page(page_with_toy_panel(tmp_path / "page"))
    assert panel_problems(scripts, index_html) == []
    (panel_list,) = PANEL_LIST.findall(scripts["app.js"])
    assert ("ToyPanel", "toy-card") in ROW.findall(panel_list)
