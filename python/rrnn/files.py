"""The one atomic writer: logs, figures, tables and JSON are written to a short temporary name
next to the target and renamed into place, so a file is there completely or not at all."""

from __future__ import annotations

import contextlib
import os
import pathlib
import re
import secrets
import time

from rrnn.errors import RrnnError

#: Temporary files of ours: `.rrnn-<8 hex>.tmp`. Short, so a legal target name never makes the
#: temporary one exceed NAME_MAX.
TEMP_NAME = re.compile(r"\.rrnn-[0-9a-f]{8}\.tmp")
#: A temporary file this old (s) is left from a killed writer and is removed on the next write.
STALE_TEMP_AGE_S = 3600.0


def check_target(target, what: str = "file") -> pathlib.Path:
    """A regular file may be created or replaced at `target`; else RrnnError saying why."""
    target = pathlib.Path(target)
    directory = target.parent
    if directory.exists() and not directory.is_dir():
        raise RrnnError(f"cannot write {what} {str(target)!r}: {str(directory)!r} is not a "
                        "directory")
    if not directory.is_dir():
        raise RrnnError(f"cannot write {what} {str(target)!r}: directory {str(directory)!r} "
                        "does not exist")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise RrnnError(f"cannot write {what} {str(target)!r}: directory {str(directory)!r} "
                        "is not writable")
    if target.is_dir():
        raise RrnnError(f"cannot write {what} {str(target)!r}: it is a directory")
    if os.path.lexists(target) and not target.is_file():
        # Renaming into place would replace a device such as /dev/null or a pipe with a file.
        raise RrnnError(f"cannot write {what} {str(target)!r}: it exists and is not a regular "
                        "file (a device, pipe or socket); give a file name")
    return target


def check_directory(directory, what: str = "output") -> pathlib.Path:
    directory = pathlib.Path(directory)
    if not directory.is_dir():
        raise RrnnError(f"{what} directory {str(directory)!r} does not exist or is not a "
                        "directory")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise RrnnError(f"{what} directory {str(directory)!r} is not writable")
    return directory


def remove_stale_temps(directory) -> None:
    now = time.time()
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return
    for entry in entries:
        if not TEMP_NAME.fullmatch(entry.name):
            continue
        try:
            if (entry.is_file(follow_symlinks=False)
                    and now - entry.stat(follow_symlinks=False).st_mtime > STALE_TEMP_AGE_S):
                os.unlink(entry.path)
        except OSError:
            pass  # gone already, or not ours to remove: the write goes on


@contextlib.contextmanager
def atomic_output(target, what: str = "file"):
    """Yields a binary stream; on a clean exit it is flushed, synced and renamed to `target`; on
    any exception (KeyboardInterrupt included) the temporary file is removed."""
    target = check_target(target, what)
    remove_stale_temps(target.parent)
    tmp = None
    created = False
    try:
        # The temporary's name is known before it exists, so a signal arriving at any point
        # (even right after os.open) finds it in the clean-up below.
        for _ in range(16):
            tmp = target.parent / f".rrnn-{secrets.token_hex(4)}.tmp"
            try:
                fd = os.open(tmp, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o666)
                created = True
                break
            except FileExistsError:
                continue
            except OSError as exc:
                raise RrnnError(f"cannot write {what} {str(target)!r}: {exc.strerror}") from None
        else:
            raise RrnnError(f"cannot write {what} {str(target)!r}: no free temporary name")
        with os.fdopen(fd, "w+b") as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, target)
    except BaseException:
        if created or tmp is not None and os.path.lexists(tmp):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        raise


def write_text(target, text: str, what: str = "file") -> pathlib.Path:
    with atomic_output(target, what) as stream:
        stream.write(text.encode("utf-8"))
    return pathlib.Path(target)
