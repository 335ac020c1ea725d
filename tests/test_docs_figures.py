"""The figure script of the "How it works" page runs and writes every figure as a PNG."""

from __future__ import annotations

import importlib.util
import struct
from pathlib import Path

import pytest

pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "docs" / "figures.py"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# The figures the page shows, by file name.
EXPECTED = {"lurch.png", "table-knots.png", "convergence.png", "methods.png"}


def _load():
    spec = importlib.util.spec_from_file_location("torcharc_docs_figures", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _png_size(data: bytes) -> tuple[int, int]:
    """Width and height from the IHDR chunk, which must come first."""
    assert data[:8] == PNG_SIGNATURE
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    return out, _load().main(out, quick=True)


def test_main_writes_every_figure_into_out_dir(written):
    out, paths = written
    assert {p.name for p in paths} == EXPECTED
    assert sorted(p.name for p in out.iterdir()) == sorted(EXPECTED)
    assert all(Path(p).parent == out for p in paths)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_each_figure_is_a_nontrivial_png(written, name):
    out, _ = written
    data = (out / name).read_bytes()
    width, height = _png_size(data)
    # A real plot at the quick resolution (40 dpi): a few hundred pixels a side, several KB
    # of compressed pixels (an empty canvas compresses to well under 2 KB), and an end chunk.
    assert width >= 200 and height >= 120, (width, height)
    assert len(data) > 5_000
    assert data[-8:-4] == b"IEND"


def test_committed_images_are_the_page_figures_and_small():
    """The page's images exist, are PNGs, and stay modest in size."""
    images = ROOT / "docs" / "images"
    for name in EXPECTED:
        data = (images / name).read_bytes()
        _png_size(data)
        assert len(data) < 160_000, f"docs/images/{name} is {len(data)} bytes"


def test_the_page_shows_every_figure():
    page = (ROOT / "docs" / "how-it-works.md").read_text()
    for name in EXPECTED:
        assert f"images/{name}" in page
