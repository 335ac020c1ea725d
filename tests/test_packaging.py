"""The distribution as a new user installs it: its own name on the package index, and every
install hint (error messages, docstrings, README, docs) spelled with that name or the clone
form ``pip install -e ".[extra]"`` (a hint for another package, a benchmark's peer say, names
that package).

``torcharc`` on the package index is an unrelated project, so ``pip install torcharc[svg]``
would install it. The import name stays ``torcharc``.
"""

from __future__ import annotations

import importlib.metadata
import re
import shlex
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

import torcharc

try:
    import tomllib
except ModuleNotFoundError:                     # Python 3.10: pytest's own TOML reader
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
NAME = PROJECT["name"]
EXTRAS = set(PROJECT["optional-dependencies"])
#: The unrelated project that owns this name on the package index.
TAKEN = "torcharc"

#: Files a user reads install hints in: the package (messages and docstrings), the README,
#: the docs, and the examples and benchmarks that ask for extras.
SOURCES = sorted([*(ROOT / "torcharc").rglob("*.py"), ROOT / "README.md",
                  *(ROOT / "docs").rglob("*.md"), *(ROOT / "docs").rglob("*.py"),
                  *(ROOT / "examples").rglob("*.py"), *(ROOT / "benchmarks").rglob("*.py"),
                  *(ROOT / "benchmarks").rglob("*.md")])

HINT = re.compile(r"pip install\b(?P<rest>(?:(?!pip install)[^\n])*)")
#: One word of a command: an option, a quoted argument or a bare one; a hint ends at the
#: first thing that is none of them (a closing quote or backtick, ``&&``, ``;``, ``#``).
WORD = re.compile(r"""\s+(-[\w-]+|"[^"\n]*"|'[^'\n]*'|[^\s"'`;&#()]+)""")
#: pip options that take a value (the value is not a package).
VALUED = {"-i", "--index-url", "--extra-index-url", "-f", "--find-links", "-c", "-r",
          "--constraint", "--requirement"}


#: Python's implicit concatenation of string literals split over lines: ``"... pip install "
#: \\n "'x[plot]'"`` is one message.
CONTINUED = re.compile(r"""(["'])[ \t]*\n[ \t]*\1""")


def hints(text: str) -> list[list[str]]:
    """The words of every ``pip install`` command in ``text``."""
    text = CONTINUED.sub("", text)
    found = []
    for match in HINT.finditer(text):
        rest, words, pos = match["rest"], [], 0
        while (word := WORD.match(rest, pos)) is not None:
            words.append(shlex.split(word[1])[0] if word[1][0] in "\"'" else word[1])
            pos = word.end()
        found.append(words)
    return found


def problems(words: list[str]) -> list[str]:
    """What is wrong with one hint's words (empty when it installs the right thing)."""
    bad, editable, skip = [], False, False
    for word in words:
        if skip:
            skip = False
            continue
        if word in VALUED:
            skip = True
            continue
        if word in ("-e", "--editable"):
            editable = True
            continue
        if word.startswith("-"):
            continue
        match = re.fullmatch(r"(?P<name>[\w.-]+?)(?:\[(?P<extras>[\w,\s-]*)\])?"
                             r"(?:[<>=!~].*)?", word)
        if match is None:
            bad.append(f"{word!r} is not a requirement")
            continue
        extras = {e.strip() for e in (match["extras"] or "").split(",") if e.strip()}
        ours = match["name"] == "." or canonicalize_name(match["name"]) == canonicalize_name(NAME)
        if ours and extras - EXTRAS:
            bad.append(f"{word!r}: no extra {sorted(extras - EXTRAS)} (extras: {sorted(EXTRAS)})")
        name = canonicalize_name(match["name"]) if match["name"] != "." else "."
        if name == ".":
            if not editable:
                bad.append(f"{word!r}: the clone form is pip install -e \".[extra]\"")
        elif name == TAKEN:
            bad.append(f"{word!r} installs the unrelated {TAKEN!r} of the package index, not "
                       f"this project ({NAME})")
        elif name != canonicalize_name(NAME) and extras & EXTRAS:
            bad.append(f"{word!r}: this project's extras under another name (use {NAME})")
        editable = False                            # any other name: a third-party package
    return bad


def test_the_distribution_has_a_name_of_its_own():
    # "torcharc" on the package index is another project.
    assert canonicalize_name(NAME) != "torcharc"
    assert f'"{NAME}[' in (ROOT / "pyproject.toml").read_text()     # the dev extra's self-reference


