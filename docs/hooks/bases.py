"""MkDocs hook: the "Bases:" line of a class names only public classes.

A class whose base is an implementation detail (a private ``_Name``, or a class that no
public namespace exports) shows that base's own bases instead, recursively, so the line
still says what the class is (``Helix``: ``Curve``, not ``_AnalyticCurve``). The classes
are read from the source by griffe, as mkdocstrings reads them; nothing is imported.
"""

from __future__ import annotations

import html
import re

import griffe

#: Namespaces whose exported names are documented (see docs/api/).
PUBLIC = ("", "geometry", "diagnostics", "methods", "motion", "losses", "plot", "io")

BASES = re.compile(r'(<p class="doc doc-class-bases">\s*Bases: )(?P<items>.*?)(</p>)', re.S)
ITEM = re.compile(r'<code><autoref identifier="(?P<id>[^"]+)"[^>]*>[^<]*</autoref></code>')

_state: dict = {}


def on_config(config):
    _state.clear()
    package = griffe.load("torcharc", search_paths=["."], resolve_aliases=False)
    public = set()
    for name in PUBLIC:
        module = package[name] if name else package
        exports = module.exports
        if exports is None:                  # no __all__: the public names defined there
            exports = [n for n, m in module.members.items()
                       if not n.startswith("_") and not m.is_alias]
        for export in exports:
            member = module.members.get(export)
            if member is None:
                continue
            try:
                target = member.final_target if member.is_alias else member
            except griffe.AliasResolutionError:
                continue
            if target.is_class:
                public.add(target.path)
    _state.update(package=package, public=public)
    return config


def _lookup(path: str):
    try:
        return _state["package"][path.removeprefix("torcharc.")]
    except (KeyError, griffe.AliasResolutionError):
        return None


def _shown(path: str, text: str) -> list[tuple[str, str]]:
    """``(path, name)`` of the bases to show for the base class ``path``."""
    cls = _lookup(path) if path.startswith("torcharc.") else None
    if cls is None or not cls.is_class or path in _state["public"]:
        return [(path, text)]
    out = []
    for base in cls.bases:
        shown = _shown(getattr(base, "canonical_path", str(base)), str(base).rsplit(".")[-1])
        out += [b for b in shown if b not in out]
    return out


def _rewrite(match: re.Match) -> str:
    items: list[str] = []
    for item in ITEM.finditer(match["items"]):
        cls = _lookup(item["id"]) if item["id"].startswith("torcharc.") else None
        if cls is None or item["id"] in _state["public"]:
            shown = [item.group(0)]
        else:
            shown = [f'<code><autoref identifier="{html.escape(p)}" optional hover>'
                     f"{html.escape(name)}</autoref></code>"
                     for p, name in _shown(item["id"], "")]
        items += [s for s in shown if s not in items]
    return match.group(1) + ", ".join(items) + match.group(3) if items else ""


def on_page_content(html_text, page, config, files):
    return BASES.sub(_rewrite, html_text)
