"""Which figures a report draws, and who draws them.

`figure_jobs` lists them (kind, FOV group, its flights, file) without matplotlib.
`FigurePool` draws them in forked worker processes: forked before the recordings are
read, each worker imports matplotlib (about half a second) while this process reads
and summarises, then draws its share of the figures, the workers on as many cores.
Drawn here instead (`draw_here`) where fork is unavailable or there is one figure.
"""
from __future__ import annotations

import multiprocessing
import os
import re
import signal
from pathlib import Path
from typing import Sequence

from planner.outfile import discard_partials

KINDS = ("altitude", "distance", "battery", "map")
WORKERS = 2


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "flights"


def figure_jobs(summaries: Sequence, out_dir: Path) -> list[tuple[str, str, list, Path]]:
    """(kind, group, flights, path) of every figure of every FOV group: altitude_46deg.png
    and so on per camera group; flights without a camera: altitude.png."""
    groups: dict[str, list] = {}
    for s in summaries:
        groups.setdefault(s.group, []).append(s)
    jobs = []
    for group, flights in groups.items():
        slug = "_" + _slug(flights[0].fov_key + "deg") if flights[0].camera is not None else ""
        jobs += [(kind, group, flights, Path(out_dir) / f"{kind}{slug}.png") for kind in KINDS]
    return jobs


def draw_here(jobs) -> dict[str, Path]:
    from .plots import draw_figure   # matplotlib: only once figures are drawn
    return {path.name: draw_figure(kind, group, flights, path) for kind, group, flights, path in jobs}


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _serve(conn, parents_ends) -> None:
    """A worker: import matplotlib at once, then draw each batch of jobs it is sent.

    Ctrl-C in a terminal reaches the whole process group, workers too: each printed a
    KeyboardInterrupt traceback beside the parent's one line. A worker ignores SIGINT
    (the parent ends it, saying so once) and dies silently of SIGTERM and SIGHUP, which
    it takes with their default action. The stop signals stay blocked, as the parent
    forked it, until this is set (a signal in between would still be the parent's)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
    for end in parents_ends:   # forked with them open: a parent killed outright would never be seen gone
        end.close()
    from . import plots  # noqa: F401  (the import is the point: it overlaps the parent's reading)
    while True:
        try:
            jobs = conn.recv()
        except EOFError:   # the parent is gone
            return
        if jobs is None:
            return
        try:
            answer = draw_here(jobs)
        except Exception as exc:   # told to the parent, which raises it
            answer = exc
        try:
            conn.send(answer)
        except OSError:   # the parent is gone, or ending without waiting for this answer
            return


class FigurePool:
    """`with FigurePool() as pool: ... pool.draw(jobs)`; workers end with the block."""

    def __init__(self, workers: int = WORKERS):
        self._workers: list[tuple[multiprocessing.Process, object]] = []
        self._folders: set[Path] = set()   # where the workers write
        if "fork" not in multiprocessing.get_all_start_methods() or (os.cpu_count() or 1) < 2:
            return
        context = multiprocessing.get_context("fork")
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)   # until each worker has its own (_serve)
        try:
            for _ in range(workers):
                mine, theirs = context.Pipe()
                parents_ends = [mine, *(conn for _, conn in self._workers)]
                process = context.Process(target=_serve, args=(theirs, parents_ends), daemon=True)
                process.start()
                theirs.close()
                self._workers.append((process, mine))
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)   # one that came meanwhile is taken now

    def draw(self, jobs) -> dict[str, Path]:
        """Draw `jobs` (figure_jobs) shared among the workers, or here; file name -> path."""
        if len(self._workers) < 2 or len(jobs) < 2:
            return draw_here(jobs)
        # The map is the slowest figure: dealt round so that each worker gets a mix.
        shares = [jobs[i::len(self._workers)] for i in range(len(self._workers))]
        self._folders |= {path.parent for *_, path in jobs}
        busy = [(conn, share) for (_, conn), share in zip(self._workers, shares) if share]
        for conn, share in busy:
            conn.send(share)
        # Every answer before any error is raised: the caller may take the folder away
        # again (a full disk), which must wait until no worker writes into it.
        answers = [conn.recv() for conn, _ in busy]
        for answer in answers:
            if isinstance(answer, Exception):
                raise answer
        paths = {name: path for answer in answers for name, path in answer.items()}
        return {path.name: paths[path.name] for *_, path in jobs}   # in job order

    def close(self) -> None:
        for process, conn in self._workers:
            try:
                conn.send(None)
            except OSError:
                pass
            conn.close()
            process.join(timeout=5)
            if process.is_alive():
                process.kill()
                process.join()
            if process.exitcode != 0:   # killed (SIGTERM, or above) perhaps mid-figure: no half of one stays
                for folder in self._folders:
                    discard_partials(folder, process.pid)
        self._workers = []

    def __enter__(self) -> "FigurePool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
