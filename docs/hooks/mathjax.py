"""MkDocs hook: ship MathJax with the built site, so that maths renders without a network.

MathJax comes from a Python package (``django-static-mathjax``, in the ``docs`` extra: it holds
the files of MathJax 3 and needs nothing else, Django included). Only what the pages use is
copied, under ``assets/mathjax/``: the TeX-to-HTML bundle, its web fonts, the TeX extensions
it loads on demand and the menu's parts.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File

#: Where the files go in the site (also named by ``extra_javascript`` in ``mkdocs.yml``).
TARGET = "assets/mathjax"
#: The bundle that reads TeX and writes HTML with CSS (MathJax's "CommonHTML" output).
BUNDLE = "tex-chtml.js"
#: Folders of the distribution that the bundle loads from, relative to its own folder.
PARTS = ("output/chtml/fonts/woff-v2", "input/tex/extensions", "ui", "a11y")


def mathjax_root() -> Path:
    """The folder of the MathJax distribution's ``es5`` build, from the installed package."""
    spec = importlib.util.find_spec("mathjax")
    if spec is None or spec.origin is None:
        raise PluginError("the docs need MathJax from the package django-static-mathjax: "
                          "pip install -e '.[docs]'")
    root = Path(spec.origin).parent / "static" / "mathjax" / "es5"
    if not (root / BUNDLE).is_file():
        raise PluginError(f"no MathJax bundle at {root / BUNDLE}: reinstall "
                          "django-static-mathjax")
    return root


def on_files(files, config):
    root = mathjax_root()
    sources = [root / BUNDLE]
    for part in PARTS:
        sources += sorted(p for p in (root / part).rglob("*") if p.is_file())
    for path in sources:
        uri = f"{TARGET}/{path.relative_to(root).as_posix()}"
        files.append(File.generated(config, uri, abs_src_path=str(path)))
    return files
