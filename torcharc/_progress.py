"""Progress bars when someone is watching: tqdm on a terminal, nothing otherwise.

tqdm is the optional ``progress`` extra. The command line and the GIF writers show their
bars through [`progress`][torcharc._progress.progress] only, which hands the iterable back
unchanged when tqdm is not installed or standard error is not a terminal (a piped log, a
CI job), so work never depends on the extra and logs hold no bars.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable

__all__ = ["on_terminal", "progress"]


def on_terminal() -> bool:
    """Whether standard error is an interactive terminal (where a bar can redraw itself)."""
    stream = sys.stderr
    try:
        return stream is not None and bool(stream.isatty())
    except (AttributeError, ValueError):          # no isatty, or a closed stream
        return False


def progress(iterable: Iterable, *, desc: str, unit: str = "it", leave: bool = True) -> Iterable:
    """``iterable`` with a tqdm bar on standard error, or ``iterable`` itself.

    Args:
        iterable: what to iterate over.
        desc: the bar's label.
        unit: what one step is called.
        leave: keep the finished bar on screen.

    Returns:
        a ``tqdm`` wrapper of ``iterable`` when tqdm is installed and standard error is a
            terminal; otherwise ``iterable`` unchanged.
    """
    if not on_terminal():
        return iterable
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return iterable
    return tqdm(iterable, desc=desc, unit=unit, leave=leave)
