"""The documentation as a reader gets it: no Sphinx markup, nothing from the network.

The docstrings are checked in the source (fast); the built site is checked after one
``mkdocs build --strict`` into a scratch folder (skipped where the docs extra is missing).
"""

from __future__ import annotations

import ast
import contextlib
import html
import logging
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "torcharc"

#: A Sphinx role, ``:meth:`x```; the docs use markdown cross-references ``[x][torcharc.x]``.
SPHINX_ROLE = re.compile(r":(?:py:)?(?:meth|class|func|attr|mod|data|exc|obj|const|ref):`")


def _docstrings(path: Path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            doc = ast.get_docstring(node, clean=False)
            if doc:
                yield getattr(node, "name", path.stem), doc


def test_docstrings_have_no_sphinx_roles():
    found = [f"{path.relative_to(ROOT)}: {name}: {m.group(0)}"
             for path in sorted(PACKAGE.rglob("*.py"))
             for name, doc in _docstrings(path)
             for m in SPHINX_ROLE.finditer(doc)]
    assert not found, "Sphinx roles in docstrings (write [name][torcharc.name]):\n" + "\n".join(
        found)


def test_docstrings_have_no_restructuredtext_blocks():
    """``text::`` and ``.. directive::`` are reStructuredText; markdown shows them as written."""
    rst = re.compile(r"(?:[^:\s]::[ \t]*$|^\s*\.\. [a-z-]+::)", re.M)
    found = [f"{path.relative_to(ROOT)}: {name}: {m.group(0).strip()}"
             for path in sorted(PACKAGE.rglob("*.py"))
             for name, doc in _docstrings(path)
             for m in rst.finditer(doc)]
    assert not found, "\n".join(found)


def test_sphinx_role_pattern():
    assert SPHINX_ROLE.search("see :meth:`t_of_s`") and SPHINX_ROLE.search(":py:class:`Curve`")
    assert not SPHINX_ROLE.search("see [`t_of_s`][torcharc.ArcLengthTable.t_of_s]")


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    out = tmp_path_factory.mktemp("site")
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet",
                           "--site-dir", str(out)], cwd=ROOT, capture_output=True, text=True,
                          timeout=600, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out


def _pages(site: Path) -> dict[str, str]:
    return {p.relative_to(site).as_posix(): p.read_text() for p in site.rglob("*.html")}


def _text(page: str) -> str:
    """The page's visible text, roughly: tags and scripts removed, entities decoded."""
    page = re.sub(r"<(script|style)\b.*?</\1>", " ", page, flags=re.S)
    return html.unescape(re.sub(r"<[^>]+>", "", page))


def test_site_has_one_page_per_api_concept(site):
    pages = _pages(site)
    for concept in ("curves", "arc-length", "inversion", "reparametrisation", "motion",
                    "geometry", "diagnostics", "losses", "methods"):
        assert f"api/{concept}.html" in pages, concept
    methods = pages["api/methods.html"]
    for config in ("Quadrature", "Table", "ODE", "Newton"):
        assert f'id="torcharc.methods.{config}"' in methods, config
    geometry = pages["api/geometry.html"]
    for name in ("rotation_minimizing_frame", "closest_point", "Frame", "quaternion_to_matrix"):
        assert f'id="torcharc.geometry.{name}"' in geometry, name


def test_every_public_name_has_a_reference_entry(site):
    """Each exported name is documented once, under the path users import it from."""
    import importlib
    import inspect

    ids: dict[str, int] = {}
    for page in _pages(site).values():
        for ident in re.findall(r'<h[1-6] id="(torcharc[\w.]*)"', page):
            ids[ident] = ids.get(ident, 0) + 1
    missing, repeated = [], []
    for namespace in ("torcharc", "torcharc.geometry", "torcharc.diagnostics",
                      "torcharc.losses", "torcharc.plot", "torcharc.methods", "torcharc.io"):
        module = importlib.import_module(namespace)
        names = getattr(module, "__all__", None) or [
            n for n, v in vars(module).items() if not n.startswith("_")
            and getattr(v, "__module__", None) == namespace and inspect.isclass(v)]
        for name in names:
            if name.startswith("__") or inspect.ismodule(getattr(module, name)):
                continue
            count = ids.get(f"{namespace}.{name}", 0)
            (missing if count == 0 else repeated if count > 1 else []).append(
                f"{namespace}.{name}")
    assert not missing, f"public names without a reference entry: {missing}"
    assert not repeated, f"public names documented more than once: {repeated}"


