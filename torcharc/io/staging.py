"""All-or-nothing outputs: every file of a run appears, or none does."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

__all__ = ["staged_outputs"]


@contextlib.contextmanager
def staged_outputs(*paths: str | os.PathLike) -> Iterator[list[Path]]:
    """Write several files all or nothing: temporary names beside ``paths``, renamed at the end.

    On entry each output's folder is created and an empty temporary file is made beside it
    (same folder and extension), so an unwritable path fails before any work. Write each
    output to its temporary path inside the block; leaving it normally renames every
    temporary file onto its output, while an error removes them and the folders made.

    Args:
        *paths: the outputs.

    Yields:
        the temporary paths, in the order of ``paths``.

    Raises:
        IsADirectoryError: an output is an existing folder.
        OSError: an output that cannot be written or renamed; the message starts with it.

    Example:
        >>> with staged_outputs("frames.npz", "preview.gif") as (frames, preview):
        ...     save_animation(anim, frames)
        ...     torcharc.plot.save_animation_gif(anim, preview)
    """
    pending: list[tuple[Path, Path]] = []
    made: list[Path] = []
    done = False
    try:
        for path in map(Path, paths):
            if path.is_dir():
                raise IsADirectoryError(f"{path}: is a directory")
            temp = path.with_name(f".{path.stem}.{os.getpid()}.partial{path.suffix}")
            missing = [p for p in (path.parent, *path.parent.parents) if not p.exists()]
            base = next(p for p in (path.parent, *path.parent.parents) if p.exists())
            if not base.is_dir():
                raise NotADirectoryError(f"{path}: cannot write: {base} is not a folder")
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                made += missing
                open(temp, "x").close()
            except OSError as err:
                raise type(err)(f"{path}: cannot write: {err.strerror or err}") from None
            pending.append((temp, path))
        yield [temp for temp, _ in pending]
        while pending:
            temp, path = pending[0]
            try:
                os.replace(temp, path)
            except OSError as err:
                raise type(err)(f"{path}: cannot write: {err.strerror or err}") from None
            pending.pop(0)
        done = True
    finally:
        if not done:
            for temp, _ in pending:
                temp.unlink(missing_ok=True)
            for folder in made:
                with contextlib.suppress(OSError):
                    folder.rmdir()
