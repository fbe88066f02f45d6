"""Every string an export holds, compressed or not: what a test searches for a path of the
machine that made it."""

from __future__ import annotations

import contextlib
import re
import zlib
from pathlib import Path

import pyarrow.parquet as pq
from rerun.chunk import RrdReader


def exported_text(path: Path) -> str:
    """The export's files as one text: raw bytes, PDF streams inflated, a Parquet file's schema
    metadata and rows, a Rerun recording's chunks."""
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    texts = []
    for file in files:
        data = file.read_bytes()
        texts.append(data.decode("latin-1"))
        if file.suffix == ".pdf":
            for stream in re.findall(rb"stream\r?\n(.*?)\r?\nendstream", data, re.S):
                with contextlib.suppress(zlib.error):
                    texts.append(zlib.decompress(stream).decode("latin-1"))
        elif file.suffix == ".parquet":
            table = pq.read_table(file)
            texts.append(str(table.schema.metadata) + table.to_pandas().to_csv())
        elif file.suffix == ".rrd":
            chunks = RrdReader(file).store().stream()
            texts.extend(str(chunk.to_record_batch().to_pydict()) for chunk in chunks)
    return "\n".join(texts)
