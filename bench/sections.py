"""The marked sections of docs/benchmarks.md that each benchmark script writes on its own."""

from __future__ import annotations

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "benchmarks.md"
_ANY = re.compile(r"<!-- (\w+) benchmark: begin -->.*?<!-- \1 benchmark: end -->", re.S)


def markers(name: str) -> tuple[str, str]:
    return f"<!-- {name} benchmark: begin -->", f"<!-- {name} benchmark: end -->"


def kept_sections(doc: Path = DOC) -> list[str]:
    """Every marked section of `doc` (to carry over when the rest of it is rewritten)."""
    return [m.group(0) for m in _ANY.finditer(doc.read_text())] if doc.exists() else []


def write_section(name: str, lines: list[str], doc: Path = DOC) -> Path:
    """Replace (or append) the section `name` of `doc` with `lines`, between its markers."""
    begin, end = markers(name)
    text = doc.read_text() if doc.exists() else "# Benchmarks\n"
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)
    block = "\n".join([begin, *lines, end])
    text = (
        pattern.sub(lambda _: block, text) if pattern.search(text) else text.rstrip() + "\n\n" + block + "\n"
    )
    doc.write_text(text)
    return doc
