"""Adversarial fuzz kinds of issue 23: not a bad input file but a bad moment or place — a
stop signal at a random moment, a disk that fills, a special file where a file should
be, two writers of one output. Each seeded case runs real `flighttest` processes, each
in a session of its own (a signal goes to its whole process group, as from a terminal),
and is judged by the same contract as the input kinds (fuzz_inputs.Result: exit 0, 1 or
2, or 128 + N for a signal; never a traceback, never a hang) plus its own "nothing lost"
check: a recording left behind reads back, no half-written output stays, and of two
writers of one output the second is refused naming the first's pid.

`ADVERSARIAL[kind](seed, workdir)` -> fuzz_inputs.Result. `workdir` holds a flyable
mission (`m.plan`) and its recording (`m.mcap`), made once by `prepare`.
"""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fuzz_inputs import Case, Result

FLY = ("fly", "{work}/m.plan", "--speedup", "30", "--gcs", "none")
COMMANDS = {   # a command and where it writes ({out})
    "plan": ("plan", "--generate", "montecarlo:3", "--algorithm", "vwsga+", "--alpha", "46", "--z-min", "25",
             "--z-max", "40", "--out", "{out}/p.plan"),
    "fly": (*FLY, "--out", "{out}/f.mcap"),
    "report": ("report", "{work}/m.mcap", "--out", "{out}/rep"),
    "review": ("review", "{work}/m.mcap", "--save", "{out}/r.rrd"),
    "repair": ("repair", "{work}/m.mcap", "--out", "{out}/k.mcap"),
    "show": ("show", "{work}/m.plan", "--save", "{out}/s.rrd"),
    "extract": ("extract", "{work}/m.mcap", "--out", "{out}/x"),
    "convert": ("convert", "{work}/m.mcap", "--out", "{out}/c.mcap"),
    "calibrate": ("calibrate", "{work}/m.mcap", "--out", "{out}/p.toml"),
}


def prepare(workdir: Path) -> Path:
    """A small mission and its recording in `workdir` (the cases read them)."""
    workdir.mkdir(parents=True, exist_ok=True)
    if not (workdir / "m.mcap").exists():
        _cli("plan", "--generate", "montecarlo:7", "--algorithm", "lawn70", "--alpha", "46", "--z-min", "25",
             "--z-max", "40", "--out", workdir / "m.plan", check=True)
        _cli(*_fill(FLY, workdir, workdir), "--out", workdir / "m.mcap", check=True)
    return workdir


