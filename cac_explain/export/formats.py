"""Every export of a run, in one table: what it is, its file format, the function that writes it,
and how the page's Export menu offers it. The exporter (`dispatch.export`), the command line's
choices and help, the server's media types, its export listing and the page's menu all read it,
so a new export is one row here and its writer. Importing this module costs nothing: writers are
named by their module and function, imported when used.

A writer is called as ``writer(run, what, fmt, out, options)`` (`ExportOptions`) and returns the
bytes when ``out`` is None, else the path it wrote.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

# The families of formats, as the exporters of each kind validate them.
TABLE_FORMATS = ("csv", "json", "parquet")
STAGE_FORMATS = (*TABLE_FORMATS, "txt")
FIGURE_FORMATS = ("pdf", "svg", "png")
VIDEO_FORMATS = ("mp4", "gif")
FILMSTRIP_FORMATS = (*FIGURE_FORMATS, *VIDEO_FORMATS)
GROUP_FORMATS = (*FIGURE_FORMATS, *TABLE_FORMATS, "txt")


@dataclass(frozen=True)
class FileFormat:
    media_type: str
    folder: bool = False  # written as a folder of files, never one download
    file_name: str | None = None  # a fixed name tail instead of "<what>.<format>"


FILE_FORMATS: dict[str, FileFormat] = {
    "csv": FileFormat("text/csv"),
    "json": FileFormat("application/json"),
    "parquet": FileFormat("application/vnd.apache.parquet"),
    "txt": FileFormat("text/plain; charset=utf-8"),
    "pdf": FileFormat("application/pdf"),
    "svg": FileFormat("image/svg+xml"),
    "png": FileFormat("image/png"),
    "rrd": FileFormat("application/octet-stream"),
    "mp4": FileFormat("video/mp4"),
    "gif": FileFormat("image/gif"),
    "ace-csv": FileFormat("text/csv", file_name="causal_weight.csv"),
    "tensorboard": FileFormat("application/octet-stream", folder=True),
}


@dataclass(frozen=True)
class ExportOptions:
    size: str = "single"  # figure width, frame size
    layout: str = "long"  # data tables: one row per (step, dimension) or per step
    step: int | None = None  # a rollout's checkpoint (the nearest; None: the last)


@dataclass(frozen=True)
class Export:
    """One (what, format) a run exports as."""

    what: str
    format: str
    writer: str  # "module:function": a module of cac_explain.export, or a dotted module path
    needs_rendering: bool = False  # shows rollouts: the server encodes only rendered frames
    menu: str | None = None  # the heading the page's Export menu lists it under; None: not listed
    label: str | None = None  # its entry there
    sizes: tuple[str, ...] = ("single",)  # one menu entry per size where there are several

    @property
    def file_format(self) -> FileFormat:
        return FILE_FORMATS[self.format]

    def write(self, run: Any, out: Any, options: ExportOptions) -> Any:
        module, function = self.writer.split(":")
        name = module if "." in module or module == "__main__" else f"cac_explain.export.{module}"
        writer: Callable[..., Any] = getattr(importlib.import_module(name), function)
        return writer(run, self.what, self.format, out, options)


def _rows(what: str, formats: tuple[str, ...], writer: str, **fields: Any) -> list[Export]:
    return [Export(what, fmt, writer, **fields) for fmt in formats]


def _figures(what: str, menu: str | None) -> list[Export]:
    return [
        Export(what, fmt, "figures:write_figure", menu=menu, label=fmt.upper() if menu else None,
               sizes=("single", "double") if menu else ("single",))
        for fmt in FIGURE_FORMATS
    ]  # fmt: skip


# Each kind's first format is its default.
EXPORTS: list[Export] = [
    Export("timeline", "csv", "tables:write_timeline", menu="Timeline data", label="CSV"),
    Export("timeline", "json", "tables:write_timeline", menu="Timeline data", label="JSON"),
    Export("timeline", "parquet", "tables:write_timeline", menu="Timeline data", label="Parquet"),
    *_figures("timeline", "Paper figure"),
    Export("timeline", "rrd", "rerun_export:write_rrd", menu="Rerun", label="timeline .rrd"),
    Export("timeline", "ace-csv", "ace:write_ace_csv"),
    Export("timeline", "tensorboard", "tensorboard:write_tensorboard"),
    Export("curves", "csv", "tables:write_metrics", menu="Metrics", label="CSV"),
    *_rows("curves", ("json", "parquet"), "tables:write_metrics"),
    *_figures("curves", None),
    Export("curves", "rrd", "rerun_export:write_rrd"),
    Export("curves", "tensorboard", "tensorboard:write_tensorboard"),
    Export("stages", "json", "tables:write_stages", menu="Stages", label="JSON"),
    Export("stages", "txt", "tables:write_stages", menu="Stages", label="TXT (sentences)"),
    *_rows("stages", ("csv", "parquet"), "tables:write_stages"),
    *_rows("stages", FILMSTRIP_FORMATS, "filmstrip:write_filmstrip", needs_rendering=True),
    *_rows("terms", TABLE_FORMATS, "tables:write_terms"),
    *_figures("terms", None),
    *_rows("rollout", VIDEO_FORMATS, "video:write_rollout", needs_rendering=True),
    Export("rollout", "rrd", "rerun_export:write_rollout_rrd", needs_rendering=True),
    *_rows("group", GROUP_FORMATS, "group:write_group"),
]
# The page's Export menu, heading by heading (a heading not named here comes last).
MENU_ORDER = ("Paper figure", "Timeline data", "Metrics", "Stages", "Rerun")
# A group is the runs beside RUN in its folder (`group.seed_group`); a server exports the group
# of the runs it serves through its own route, and lists no group in a run's exports.
RUN_ONLY_WHATS = ("group",)
# Read off the rows (`_derive`); kept as the same objects when a row is added, so every module
# that imported them sees it.
FORMATS: dict[str, tuple[str, ...]] = {}
DEFAULT_FORMATS: dict[str, str] = {}
MEDIA_TYPES: dict[str, str] = {}
WHATS: tuple[str, ...] = ()
FOLDER_FORMATS: tuple[str, ...] = ()


def _derive() -> None:
    global WHATS, FOLDER_FORMATS
    WHATS = tuple(dict.fromkeys(row.what for row in EXPORTS))
    FORMATS.clear()
    FORMATS.update(
        {what: tuple(row.format for row in EXPORTS if row.what == what) for what in WHATS}
    )
    DEFAULT_FORMATS.clear()
    DEFAULT_FORMATS.update({what: formats[0] for what, formats in FORMATS.items()})
    MEDIA_TYPES.clear()
    MEDIA_TYPES.update({name: fmt.media_type for name, fmt in FILE_FORMATS.items()})
    FOLDER_FORMATS = tuple(name for name, fmt in FILE_FORMATS.items() if fmt.folder)


_derive()


def add_export(row: Export, file_format: FileFormat | None = None) -> None:
    """Add an export (and its file format, if the table has none of that name) to the table, for
    an extension that ships its own: call it before the command line or the server is built."""
    if file_format is not None:
        FILE_FORMATS.setdefault(row.format, file_format)
    if row.format not in FILE_FORMATS:
        raise ValueError(f"no file format {row.format!r}: give its FileFormat")
    if any(r.what == row.what and r.format == row.format for r in EXPORTS):
        raise ValueError(f"{row.what} already exports as {row.format}")
    EXPORTS.append(row)
    _derive()


def export_row(what: str, fmt: str) -> Export:
    """The table's row for (what, fmt); ValueError naming the choices if there is none."""
    if what not in FORMATS:
        raise ValueError(f"export one of {', '.join(WHATS)}; not {what!r}")
    for row in EXPORTS:
        if row.what == what and row.format == fmt:
            return row
    raise ValueError(f"{what} exports as {', '.join(FORMATS[what])}; not {fmt!r}")


def menu_rows() -> list[Export]:
    """The rows the page's Export menu lists, in its order."""
    listed = [row for row in EXPORTS if row.menu is not None]

    def rank(row: Export) -> int:
        return MENU_ORDER.index(row.menu) if row.menu in MENU_ORDER else len(MENU_ORDER)

    return sorted(listed, key=rank)  # stable: within a heading, the table's order


def formats_in_words() -> str:
    """Each kind and its formats, for the command line's help: "timeline: csv | json | ..."."""
    return "; ".join(f"{what}: {' | '.join(formats)}" for what, formats in FORMATS.items())
