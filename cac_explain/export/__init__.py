"""Exports of a run: data (CSV, JSON, Parquet), paper figures (PDF, SVG, PNG), Rerun recordings
(.rrd), rollout videos (MP4, GIF), the ACE ``causal_weight.csv`` layout. See docs/export.md; the
importers (ACE's csv, Stable-Baselines3) are `cac_explain.importers`.

Every ``export_*`` function takes a Run or a run directory and returns the bytes when ``out`` is
None, or writes ``out`` and returns its path. Heavy libraries (matplotlib, rerun, imageio) load
on first use, so importing this package stays cheap.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from cac_explain.export.formats import (
    DEFAULT_FORMATS,
    FIGURE_FORMATS,
    FORMATS,
    TABLE_FORMATS,
    WHATS,
)
from cac_explain.lazy import lazy_attributes

# Names imported on first use (PEP 562): the command line reads the export table
# (`export.formats`) to build its options without paying for pandas.
_EXPORTS = {
    "export_ace_csv": "ace",
    "default_out": "dispatch",
    "export": "dispatch",
    "curves_figure": "figures",
    "export_figure": "figures",
    "figure_bytes": "figures",
    "timeline_figure": "figures",
    "export_rrd": "rerun_export",
    "OKABE_ITO": "style",
    "dimension_styles": "style",
    "export_metrics": "tables",
    "export_stages": "tables",
    "export_terms": "tables",
    "export_timeline": "tables",
    "metrics_table": "tables",
    "stages_table": "tables",
    "terms_table": "tables",
    "timeline_table": "tables",
}
__getattr__ = lazy_attributes(__name__, _EXPORTS)

if TYPE_CHECKING:
    from cac_explain.export.ace import export_ace_csv
    from cac_explain.export.dispatch import default_out, export
    from cac_explain.export.figures import (
        curves_figure,
        export_figure,
        figure_bytes,
        timeline_figure,
    )
    from cac_explain.export.rerun_export import export_rrd
    from cac_explain.export.style import OKABE_ITO, dimension_styles
    from cac_explain.export.tables import (
        export_metrics,
        export_stages,
        export_terms,
        export_timeline,
        metrics_table,
        stages_table,
        terms_table,
        timeline_table,
    )

__all__ = [
    "DEFAULT_FORMATS",
    "FIGURE_FORMATS",
    "FORMATS",
    "OKABE_ITO",
    "TABLE_FORMATS",
    "WHATS",
    "curves_figure",
    "default_out",
    "dimension_styles",
    "export",
    "export_ace_csv",
    "export_figure",
    "export_metrics",
    "export_rrd",
    "export_stages",
    "export_terms",
    "export_timeline",
    "figure_bytes",
    "metrics_table",
    "stages_table",
    "terms_table",
    "timeline_figure",
    "timeline_table",
]
