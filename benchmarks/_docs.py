"""Writing a benchmark's tables into ``docs/performance.md``, between its markers."""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
from pathlib import Path

import torch

DOC = Path(__file__).resolve().parent.parent / "docs" / "performance.md"


def cpu_name() -> str:
    """The CPU's model name and the number of cores this process may use."""
    name = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f"{name}, {cores} cores"


def revision() -> str:
    """``git describe --always --dirty`` of the repository, or "unknown"."""
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=DOC.parent,
                             capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() or "unknown"


def section(lines: list[str], command: str, threads: int | str) -> list[str]:
    """The lines, under a note of the command, machine and threads that produced them."""
    today = datetime.date.today().isoformat()
    return [f"*Produced by `{command.strip()}` on {cpu_name()}, threads: {threads}, "
            f"torch {torch.__version__}, torcharc at {revision()}, {today}.*", ""] + lines


def write_section(name: str, lines: list[str], command: str, threads: int | str,
                  doc: Path = DOC) -> None:
    """Replace the text between ``<!-- name:begin -->`` and ``<!-- name:end -->`` in ``doc``."""
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    text = doc.read_text(encoding="utf-8")
    if begin not in text or end not in text:
        raise SystemExit(f"{doc}: markers {begin} / {end} not found")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    body = "\n".join(section(lines, command, threads))
    doc.write_text(f"{head}{begin}\n{body}\n{end}{tail}", encoding="utf-8")
    print(f"wrote the {name} section of {doc}")
