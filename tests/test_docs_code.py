"""Every documentation page's Python code blocks run, in order, as a reader would run them.

The blocks of one page share a namespace (a later block may use what an earlier one made)
and run in a scratch folder, so files they write do not land in the repository. A block
that is not meant to run (an excerpt, a sketch that needs a GPU cluster) is marked by the
HTML comment ``<!-- docs-test: skip REASON -->`` on the line before its fence; the reason
is required.
"""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs"
PAGES = sorted(p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md"))

BLOCK = re.compile(r"(?:^(?P<marker><!--[^\n]*-->)[ \t]*\n)?^```(?P<lang>[\w-]*)[^\n]*\n"
                   r"(?P<body>.*?)^```[ \t]*$", re.S | re.M)
SKIP = re.compile(r"<!-- docs-test: skip (?P<reason>\S.*?) -->")


def python_blocks(text: str) -> list[tuple[str, str | None]]:
    """``(code, skip reason or None)`` of each Python block of a page, in order."""
    blocks = []
    for match in BLOCK.finditer(text):
        if match["lang"] not in ("python", "py"):
            continue
        marker = match["marker"]
        skip = SKIP.fullmatch(marker) if marker else None
        if marker and "docs-test" in marker and skip is None:
            raise ValueError(f"malformed marker {marker!r}: write <!-- docs-test: skip REASON -->")
        blocks.append((match["body"], skip["reason"] if skip else None))
    return blocks


def run_page(page: str) -> tuple[int, str]:
    """Run the page's blocks in one namespace; the number run and what they printed."""
    namespace: dict = {"__name__": f"docs/{page}"}
    out = io.StringIO()
    ran = 0
    with contextlib.redirect_stdout(out):
        for index, (code, skip) in enumerate(python_blocks((DOCS / page).read_text())):
            if skip is not None:
                continue
            exec(compile(code, f"docs/{page} (python block {index + 1})", "exec"), namespace)
            ran += 1
    return ran, out.getvalue()


PAGES_WITH_CODE = [p for p in PAGES if python_blocks((DOCS / p).read_text())]


def test_the_pages_have_code_to_run():
    assert {"getting-started.md", "conventions.md", "motion.md", "learning.md",
            "coming-from-other-libraries.md", "text-and-drawings.md"} <= set(PAGES_WITH_CODE)


@pytest.mark.parametrize("page", PAGES_WITH_CODE)
def test_page_code_blocks_run_in_order(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    ran, _ = run_page(page)
    assert ran > 0, f"docs/{page}: every block is skipped"


def test_learning_page_prints_what_it_says():
    """The losses example's output is quoted in its comments; check the figures."""
    _, out = run_page("learning.md")
    assert "(= 1/12)" in out
    variance = float(re.search(r"speed variance of the slow start: ([\d.]+)", out)[1])
    assert variance == pytest.approx(1 / 12, abs=5e-5)
    length = float(re.search(r"length loss against 1.5: ([\d.]+)", out)[1])
    assert length == pytest.approx(0.25, abs=5e-3)


def test_blocks_are_found_with_their_markers():
    text = ("intro\n```python\na = 1\n```\n<!-- docs-test: skip needs a GPU -->\n"
            "```python\nb = 2\n```\n```bash\nls\n```\n")
    assert python_blocks(text) == [("a = 1\n", None), ("b = 2\n", "needs a GPU")]
    with pytest.raises(ValueError, match="malformed marker"):
        python_blocks("<!-- docs-test: skip -->\n```python\nx\n```\n")
