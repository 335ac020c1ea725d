"""The README's promises: its quick example runs, and CI runs exactly its two commands.

The documentation pages' code blocks run in test_docs_code.py.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shutil
import stat
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
CI = ROOT / ".ci" / "run"

CPU_TORCH_COMMAND = "pip install torch --index-url https://download.pytorch.org/whl/cpu"
INSTALL_COMMAND = 'pip install -e ".[dev]" && python -m torcharc demo'
TEST_COMMAND = "python -m pytest"

FENCE = re.compile(r"^```(?P<lang>[\w-]*)\n(?P<body>.*?)^```\s*$", re.S | re.M)


def _blocks(text: str, lang: str) -> list[str]:
    return [m["body"] for m in FENCE.finditer(text) if m["lang"] == lang]


def _section(text: str, title: str) -> str:
    match = re.search(rf"^## {re.escape(title)}\s*$(?P<body>.*?)(?=^## |\Z)", text, re.S | re.M)
    assert match, f"README.md has no '## {title}' section"
    return match["body"]


def _exec_blocks(blocks: list[str], name: str) -> str:
    namespace: dict = {"__name__": name}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        for block in blocks:
            exec(compile(block, name, "exec"), namespace)
    return out.getvalue()


# ----------------------------------------------------------------------------- README
def test_readme_quick_example_runs():
    blocks = _blocks(README.read_text(), "python")
    assert blocks, "README.md has no python example"
    out = _exec_blocks(blocks, "README.md")          # one namespace, in order
    factor = float(re.search(r"speed varies by a factor of ([\d.]+)", out)[1])
    assert factor > 1.0


def test_readme_quick_start_has_the_cpu_torch_then_the_two_commands():
    quick = _section(README.read_text(), "Quick start")
    commands = [b.strip() for b in _blocks(quick, "bash")]
    # PyTorch's CPU-only wheel index (as its install selector shows it) before the install.
    assert commands == [CPU_TORCH_COMMAND, INSTALL_COMMAND, TEST_COMMAND]
    assert len(FENCE.findall(quick)) == 3, "the Quick start must hold only these commands"
    # Each of the two follows the marker that .ci/run reads it by.
    for marker, command in [("install-command", INSTALL_COMMAND), ("test-command", TEST_COMMAND)]:
        assert re.search(rf"<!-- {marker} -->\n```bash\n{re.escape(command)}\n```", quick)
    assert "torch==2.13.0" not in README.read_text()          # CI's pin is CI's own


# ----------------------------------------------------------------------------- .ci/run
needs_bash = pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")


def _print_commands(root: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(root / ".ci" / "run"), "--print-commands"],
                          capture_output=True, text=True, stdin=subprocess.DEVNULL, timeout=60)


def test_ci_script_is_an_executable_strict_bash_script():
    text = CI.read_text()
    assert text.startswith("#!/usr/bin/env bash\n")
    assert "\nset -euo pipefail\n" in text
    assert os.stat(CI).st_mode & stat.S_IXUSR
    # The pinned CPU torch comes first; lint and the strict docs build after the tests.
    order = [text.index(s) for s in ("pip install torch==2.13.0\n", 'eval "$install_command"',
                                     'eval "$test_command"', "ruff check .\n",
                                     "mkdocs build --strict\n")]
    assert order == sorted(order)


@needs_bash
def test_ci_runs_the_readme_commands_verbatim():
    proc = _print_commands(ROOT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == [INSTALL_COMMAND, TEST_COMMAND]


@needs_bash
@pytest.mark.parametrize("readme, problem", [
    ("# x\n<!-- test-command -->\n```bash\npython -m pytest\n```\n", "missing marker"),
    ("<!-- install-command -->\n```bash\npip install .\npython -m x\n```\n"
     "<!-- test-command -->\n```bash\npython -m pytest\n```\n", "two lines"),
    ("<!-- install-command -->\n```bash\n```\n"
     "<!-- test-command -->\n```bash\npython -m pytest\n```\n", "empty block"),
    ("<!-- install-command -->\ntext first\n```bash\npip install .\n```\n"
     "<!-- test-command -->\n```bash\npython -m pytest\n```\n", "block not right after"),
])
def test_ci_refuses_a_readme_without_one_clear_command(tmp_path, readme, problem):
    (tmp_path / ".ci").mkdir()
    shutil.copy(CI, tmp_path / ".ci" / "run")
    (tmp_path / "README.md").write_text(readme)
    proc = _print_commands(tmp_path)
    assert proc.returncode != 0, problem
    assert "install-command" in proc.stderr
    assert proc.stdout == ""


@needs_bash
def test_ci_rejects_unknown_arguments():
    proc = subprocess.run(["bash", str(CI), "--bogus"], capture_output=True, text=True,
                          stdin=subprocess.DEVNULL, timeout=60)
    assert proc.returncode == 2
    assert "usage" in proc.stderr


# ----------------------------------------------------------------------------- docs
def test_mkdocs_nav_lists_every_page():
    config = (ROOT / "mkdocs.yml").read_text()
    docs = ROOT / "docs"
    pages = sorted(p.relative_to(docs).as_posix() for p in docs.rglob("*.md"))
    listed = sorted(re.findall(r"^\s+- (?:[^:\n]+: )?(\S+\.md)\s*$", config, re.M))
    assert listed == pages


def test_every_referenced_image_exists():
    """Images linked from the README and the docs pages are committed where the links say."""
    image = re.compile(r"!\[[^\]]*\]\((?P<path>[^)\s]+)\)", re.S)
    pages = [README, *sorted((ROOT / "docs").rglob("*.md"))]
    found = 0
    for page in pages:
        for match in image.finditer(page.read_text()):
            path = match["path"]
            if path.startswith(("http://", "https://")):
                continue
            assert (page.parent / path).is_file(), f"{page.name} links a missing image {path}"
            found += 1
    assert found >= 3