def test_rendered_pages_have_no_sphinx_roles(site):
    found = {name: SPHINX_ROLE.findall(_text(page)) for name, page in _pages(site).items()}
    found = {name: roles for name, roles in found.items() if roles}
    assert not found, found


#: A tag that makes the browser fetch from another host.
REMOTE = re.compile(r"<(?:script|link|img|iframe)\b[^>]*\b(?:src|href)=\"(?:https?:)?//", re.I)


def test_remote_pattern():
    assert REMOTE.search('<script src="https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js">')
    assert REMOTE.search('<link rel="stylesheet" href="//fonts.googleapis.com/css?family=Roboto">')
    assert not REMOTE.search('<script src="../assets/mathjax/tex-chtml.js">')
    assert not REMOTE.search('<a href="https://pytorch.org">PyTorch</a>')    # a link, not a load


def test_site_loads_nothing_from_the_network(site):
    for name, page in _pages(site).items():
        assert not REMOTE.search(page), f"{name}: {REMOTE.search(page).group(0)}"
    css = "".join(p.read_text(errors="replace") for p in site.rglob("*.css"))
    assert not re.search(r"@import\s+url\([\"']?https?:", css)


def test_maths_renderer_ships_with_the_site(site):
    page = _pages(site)["how-it-works.html"]
    scripts = re.findall(r'<script src="([^"]+)"', page)
    config = next(i for i, s in enumerate(scripts) if s.endswith("javascripts/mathjax.js"))
    bundle = next(i for i, s in enumerate(scripts) if s.endswith("assets/mathjax/tex-chtml.js"))
    assert config < bundle                      # the settings are read when MathJax starts
    assert 'class="arithmatex"' in page
    mathjax = site / "assets" / "mathjax"
    assert (mathjax / "tex-chtml.js").stat().st_size > 100_000
    assert list((mathjax / "output" / "chtml" / "fonts" / "woff-v2").glob("*.woff"))


def test_class_bases_name_only_public_classes(site):
    bases = re.compile(r'<p class="doc doc-class-bases">(.*?)</p>', re.S)
    for name, page in _pages(site).items():
        for match in bases.finditer(page):
            shown = re.findall(r">([^<>]+)</(?:a|span)>", match.group(1))
            assert shown and not any(b.startswith("_") for b in shown), (name, shown)
    curves = _pages(site)["api/curves.html"]
    helix = curves[curves.index('id="torcharc.Helix"'):]
    assert re.search(r"Bases: <code><a [^>]*>Curve</a>", helix)      # not _AnalyticCurve


# ---------------------------------------------------------------------------- returns sections
#: The objects the reference renders: each ``::: identifier`` of the docs' pages.
DIRECTIVE = re.compile(r"^::: (torcharc[\w.]*)", re.M)


def _rendered_objects():
    """Every object mkdocstrings renders from the ``:::`` directives, with its members
    (the filters of mkdocs.yml: no ``_private`` names except ``_derivatives``)."""
    griffe = pytest.importorskip("griffe")
    logging.getLogger("griffe").setLevel(logging.ERROR)
    package = griffe.load("torcharc", search_paths=[str(ROOT)], docstring_parser="google",
                          resolve_aliases=True)
    roots = sorted({m for p in (ROOT / "docs").rglob("*.md")
                    for m in DIRECTIVE.findall(p.read_text())})
    seen: dict[str, object] = {}

    def visit(obj):
        obj = obj.final_target if obj.is_alias else obj
        if obj.path in seen or not obj.path.startswith("torcharc"):
            return
        seen[obj.path] = obj
        exports = set(obj.exports or ()) if obj.is_module else None
        for name, member in obj.members.items():
            if name.startswith("_") and not name.startswith("__") and name != "_derivatives":
                continue
            if exports is not None and member.is_alias and name not in exports:
                continue                            # an import the module does not export
            with contextlib.suppress(Exception):    # an alias to outside the package
                visit(member)

    for path in roots:
        visit(package[path.removeprefix("torcharc.")] if path != "torcharc" else package)
    return roots, seen


