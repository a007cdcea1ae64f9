"""The one atomic writer: logs, figures, tables and JSON are written to a short temporary name
next to the target and renamed into place, so a file is there completely or not at all.

`all_or_none()` extends that to a set of files (a log and its figures, `compare`'s figures and
table): inside it every file is staged under its temporary name and renamed into place only when
the block ends cleanly; an exception or a signal leaves every target as it was.

A writer holds an exclusive `flock` on its temporary file for as long as the file exists under
that name; the lock dies with the process (SIGKILL included), so the next writer to the directory
can tell a killed writer's leftover from a file still being written, and removes it.

Symbolic links are written through: the file the link points to is replaced, the link stays.

The one bounded reader, `read_input`: an input file is read whole only if it is a regular file
no larger than a stated cap, so a device (/dev/zero), a pipe or a huge file is refused in one line
before it fills the memory.
"""

from __future__ import annotations

import contextlib
import contextvars
import errno
import fcntl
import os
import pathlib
import re
import secrets
import stat
import time

from rrnn.errors import RrnnError

#: Temporary files of ours: `.rrnn-<8 hex>.tmp`. Short and independent of the target's name, so
#: a legal target name never makes the temporary one exceed NAME_MAX.
TEMP_NAME = re.compile(r"\.rrnn-[0-9a-f]{8}\.tmp")
#: A temporary file of ours that no live writer holds locked and that was not touched for this
#: long (s) is a leftover of a killed writer and is removed on the next write to its directory.
#: The delay covers the instant between a writer creating its temporary and locking it.
STALE_TEMP_AGE_S = 2.0
#: Names longer than this many characters are shortened in messages (the start and the end kept).
_SHOWN_NAME_CHARS = 160


def shown(path) -> str:
    """`path` quoted for a one-line message; very long names shortened, with their length."""
    text = str(path)
    if len(text) <= _SHOWN_NAME_CHARS:
        return repr(text)
    return repr(f"{text[:100]}…{text[-20:]}") + f" ({len(text)} characters)"


