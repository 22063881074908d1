"""One writer per output file. Two `fly --out o.mcap` at once both flew and both said
"completed", and o.mcap held only the second flight: the first to claim a path now
holds it (an O_EXCL lock file beside it naming the process), the second is refused
before anything starts, naming the first. A claim left by a process that died is
taken over. The recording itself stays under its own name while it is written, so
that a flight killed mid-air leaves its file readable where the user looks for it."""
from __future__ import annotations

import contextlib
import json
import os
import time
from pathlib import Path
from typing import Iterator


class OutputTaken(ValueError):
    """The output is being written by another process."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:   # alive, another user's
        return True
    return True


@contextlib.contextmanager
def claimed(path: Path, option: str = "--out") -> Iterator[Path]:
    """Hold `path` for writing for the duration of the block (OutputTaken if another
    live process holds it)."""
    lock = path.with_name(path.name + ".lock")
    me = json.dumps({"pid": os.getpid(), "since": time.time()})
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                holder = json.loads(lock.read_text() or "{}")
            except (OSError, ValueError):
                holder = {}
            pid = holder.get("pid")
            if isinstance(pid, int) and _alive(pid) and pid != os.getpid():
                since = time.strftime("%H:%M:%S", time.localtime(holder.get("since", 0)))
                raise OutputTaken(f"{option} {path}: being written by another flighttest process (pid {pid}, "
                                  f"since {since}); give another {option}") from None
            with contextlib.suppress(FileNotFoundError):   # a dead holder's claim
                lock.unlink()
            continue
        with os.fdopen(fd, "w") as f:
            f.write(me)
        break
    else:
        raise OutputTaken(f"{option} {path}: another process keeps claiming it; give another {option}")
    try:
        yield path
    finally:
        with contextlib.suppress(FileNotFoundError):
            lock.unlink()
