"""Opening a recording or log for reading: only a regular file of a size this tool
reads. A device (`/dev/zero`) never ends and a FIFO blocks until a writer comes; both
were read into memory or waited on before anything said what they were."""
from __future__ import annotations

import stat
from pathlib import Path
from typing import BinaryIO

from .errors import LogError

MAX_LOG_BYTES = 4 << 30   # a recording of many hours; beyond it is not a flight this tool reads


def open_log(path: str | Path, *, max_bytes: int = MAX_LOG_BYTES) -> BinaryIO:
    """`path` opened for binary reading, or LogError naming what it is instead."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
        if stat.S_ISDIR(mode):
            raise LogError(f"{path}: is a directory, not a recording")
        if not stat.S_ISREG(mode):
            kind = "a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "a device"
            raise LogError(f"{path}: is {kind}, not a regular file; give a recording or log file")
        size = path.stat().st_size
        if size > max_bytes:
            raise LogError(f"{path}: {size / 2**30:.1f} GiB is larger than any recording this tool reads "
                           f"({max_bytes / 2**30:g} GiB)")
        return path.open("rb")
    except OSError as exc:
        raise LogError(f"{path}: cannot open ({exc.strerror or exc})") from None
