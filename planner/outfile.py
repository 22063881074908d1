"""Writing an output: one writer at a time, and each file whole or not at all.

Two `fly --out o.mcap` at once both said "completed" and o.mcap held only the second
flight; two `repair --out k.mcap` wrote one temporary file between them. Every command
that writes an output first claims it (`claimed`): a lock file beside it, `NAME.lock`,
locked with flock and naming the holder's pid, so that a second writer is refused at
once (OutputTaken, exit 2) naming the first. The kernel drops a flock when its process
dies, so a claim left by a killed run never blocks the next one. A claim of a folder
covers the files in it, and a claim this process holds already is not taken again.

A file is written (`written`, `write_bytes`, `write_text`) to a temporary name of its
own in the same folder (the same file system, so that the rename is atomic), flushed to
the disk with fsync and renamed over the output: a reader, a crash or a full disk finds
the old file or the new one, never half of one.

A leaf of the planner: it imports nothing of it, and every package may use it.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import secrets
import stat
import time
from pathlib import Path
from typing import IO, Iterator

_HELD: dict[Path, int] = {}   # the outputs this process has claimed -> their lock's file descriptor


class OutputError(ValueError):
    """An output that cannot be written where it was asked for; the message names it."""


class OutputTaken(OutputError):
    """The output is being written by another process (named in the message)."""


def lock_path(path: str | Path) -> Path:
    """The lock file that claims `path`: NAME.lock beside it (shortened, with a hash of
    the name, where NAME.lock would be longer than a file name may be)."""
    path = Path(path)
    name = f"{path.name}.lock"
    if len(name.encode()) > 250:
        name = f"{path.name[:120]}-{hashlib.sha1(path.name.encode()).hexdigest()[:12]}.lock"
    return path.with_name(name)


@contextlib.contextmanager
def claimed(path: str | Path, option: str = "--out") -> Iterator[Path]:
    """Hold `path` (a file or a folder of files) for writing while the block runs;
    OutputTaken naming the holder if another live process holds it. A device (/dev/null)
    is not claimed: there is nothing in it to lose."""
    path = Path(path)
    key = Path(os.path.abspath(path))
    held = tuple(_HELD)   # a snapshot: another thread may be adding its own
    if any(key == h or h in key.parents for h in held) or _is_device(path):
        yield path
        return
    lock = lock_path(key)
    try:
        lock.parent.mkdir(parents=True, exist_ok=True)
        fd = _lock(lock, path, option)
    except OSError as exc:   # a read-only file system, a folder that cannot be: said of the output
        raise OutputError(f"{option} {path}: cannot write: {exc.strerror or exc}") from None
    _HELD[key] = fd
    try:
        yield path
    finally:
        del _HELD[key]
        with contextlib.suppress(OSError):   # unlinked while still locked: a waiter that opened it sees it gone
            os.unlink(lock)
        os.close(fd)


def _lock(lock: Path, path: Path, option: str) -> int:
    """`lock` created or opened and flocked; its file descriptor."""
    for _ in range(50):
        fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise OutputTaken(f"{option} {path}: being written by another flighttest process ({holder}); "
                              f"give another {option}") from None
        except BaseException:
            os.close(fd)
            raise
        try:
            current = os.stat(lock)
        except FileNotFoundError:
            current = None
        mine = os.fstat(fd)
        if current is None or (current.st_dev, current.st_ino) != (mine.st_dev, mine.st_ino):
            os.close(fd)   # the holder released and removed it between our open and flock: again
            continue
        try:   # who holds it, for the message a second writer gets (a full disk may refuse even this)
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps({"pid": os.getpid(), "since": time.time()}).encode(), 0)
        except OSError:
            pass
        return fd
    raise OutputTaken(f"{option} {path}: other processes keep claiming it; give another {option}")


def _holder(fd: int) -> str:
    """'pid N, since HH:MM:SS' of the lock open at `fd` (its holder writes it just after
    locking: read again for a moment while it is still empty)."""
    for _ in range(50):
        try:
            doc = json.loads(os.pread(fd, 4096, 0) or b"null")
        except (OSError, ValueError):
            doc = None
        if isinstance(doc, dict) and isinstance(doc.get("pid"), int):
            since = time.strftime("%H:%M:%S", time.localtime(doc.get("since", 0)))
            return f"pid {doc['pid']}, since {since}"
        time.sleep(0.01)
    return "pid unknown"


def _is_device(path: Path) -> bool:
    try:
        mode = path.stat().st_mode
    except OSError:
        return False
    return stat.S_ISCHR(mode) or stat.S_ISBLK(mode)


@contextlib.contextmanager
def written(path: str | Path, option: str = "--out", *, text: bool = False) -> Iterator[IO]:
    """A file to write `path` through (binary, or UTF-8 text with `text`), claimed: at a
    temporary name beside it while the block runs, then fsynced and renamed onto `path`;
    removed instead when the block raises. OutputError when `path` is a device or a FIFO
    (a rename would put a file where it was); an OSError of the file system (a folder
    in the way, a full disk) names `path`."""
    path = Path(path)
    with contextlib.suppress(FileNotFoundError):
        mode = path.stat().st_mode
        if stat.S_ISDIR(mode):   # as the rename onto it would say, but before anything is written
            raise IsADirectoryError(errno.EISDIR, "Is a directory", str(path))
        if not stat.S_ISREG(mode):
            raise OutputError(f"{option} {path}: is not a regular file (a device, FIFO or socket); give a file name")
    with claimed(path, option):
        temp = path.with_name(_temporary_name(path.name, os.getpid(), secrets.token_hex(4)))
        try:
            fd = os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o666)
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, str(path)) from None
        try:
            with os.fdopen(fd, "w" if text else "wb", **({"encoding": "utf-8", "newline": ""} if text else {})) as f:
                yield f
                f.flush()
                os.fsync(f.fileno())
            os.replace(temp, path)
        except BaseException as exc:
            with contextlib.suppress(OSError):
                os.unlink(temp)
            if isinstance(exc, OSError) and exc.filename is None:   # writing failed (a full disk): said of `path`
                raise OSError(exc.errno, exc.strerror, str(path)) from None
            raise
        _sync_folder(path.parent)


def _temporary_name(name: str, pid: int, token: str) -> str:
    """A name of its own for one write (two writers never share one) that fits a file
    system's 255 bytes and names the writing process."""
    return f".{name[:100]}.{pid}-{token}.partial"


def discard_partials(folder: str | Path, pid: int) -> None:
    """Remove the temporary files that process `pid` left in `folder` (it was killed
    while writing, before it could)."""
    for temp in Path(folder).glob(_temporary_name("*", pid, "*")):
        with contextlib.suppress(OSError):
            temp.unlink()


def _sync_folder(folder: Path) -> None:
    """The rename itself made durable (the folder's entry), where the file system allows."""
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:   # a file system that cannot sync a folder: the rename stands all the same
        pass
    finally:
        os.close(fd)


def write_bytes(path: str | Path, data: bytes, option: str = "--out") -> Path:
    with written(path, option) as f:
        f.write(data)
    return Path(path)


def write_text(path: str | Path, text: str, option: str = "--out") -> Path:
    with written(path, option, text=True) as f:
        f.write(text)
    return Path(path)


def save_figure(fig, path: str | Path, option: str = "--figure", **savefig) -> Path:
    """A matplotlib figure saved whole to `path`, in the format its suffix names."""
    with written(path, option) as f:
        fig.savefig(f, format=Path(path).suffix.lstrip(".").lower() or "png", **savefig)
    return Path(path)