def _name_too_long(target: pathlib.Path, directory: pathlib.Path, what: str):
    """An RrnnError if target's last component exceeds the directory's NAME_MAX, else None."""
    try:
        limit = os.pathconf(directory, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    size = len(os.fsencode(target.name))
    if size > limit:
        return RrnnError(
            f"cannot write {what} {shown(target)}: its name is {size} bytes long, "
            f"above the file system's limit of {limit} bytes (NAME_MAX)"
        )
    return None


def _resolve_link(target: pathlib.Path) -> pathlib.Path:
    """The file a symbolic link at `target` points to (followed to the end); `target` itself if
    it is not a link."""
    if not os.path.islink(target):
        return target
    return pathlib.Path(os.path.realpath(target))


def check_target(target, what: str = "file") -> pathlib.Path:
    """A regular file may be created or replaced at `target`; else RrnnError saying why.

    Returns the path that will be written: `target`, or for a symbolic link the file it points
    to (written through, the link left in place)."""
    given = pathlib.Path(target)
    try:
        target = _resolve_link(given)
        link = f" (the target of the symbolic link {shown(given)})" if target != given else ""
        directory = target.parent
        if directory.exists() and not directory.is_dir():
            raise RrnnError(
                f"cannot write {what} {shown(target)}{link}: {shown(directory)} is not a directory"
            )
        if not directory.is_dir():
            raise RrnnError(
                f"cannot write {what} {shown(target)}{link}: directory "
                f"{shown(directory)} does not exist"
            )
        if not os.access(directory, os.W_OK | os.X_OK):
            raise RrnnError(
                f"cannot write {what} {shown(target)}{link}: directory "
                f"{shown(directory)} is not writable"
            )
        too_long = _name_too_long(target, directory, what)
        if too_long is not None:
            raise too_long
        _probe(directory, f"cannot write {what} {shown(target)}{link}")
        if target.is_dir():
            raise RrnnError(f"cannot write {what} {shown(target)}{link}: it is a directory")
        if os.path.lexists(target) and not target.is_file():
            # Renaming into place would replace a device such as /dev/null or a pipe with a file.
            raise RrnnError(
                f"cannot write {what} {shown(target)}{link}: it exists and is not a "
                "regular file (a device, pipe or socket); give a file name"
            )
    except OSError as exc:  # e.g. a directory component longer than NAME_MAX, a symlink loop
        raise RrnnError(f"cannot write {what} {shown(given)}: {exc.strerror or exc}") from None
    return target


def _probe(directory: pathlib.Path, message: str) -> None:
    """Create and remove a temporary file in `directory`: what os.access cannot tell (a
    read-only file system, a kernel file system, root's mode-bit override) shows here, before
    any work is done rather than after it."""
    tmp = directory / f".rrnn-{secrets.token_hex(4)}.tmp"
    ours = True
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        os.close(fd)
    except FileExistsError:
        ours = False
        return
    except OSError as exc:
        raise RrnnError(f"{message}: {exc.strerror or exc}") from None
    finally:
        # Removed even when a signal's exception (SIGTERM, Ctrl-C) lands right after the
        # create: the probe left behind a temporary under the name a writer's temporaries use.
        if ours:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def check_directory(directory, what: str = "output") -> pathlib.Path:
    """`directory` exists and is writable; else RrnnError saying why."""
    directory = pathlib.Path(directory)
    try:
        if not directory.is_dir():
            raise RrnnError(
                f"{what} directory {shown(directory)} does not exist or is not a directory"
            )
        if not os.access(directory, os.W_OK | os.X_OK):
            raise RrnnError(f"{what} directory {shown(directory)} is not writable")
        _probe(directory, f"{what} directory {shown(directory)} is not writable")
    except OSError as exc:
        raise RrnnError(f"{what} directory {shown(directory)}: {exc.strerror or exc}") from None
    return directory


def _locked_by_a_live_writer(path: str) -> bool:
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    except OSError:
        return True  # cannot tell: leave it
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return False
    except OSError:
        return True
    finally:
        os.close(fd)  # releases the probe's lock, if it got one


def remove_stale_temps(directory) -> list:
    """Remove the temporary files of killed writers (our naming, no lock, untouched for
    STALE_TEMP_AGE_S) from `directory`; returns the names removed."""
    now = time.time()
    removed = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for entry in entries:
        if not TEMP_NAME.fullmatch(entry.name):
            continue
        try:
            if (
                entry.is_file(follow_symlinks=False)
                and now - entry.stat(follow_symlinks=False).st_mtime > STALE_TEMP_AGE_S
                and not _locked_by_a_live_writer(entry.path)
            ):
                os.unlink(entry.path)
                removed.append(entry.name)
        except OSError:
            pass  # gone already, or not ours to remove: the write goes on
    return removed


def _create_temp(directory: pathlib.Path, what: str, target: pathlib.Path, on_name):
    """A new locked temporary file in `directory`: (path, fd). `on_name(path)` is called before
    the file is created, so a signal at any point finds the name in the caller's clean-up."""
    for _ in range(16):
        tmp = directory / f".rrnn-{secrets.token_hex(4)}.tmp"
        on_name(tmp)
        try:
            fd = os.open(tmp, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        except OSError as exc:
            raise RrnnError(f"cannot write {what} {shown(target)}: {exc.strerror}") from None
        fcntl.flock(fd, fcntl.LOCK_EX)
        return tmp, fd
    raise RrnnError(f"cannot write {what} {shown(target)}: no free temporary name")


class _Transaction:
    """Files staged by atomic_output inside all_or_none(), renamed into place together."""

    def __init__(self):
        self.staged = {}  # target -> (temporary path, locked fd)
        self.names = []  # every temporary name this transaction created or may have created

    def stage(self, target: pathlib.Path, tmp: pathlib.Path, fd: int) -> None:
        previous = self.staged.pop(target, None)
        if previous is not None:  # the same file written twice: the last one counts
            _discard(*previous)
        self.staged[target] = (tmp, fd)

    def commit(self) -> None:
        # Phase 1: every file to be replaced stays reachable under a locked temporary name, so
        # a failure or a signal in phase 2 can put it back. Nothing is replaced yet.
        backups = {}  # target -> (backup path, locked fd)
        try:
            for target in self.staged:
                if os.path.lexists(target):
                    backups[target] = _backup(target, self.names)
            done = []
            try:
                for target, (tmp, _) in self.staged.items():
                    os.replace(tmp, target)
                    done.append(target)
            except BaseException:
                for target in reversed(done):
                    with contextlib.suppress(OSError):
                        if target in backups:
                            os.replace(backups[target][0], target)
                        else:
                            os.unlink(target)
                raise
        finally:
            for path, fd in backups.values():
                with contextlib.suppress(OSError):
                    os.unlink(path)
                with contextlib.suppress(OSError):
                    os.close(fd)
        for _, fd in self.staged.values():
            os.close(fd)
        self.staged.clear()

    def rollback(self) -> None:
        for tmp, fd in self.staged.values():
            _discard(tmp, fd)
        self.staged.clear()
        for name in self.names:
            with contextlib.suppress(OSError):
                os.unlink(name)


def _backup(target: pathlib.Path, names: list):
    """(path, locked fd) of a temporary name holding target's current content: a hard link, or
    a copy where the file system has none."""
    old = os.open(target, os.O_RDONLY)
    try:
        # Locked before the link exists: the link shares the inode, and so the lock, and a
        # cleaner must never see it unlocked (it carries the old file's modification time).
        fcntl.flock(old, fcntl.LOCK_EX)
        for _ in range(16):
            backup = target.parent / f".rrnn-{secrets.token_hex(4)}.tmp"
            names.append(backup)
            try:
                os.link(target, backup)
                return backup, old
            except FileExistsError:
                continue
            except OSError:
                fd = os.open(backup, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o666)
                fcntl.flock(fd, fcntl.LOCK_EX)
                with open(old, "rb", closefd=False) as src, open(fd, "wb", closefd=False) as dst:
                    while chunk := src.read(1 << 20):
                        dst.write(chunk)
                os.close(old)
                return backup, fd
        raise RrnnError(f"cannot replace {shown(target)}: no free temporary name")
    except BaseException:
        with contextlib.suppress(OSError):
            os.close(old)
        raise


def _discard(tmp: pathlib.Path, fd: int) -> None:
    with contextlib.suppress(OSError):
        os.unlink(tmp)
    with contextlib.suppress(OSError):
        os.close(fd)


_TRANSACTION = contextvars.ContextVar("rrnn_files_transaction", default=None)


@contextlib.contextmanager
def all_or_none():
    """Every file written through atomic_output inside the block is renamed into place when the
    block ends cleanly, all of them; on an exception (KeyboardInterrupt, SystemExit from a
    SIGTERM handler included) none is, and the targets are as before. Nested blocks join the
    outermost one."""
    if _TRANSACTION.get() is not None:
        yield
        return
    tx = _Transaction()
    token = _TRANSACTION.set(tx)
    try:
        yield
        _TRANSACTION.reset(token)
        token = None
        tx.commit()
    except BaseException:
        tx.rollback()
        raise
    finally:
        if token is not None:
            _TRANSACTION.reset(token)


@contextlib.contextmanager
def atomic_output(target, what: str = "file"):
    """Yields a binary stream; on a clean exit it is flushed, synced and renamed to `target` (or
    staged, inside all_or_none()); on any exception (KeyboardInterrupt included) the temporary
    file is removed."""
    target = check_target(target, what)
    remove_stale_temps(target.parent)
    tx = _TRANSACTION.get()
    names = []
    fd = None
    try:
        tmp, fd = _create_temp(target.parent, what, target, names.append)
        stream = os.fdopen(os.dup(fd), "w+b")
        try:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        finally:
            stream.close()
        if tx is not None:
            tx.stage(target, tmp, fd)
            fd = None  # the transaction owns it now
        else:
            os.replace(tmp, target)
    except OSError as exc:
        _cleanup(names, fd)
        if exc.errno in (
            errno.ENOSPC,
            errno.EDQUOT,
            errno.EROFS,
            errno.EACCES,
            errno.EPERM,
            errno.EIO,
            errno.ENAMETOOLONG,
            errno.EFBIG,
        ):
            raise RrnnError(f"cannot write {what} {shown(target)}: {exc.strerror}") from None
        raise
    except BaseException:
        _cleanup(names, fd)
        raise
    else:
        if fd is not None:
            os.close(fd)


def _cleanup(names: list, fd) -> None:
    for name in names:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(name)
    if fd is not None:
        with contextlib.suppress(OSError):
            os.close(fd)


def write_text(target, text: str, what: str = "file") -> pathlib.Path:
    with atomic_output(target, what) as stream:
        stream.write(text.encode("utf-8"))
    return pathlib.Path(target)


def _size_text(n: int) -> str:
    for unit, scale in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= scale:
            return f"{n / scale:.4g} {unit}"
    return f"{n} bytes"


#: Caps (bytes) on the input files read whole into memory. A limits file for 9 orders of 7 joints
#: is under 2 KiB and a waypoints row under 100 bytes, so these leave a margin of 1000x and more.
MAX_LIMITS_FILE_BYTES = 1 << 20
MAX_WAYPOINTS_FILE_BYTES = 16 << 20
#: A log is decoded from memory whole: the cap stops a file no run writes before it fills the
#: memory, not a long run's log.
MAX_LOG_BYTES = 16 << 30


def _check_stat(info: os.stat_result, where: str, what: str, max_bytes: int, error) -> None:
    if stat.S_ISDIR(info.st_mode):
        raise error(f"{where}: {what} is a directory")
    if not stat.S_ISREG(info.st_mode):
        raise error(
            f"{where}: {what} is not a regular file (a device, pipe or socket, whose "
            "size is unknown and may be endless); give a file"
        )
    if info.st_size > max_bytes:
        raise error(
            f"{where}: {what} is {_size_text(info.st_size)} ({info.st_size} bytes), "
            f"above the limit of {_size_text(max_bytes)} ({max_bytes} bytes) for a {what}"
        )


def check_input(path, what: str, max_bytes: int, error=RrnnError, where=None) -> None:
    """Refuses (raises `error`) an input file that is not a regular file (a device, a pipe) or
    is larger than `max_bytes`, before the caller reads it whole; a file that does not exist,
    cannot be examined or is a directory is left to the caller's own read to report."""
    try:
        info = os.stat(path)
    except OSError:
        return
    if not stat.S_ISDIR(info.st_mode):
        _check_stat(info, shown(path) if where is None else where, what, max_bytes, error)


def read_input(path, what: str, max_bytes: int, error=RrnnError, where=None) -> bytes:
    """The bytes of the input file `path`, read whole; `error` (an RrnnError class) naming the
    file (`where`, default its quoted name) and the reason if it is missing, a directory, not a
    regular file (a device such as /dev/zero, a pipe or a socket: their size is unknown, possibly
    endless) or larger than `max_bytes` (the cap is stated)."""
    where = shown(path) if where is None else where
    try:
        # O_NONBLOCK: opening a FIFO without a writer returns at once instead of waiting.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise error(f"{where}: {what} not found") from None
    except OSError as exc:
        raise error(f"{where}: cannot read {what}: {exc.strerror or exc}") from None
    try:
        _check_stat(os.fstat(fd), where, what, max_bytes, error)
        os.set_blocking(fd, True)
        chunks, total = [], 0
        # Read to the cap + 1 byte: a file that grows while it is read is caught too.
        while total <= max_bytes:
            chunk = os.read(fd, min(1 << 20, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        if total > max_bytes:
            raise error(
                f"{where}: {what} grew above the limit of {_size_text(max_bytes)} "
                f"({max_bytes} bytes) while it was read"
            )
        return b"".join(chunks)
    except OSError as exc:
        raise error(f"{where}: cannot read {what}: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
