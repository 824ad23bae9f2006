"""Reading a file someone named: a regular file of bounded size, or a one-line ScenarioError.

A FIFO would hang the read, a device (/dev/zero) never end it, a huge file exhaust memory:
all refused before reading. Every layer that reads a named file reads it through here.
"""

from __future__ import annotations

import pathlib
import stat

from planquad.errors import ScenarioError


def read_regular_file(file: pathlib.Path, limit: int, *, what: str) -> bytes:
    """The bytes of `file`, a regular file of at most `limit` bytes (links followed). OSError
    (missing, permission, IsADirectoryError) for the caller to word; ScenarioError for a file
    that is not regular or too large."""
    info = file.stat()
    if stat.S_ISDIR(info.st_mode):
        raise IsADirectoryError(str(file))
    if not stat.S_ISREG(info.st_mode):
        raise ScenarioError(f"{file}: not a regular file (a FIFO, a device, a socket); expected a {what}")
    if info.st_size > limit:
        raise ScenarioError(f"{file}: {info.st_size} bytes, expected a {what} of at most {limit} bytes")
    with open(file, "rb") as f:
        return f.read(limit + 1)[:limit]
