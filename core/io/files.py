"""
File access shared by the readers and writers
==============================================

- :func:`check_readable`: a path that exists, is a file and is not empty, else one clear line.
- :func:`c_stderr_silenced`: capture what C libraries (OpenEXR, libjpeg) print on file
  descriptor 2, so stderr carries Kasumi's one line only.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ..errors import KasumiInputError

__all__ = ["c_stderr_silenced", "check_readable"]


def check_readable(path: str | os.PathLike[str]) -> Path:
    """``path`` as a Path when it is a non-empty regular file, else KasumiInputError saying what is wrong."""
    p = Path(path)
    if not p.exists():
        raise KasumiInputError(f"{p}: no such file; check the path")
    if p.is_dir():
        raise KasumiInputError(f"{p}: is a folder, expected an image file")
    if not p.is_file():  # a FIFO would block the reader, a device has no size
        raise KasumiInputError(f"{p}: not a regular file (a FIFO, device or socket); give the image file itself")
    if p.stat().st_size == 0:
        raise KasumiInputError(f"{p}: the file is empty (0 bytes); re-export or copy it again")
    return p


@contextmanager
def c_stderr_silenced() -> Iterator[list[str]]:
    """Capture what C code writes to file descriptor 2 inside the block.

    The OpenEXR library and libjpeg print their own diagnostic lines (e.g.
    "found corrupt leader", "Corrupt JPEG data") before failing; Kasumi
    reports the failure in one line of its own, so the library's line would
    make the error two lines. Yields a list that, after the block, holds the
    captured lines (for notes). Python-level ``sys.stderr`` is flushed first;
    without a writable temp folder, or when fd 2 cannot be duplicated, the
    block runs unchanged.
    """
    captured: list[str] = []
    with contextlib.suppress(AttributeError, OSError, ValueError):
        sys.stderr.flush()
    with contextlib.ExitStack() as stack:
        try:
            sink = stack.enter_context(tempfile.TemporaryFile())
            saved = os.dup(2)
        except OSError:  # no writable temp folder, or fd 2 cannot be duplicated: stderr as it is
            sink = None
        if sink is None:
            yield captured
            return
        try:
            os.dup2(sink.fileno(), 2)
            yield captured
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            text = sink.read(4096).decode("utf-8", "replace")
            captured.extend(line.strip() for line in text.splitlines() if line.strip())
