"""Files in and out: a named file read only if regular and bounded; an output written atomically.

A FIFO would hang the read, a device (/dev/zero) never end it, a huge file exhaust memory:
all refused before reading. An output (a figure, a table) is written to a temporary name
no one else can have planted a link at (a fresh private folder beside it) and renamed when
complete. Every layer reads named files and writes outputs through here.
"""

from __future__ import annotations

import contextlib
import os
import pathlib
import stat

from planquad.errors import OutputError, ScenarioError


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


@contextlib.contextmanager
def written_atomically(target: pathlib.Path):
    """A temporary name beside `target` to write to; renamed to `target` only when the block
    ends without an error (else removed), so no output is ever seen half-written and a good
    old one survives a failed new one. Never writes through a link at `target`, nor at the
    temporary name: that name is inside a folder made for this write alone (random name,
    mode 0700, created by mkdir, which fails on anything planted there and never follows a
    link), and the file in it is created with O_EXCL | O_NOFOLLOW; os.replace then renames
    it onto `target`, replacing a link there rather than following it."""
    import tempfile

    target = pathlib.Path(target)
    if target.is_symlink():
        raise OutputError(f"{target}: is a symbolic link; planquad writes its outputs as files of its own")
    if target.exists() and not target.is_file():
        raise OutputError(f"{target}: exists and is not a regular file")
    try:
        private = pathlib.Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".partial",
                                                dir=target.parent))
    except OSError as error:
        raise OutputError(f"{target}: cannot write in {target.parent} ({error.strerror})") from None
    partial = private / target.name
    try:
        try:
            os.close(os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o666))   # umask's mode
            yield partial
            os.replace(partial, target)
        except OSError as error:     # disk full, RLIMIT_FSIZE, I/O error: one line, never a traceback
            from planquad.errors import WriteFailed

            raise WriteFailed(f"{target}: cannot write it ({error.strerror or error}); a file "
                              f"already there is left as it was") from None
    finally:
        partial.unlink(missing_ok=True)
        with contextlib.suppress(OSError):      # left as it is if anything else was put there
            private.rmdir()


def made_folder(folder: pathlib.Path, *, own: bool = False) -> pathlib.Path:
    """`folder` (and its parents) made if missing; OutputError in one line where it cannot be (a
    file or a dangling link in its place or on its way, /dev/null/x, no permission), so that a
    command refuses it before its work rather than failing with a traceback after it. own: a
    folder planquad names inside the user's (a sweep's logs/, a comparison's figures/): never a
    link, which someone who prepared the folder could have pointed anywhere."""
    folder = pathlib.Path(folder)
    if own and folder.is_symlink():
        raise OutputError(f"{folder}: is a symbolic link; planquad writes into a folder of its own there "
                          f"(remove the link, or -o another folder)")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OutputError(f"{folder}: cannot make the output folder ({error.strerror or error}); "
                          f"pass -o a folder that is, or can be, made") from None
    return folder