def _cli(*args, check=False, timeout=600, cwd=None):
    return subprocess.run([sys.executable, "-m", "flighttest.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, check=check, cwd=cwd, errors="replace")


def _fill(argv, work: Path, out: Path) -> list[str]:
    return [a.replace("{work}", str(work)).replace("{out}", str(out)) for a in argv]


def _start(argv, cwd):
    """A command in a session of its own, as a terminal starts one: its process group is
    the command with every process it starts (figure workers, pool workers, a SITL)."""
    return subprocess.Popen([sys.executable, "-m", "flighttest.cli", *argv], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, errors="replace", start_new_session=True)


def _partials(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.endswith(".partial")]


def _recordings_read_back(folder: Path) -> str:
    """"" when every MCAP under `folder` reads back (a flight's, however it ended)."""
    from logs.errors import LogError
    from logs.flightlog import read_flight

    for path in folder.rglob("*.mcap"):
        try:
            read_flight(path)
        except LogError as exc:
            if "no flight recorded" not in str(exc):   # stopped before any autopilot answered: said so
                return f"{path.name} does not read back: {exc}"
    return ""


def _judge(case: Case, code: int | None, stderr: str, lost: str = "") -> Result:
    return Result(case, code if not lost else 3, stderr + (f"\nLOST: {lost}" if lost else ""))


def signal_case(seed: int, work: Path) -> Result:
    """A command stopped by SIGINT, SIGTERM or SIGHUP after a random 0.05-4 s, sent to its
    whole process group as a terminal's Ctrl-C or a closed terminal sends it (a worker
    process that reports the signal as well as the command is a traceback too many)."""
    rng = random.Random(seed)
    name = rng.choice(sorted(COMMANDS))
    sig = rng.choice((signal.SIGINT, signal.SIGTERM, signal.SIGHUP))
    delay = rng.uniform(0.05, 4.0)
    case = Case("signal", seed, tuple(COMMANDS[name]), what=f"{name}, {sig.name} after {delay:.2f} s")
    with tempfile.TemporaryDirectory() as out:
        proc = _start(_fill(COMMANDS[name], work, Path(out)), cwd=out)
        time.sleep(delay)
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:   # it had already ended
            pass
        try:
            _, err = proc.communicate(timeout=300)
        except subprocess.TimeoutExpired:
            proc.kill()
            return Result(case, None, "did not end within 300 s of the signal")
        code = proc.returncode
        # 128 + N said by us; -N before our code ran; 0 or 1 where it had already finished
        ok = code in (0, 1, 128 + sig, -sig)
        lost = "" if ok else f"exit {code} after {sig.name}"
        lost = lost or _recordings_read_back(Path(out)) or ("; ".join(map(str, _partials(Path(out)))))
        return _judge(case, 0 if ok and code != 1 else code, err, lost)


def full_disk_case(seed: int, work: Path) -> Result:
    """A command writing onto a 200 KB tmpfs filled to a random level (skipped where no
    tmpfs can be mounted: the case counts as clean, said in its stderr)."""
    rng = random.Random(seed)
    name = rng.choice(sorted(COMMANDS))
    free_kib = rng.choice((0, 1, 8, 40, 120, 200))
    case = Case("full disk", seed, tuple(COMMANDS[name]), what=f"{name}, {free_kib} KiB free")
    with tempfile.TemporaryDirectory() as root:
        disk = Path(root) / "small"
        disk.mkdir()
        if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=200k", "tmpfs", str(disk)],
                          capture_output=True).returncode != 0:
            return Result(case, 0, "skipped: cannot mount a tmpfs here")
        try:
            with open(disk / "fill", "wb") as f:
                try:
                    f.write(b"\0" * (200 - free_kib) * 1024)
                except OSError:
                    pass
            done = _cli(*_fill(COMMANDS[name], work, disk), cwd=root, timeout=600)
            lost = "; ".join(map(str, _partials(disk)))
            if done.returncode == 2:   # refused: nothing of it may stay
                left = [p.name for p in disk.iterdir() if p.name != "fill"]
                lost = lost or (f"left {left} after refusing" if left and name != "fly" else "")
            lost = lost or _recordings_read_back(disk)
            return _judge(case, done.returncode, done.stderr, lost)
        finally:
            _unmount(disk)


def _unmount(disk: Path) -> None:
    """Unmount the small disk; a process of the command may take a moment more to let go
    of a file on it (then busy), and at worst it goes when that process does (lazily)."""
    for _ in range(50):
        if subprocess.run(["umount", str(disk)], capture_output=True).returncode == 0:
            return
        time.sleep(0.1)
    subprocess.run(["umount", "-l", str(disk)], check=False)


def special_file_case(seed: int, work: Path) -> Result:
    """A FIFO, /dev/zero, /dev/full, a directory or an empty file where a command reads
    or writes: refused (exit 2) or written (/dev/null), never a hang."""
    rng = random.Random(seed)
    with tempfile.TemporaryDirectory() as out:
        fifo = Path(out) / "pipe"
        os.mkfifo(fifo)
        empty = Path(out) / "empty.mcap"
        empty.write_bytes(b"")
        special = rng.choice((str(fifo), "/dev/zero", "/dev/full", "/dev/null", out, str(empty)))
        reads = {"report": ("report", "{x}", "--out", "{out}/rep"), "fly": ("fly", "{x}", "--gcs", "none"),
                 "review": ("review", "{x}", "--save", "{out}/r.rrd"), "show": ("show", "{x}", "--save", "{out}/s.rrd")}
        writes = {"fly": (*FLY, "--out", "{x}"), "review": ("review", "{work}/m.mcap", "--save", "{x}"),
                  "repair": ("repair", "{work}/m.mcap", "--out", "{x}"), "plan": (*COMMANDS["plan"][:-1], "{x}")}
        side, table = rng.choice((("reads", reads), ("writes", writes)))
        name = rng.choice(sorted(table))
        argv = [a.replace("{x}", special) for a in _fill(table[name], work, Path(out))]
        case = Case("special file", seed, tuple(argv), what=f"{name} {side} {special}")
        try:
            done = _cli(*argv, cwd=out, timeout=120)
        except subprocess.TimeoutExpired:
            return Result(case, None, f"hung on {special}")
        # a device stays a device (a rename over /dev/null once left a regular file there),
        # and nothing is left beside it (fly once left /dev/null.sim.log)
        lost = "" if not special.startswith("/dev/") or Path(special).is_char_device() else \
            f"{special} is no longer a device"
        if special.startswith("/dev/"):
            lost = lost or "; ".join(str(p) for p in Path("/dev").glob(Path(special).name + ".*"))
        return _judge(case, done.returncode, done.stderr, lost)


def _claim_held_by(lock: Path, pid: int) -> bool:
    try:
        return json.loads(lock.read_text() or "null")["pid"] == pid
    except (OSError, ValueError, TypeError, KeyError):
        return False


def second_while_first_holds(argv, cwd, lock: Path, *, freeze: bool = True, tries: int = 3):
    """Start `argv`; the moment it holds its claim (its lock file names its pid), freeze
    it (SIGSTOP) unless told not to (a flight is long enough, and a frozen autopilot
    link would fail it), run `argv` a second time to its end, then let the first go on.
    (first: Popen, its stderr, second: CompletedProcess), or None when the first ended
    each time before it was caught holding its output."""
    for _ in range(tries):
        first = _start(argv, cwd=cwd)
        caught = False
        while first.poll() is None and not caught:
            if _claim_held_by(lock, first.pid):
                if freeze:
                    first.send_signal(signal.SIGSTOP)
                    caught = _claim_held_by(lock, first.pid)   # still held, now that it cannot let go
                    if not caught:
                        first.send_signal(signal.SIGCONT)
                else:
                    caught = True
            time.sleep(0.002)
        if not caught:
            first.communicate(timeout=600)
            continue
        try:
            second = subprocess.run([sys.executable, "-m", "flighttest.cli", *argv], cwd=cwd, capture_output=True,
                                    text=True, timeout=600, errors="replace")
        finally:
            if freeze:
                first.send_signal(signal.SIGCONT)
        _, err = first.communicate(timeout=600)
        return first, err, second
    return None


def concurrent_case(seed: int, work: Path) -> Result:
    """Two commands writing the same output at once: the second, started while the first
    holds its output (frozen there for the moment, unless it flies), is refused with
    exit 2 naming the first's pid; the first writes one whole result."""
    from planner.outfile import lock_path

    rng = random.Random(seed)
    name = rng.choice(sorted(COMMANDS))
    case = Case("concurrent", seed, tuple(COMMANDS[name]), what=f"two {name} at once")
    with tempfile.TemporaryDirectory() as out:
        argv = _fill(COMMANDS[name], work, Path(out))
        target = Path(argv[argv.index("--save" if "--save" in argv else "--out") + 1])
        try:
            ran = second_while_first_holds(argv, out, lock_path(target), freeze=name != "fly")
        except subprocess.TimeoutExpired:
            return Result(case, None, "hung")
        if ran is None:
            return Result(case, 3, f"LOST: the first {name} was never caught holding {target.name}")
        first, err1, second = ran
        lost = _recordings_read_back(Path(out)) or "; ".join(map(str, _partials(Path(out))))
        if second.returncode != 2 or f"(pid {first.pid}," not in second.stderr:
            lost = lost or f"the second {name} ended {second.returncode} without naming pid {first.pid}"
        elif first.returncode != 0:
            lost = lost or f"the first {name} ended {first.returncode}"
        elif not target.exists() or lock_path(target).exists():
            lost = lost or f"{target.name} missing, or its claim left behind"
        return _judge(case, max(first.returncode, second.returncode), err1 + second.stderr, lost)


ADVERSARIAL = {"signal": signal_case, "full disk": full_disk_case, "special file": special_file_case,
               "concurrent": concurrent_case}
