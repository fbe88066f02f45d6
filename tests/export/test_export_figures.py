"""Paper figures opened with their own readers: pypdf for PDF fonts, XML for SVG, Pillow for PNG."""

import io
import xml.etree.ElementTree as ET

import pytest
from export_sample_runs import write_sample_run
from PIL import Image
from pypdf import PdfReader
from support.runs import METAWORLD_ACTIONS as ACTIONS
from support.runs import RunBuilder

from cac_explain import open_run
from cac_explain.export import (
    dimension_styles,
    export_figure,
    timeline_figure,
)

SVG = "{http://www.w3.org/2000/svg}"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return open_run(write_sample_run(tmp_path_factory.mktemp("figures") / "run"))


def pdf_font_subtypes(data: bytes) -> set[str]:
    subtypes = set()
    for page in PdfReader(io.BytesIO(data)).pages:
        for font in page["/Resources"]["/Font"].values():
            font = font.get_object()
            subtypes.add(str(font["/Subtype"]))
            for descendant in font.get("/DescendantFonts", []):
                subtypes.add(str(descendant.get_object()["/Subtype"]))
    return subtypes


@pytest.mark.parametrize("what", ["timeline", "curves"])
def test_pdf_embeds_truetype_fonts_only(run, what):
    subtypes = pdf_font_subtypes(export_figure(run, "pdf", what=what))
    assert subtypes and "/Type3" not in subtypes
    # matplotlib's Type 42 is a TrueType font (or a Type0 font over a CIDFontType2).
    assert subtypes <= {"/TrueType", "/Type0", "/CIDFontType2"}


def test_pdf_text_is_extractable(run):
    text = PdfReader(io.BytesIO(export_figure(run, "pdf"))).pages[0].extract_text()
    assert "gripper effort" in text and "success rate" in text


def test_svg_keeps_text_as_text(run, tmp_path):
    path = export_figure(run, "svg", tmp_path / "figure.svg", "double")
    root = ET.parse(path).getroot()
    texts = {"".join(element.itertext()).strip() for element in root.iter(f"{SVG}text")}
    assert set(ACTIONS) <= texts
    assert {"causal weight", "environment steps", "success rate"} <= texts


def test_png_is_300_dpi_at_column_widths(run):
    single = Image.open(io.BytesIO(export_figure(run, "png", size="single")))
    double = Image.open(io.BytesIO(export_figure(run, "png", size="double")))
    assert single.info["dpi"] == pytest.approx((300, 300), abs=0.01)
    assert single.width == 3.5 * 300 and double.width == 7.0 * 300


def test_exports_are_reproducible(run):
    assert export_figure(run, "pdf") == export_figure(run, "pdf")
    assert export_figure(run, "svg") == export_figure(run, "svg")


def test_each_dimension_keeps_its_colour(run):
    styles = dimension_styles(ACTIONS)
    figure = timeline_figure(run)
    lines = {line.get_label(): line for line in figure.axes[0].get_lines()}
    for name in ACTIONS:
        assert lines[name].get_color() == styles[name].color
    assert len({style.color for style in styles.values()}) == len(ACTIONS)
    many = dimension_styles([f"a{i}" for i in range(17)])
    assert len({(s.color, s.linestyle) for s in many.values()}) == 17


def test_a_run_without_evaluations_draws_the_weights_alone(tmp_path):
    names = {"action_names": ["a0", "a1"], "observation_names": []}
    with RunBuilder(tmp_path / "run", task_id="ace/unknown", algo="ace", **names) as run:
        for step in range(1000, 11000, 1000):
            run.interval(step, [1.2, 0.8])
    figure = timeline_figure(tmp_path / "run")
    assert len(figure.axes) == 1
    with pytest.raises(ValueError, match="no evaluation records"):
        export_figure(tmp_path / "run", "png", what="curves")
    with pytest.raises(ValueError, match="size is one of"):
        export_figure(tmp_path / "run", "png", size="triple")