def _returns_entries(obj) -> list[list]:
    if not obj.docstring:
        return []
    sections = obj.docstring.parse("google", warn_unknown_params=False,
                                   warn_missing_types=False)
    return [s.value for s in sections if s.kind.value == "returns"]


def _tuple_size(obj) -> int | None:
    """The number of elements of a ``tuple[...]`` return annotation, else None."""
    returns = getattr(obj, "returns", None)
    text = str(returns) if returns is not None else ""
    match = re.fullmatch(r"tuple\[(.*)\]", text)
    if not match or "..." in match[1]:
        return None
    depth, count = 0, 1
    for char in match[1]:
        depth += char in "[(" and 1 or (-1 if char in "])" else 0)
        count += char == "," and depth == 0
    return count


def test_every_rendered_object_is_found():
    roots, seen = _rendered_objects()
    assert len(roots) > 40 and len(seen) > len(roots)
    for name in ("torcharc.invert", "torcharc.ArcLengthTable.t_of_s",
                 "torcharc.io.read_glyphs", "torcharc.diagnostics.compare_inversions"):
        assert any(path.endswith(name.rsplit(".", 1)[-1]) for path in seen), name


def test_returns_sections_have_one_entry():
    """Google style: a Returns line that is not indented starts another return value, so
    wrapped prose must indent its continuation lines (mkdocstrings showed the second line of
    `invert`'s as a second ``Tensor`` it returns). One entry, or one named entry per element
    of a ``tuple[...]`` return annotation."""
    _, seen = _rendered_objects()
    bad = []
    for path, obj in seen.items():
        for entries in _returns_entries(obj):
            size = _tuple_size(obj)
            if size is None and len(entries) != 1:
                bad.append(f"{path}: {len(entries)} return entries, one expected")
            elif size is not None and len(entries) not in (1, size):
                bad.append(f"{path}: {len(entries)} return entries for a {size}-tuple")
            elif size is not None and len(entries) == size and not all(e.name for e in entries):
                bad.append(f"{path}: name each element of the returned tuple (name: text)")
    assert not bad, "\n".join(bad)


def test_returns_check_sees_a_wrapped_line():
    """The check's premise: an unindented continuation parses as a second entry."""
    griffe = pytest.importorskip("griffe")
    def returns(text):
        doc = griffe.Docstring("Summary.\n\nReturns:\n" + text, parser="google")
        return next(s.value for s in doc.parse(warn_missing_types=False)
                    if s.kind.value == "returns")

    wrapped = returns("    the first line\n    of one description.\n")
    indented = returns("    the first line\n        of one description.\n")
    assert len(wrapped) == 2 and len(indented) == 1


# ---------------------------------------------------------------------------- offline site
def test_config_writes_pages_as_files():
    """``use_directory_urls: false``: links go to ``page.html``, which a browser opens from
    disk; folder URLs (``page/``) show a folder listing there."""
    yaml = pytest.importorskip("yaml")
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text().replace("!!python", "#"))
    assert config["use_directory_urls"] is False


LINK = re.compile(r"""<(?:a|link|script|img)\b[^>]*?\b(?:href|src)="([^"#?]*)[^"]*\"""", re.I)


def test_site_links_open_from_disk(site):
    """Every link between pages, stylesheet, script and picture names a file of the site."""
    broken = []
    for path in site.rglob("*.html"):
        if path.name == "404.html":             # a web server's page: links from the root
            continue
        for target in LINK.findall(path.read_text()):
            if not target or re.match(r"[a-z][a-z0-9+.-]*:|//", target, re.I):
                continue                        # an anchor on the page, or another host
            resolved = (path.parent / html.unescape(target)).resolve()
            if not resolved.is_file():
                broken.append(f"{path.relative_to(site)} -> {target}")
    assert not broken, "\n".join(broken[:20])
    assert (site / "api" / "curves.html").is_file() and not (site / "api" / "curves").exists()
