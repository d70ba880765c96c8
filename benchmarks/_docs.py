"""What every benchmark script shares: the machine line and writing a page of docs/ atomically."""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"


def machine() -> str:
    import warp as wp

    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"Python {sys.version.split()[0]}, warp {wp.__version__}")


def replace_block(page: str, marker: str, lines: list[str]) -> str:
    """``page`` with the lines between ``<!-- marker: begin -->`` and ``<!-- marker: end -->`` (a
    generated part of a page otherwise written by hand) replaced by ``lines``."""
    begin, end = f"<!-- {marker}: begin -->", f"<!-- {marker}: end -->"
    head, rest = page.split(begin, 1)
    _, tail = rest.split(end, 1)
    return head + "\n".join([begin, *lines, end]) + tail


def write_doc(name: str, text: str) -> Path:
    """Write ``docs/name`` through a temporary file, so an interrupted run leaves the old page."""
    DOCS.mkdir(exist_ok=True)
    out = DOCS / name
    tmp = out.with_suffix(out.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, out)
    return out