def test_importlib_metadata_finds_the_distribution():
    dist = importlib.metadata.distribution(NAME)
    assert dist.version == torcharc.__version__
    assert NAME in importlib.metadata.packages_distributions()["torcharc"]
    requirements = {canonicalize_name(Requirement(r).name) for r in dist.requires or []}
    assert {"torch", "torchdiffeq", "numpy"} <= requirements


def test_every_install_hint_uses_the_distribution_name():
    bad, count = [], 0
    for path in SOURCES:
        for words in hints(path.read_text(errors="replace")):
            count += 1
            bad += [f"{path.relative_to(ROOT)}: pip install {' '.join(words)}: {p}"
                    for p in problems(words) or ([] if words else ["nothing to install"])]
    assert count >= 10, f"only {count} install hints found: the scan is broken"
    assert not bad, "\n".join(bad)


def test_extras_are_named_with_the_distribution():
    """``torcharc[svg]`` in prose is an install hint too (for the other project)."""
    bad = [f"{path.relative_to(ROOT)}: {m[0]}" for path in SOURCES
           for m in re.finditer(r"\btorcharc\[[\w,\s-]*\]", path.read_text(errors="replace"))]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("text, words", [
    ("raise ImportError(\"needs it: pip install 'torch-arclength[svg]'\") from err",
     ["torch-arclength[svg]"]),
    ('pip install -e ".[dev]" && python -m torcharc demo', ["-e", ".[dev]"]),
    ("pip install torch --index-url https://download.pytorch.org/whl/cpu",
     ["torch", "--index-url", "https://download.pytorch.org/whl/cpu"]),
    ('`pip install "torcharc[plot]"`); figures', ["torcharc[plot]"]),
    ('`pip install "x[plot]"`, or `pip install -e ".[plot]"` in a clone', None),
    ("raise ImportError(\"needs it: pip install \"\n      \"'torch-arclength[plot]' (or not)\")",
     ["torch-arclength[plot]"]),
    ('pip install "torch-arclength[svg,fonts,gltf]"    # svgelements', [
        "torch-arclength[svg,fonts,gltf]"]),
])
def test_hints_are_read_as_a_shell_reads_them(text, words):
    expected = [["x[plot]"], ["-e", ".[plot]"]] if words is None else [words]
    assert hints(text) == expected


@pytest.mark.parametrize("words, wrong", [
    (["torcharc[svg]"], "unrelated"),                     # the other project on the index
    (["torcharc"], "unrelated"),
    (["torch-arc[svg,plot]"], "another name"),
    ([".[svg]"], "clone form"),                           # not editable: a copy, not a clone
    (["torch-arclength[nope]"], "no extra"),
    (["-e", ".[dev,nope]"], "no extra"),
])
def test_wrong_hints_are_reported(words, wrong):
    assert any(wrong in p for p in problems(words))


@pytest.mark.parametrize("words", [
    ["torch-arclength"], ["torch_arclength[svg,fonts]"], ["-e", ".[dev]"], ["-e", "."],
    ["torch", "--index-url", "https://download.pytorch.org/whl/cpu"], ["svgpathtools"],
    ["torchode"],                                         # a peer, not this project
])
def test_right_hints_pass(words):
    assert problems(words) == []


def test_declared_floors_have_what_the_code_calls():
    """The floors are the versions the suite runs on: torch >= 2.13 (CI's pinned build; the
    code itself needs ``torch.OutOfMemoryError``, 2.5), torchdiffeq >= 0.2.5 (the ``heun3``
    solver came in 0.2.4). Lowering a floor needs the suite run on that version first: each
    floor must be at most what is installed here, so the run that passes is on a declared
    version."""
    floors = {}
    for line in PROJECT["dependencies"]:
        req = Requirement(line)
        floors[canonicalize_name(req.name)] = min(
            (Version(s.version) for s in req.specifier if s.operator == ">="), default=None)
    assert floors["torch"] >= Version("2.13") and floors["torchdiffeq"] >= Version("0.2.5")
    from importlib.metadata import version

    for name in ("torch", "torchdiffeq"):
        assert Version(Version(version(name)).base_version) >= floors[name]
    import torch
    from torchdiffeq._impl.odeint import SOLVERS

    from torcharc.methods import FIXED_STEP_SOLVERS

    assert hasattr(torch, "OutOfMemoryError") and hasattr(torch.compiler, "is_compiling")
    assert set(FIXED_STEP_SOLVERS) <= set(SOLVERS)
