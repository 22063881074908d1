"""Issue 23.5: a full disk. A recording that cannot be written any more is a flight fault
(said at once, the vehicle brought home, what was written kept readable, exit 1); any
other output that does not fit is bad input (exit 2 naming the path) and leaves no partial
file behind. On a small tmpfs, where this machine lets us mount one."""
import subprocess
import sys
from pathlib import Path

import pytest

from logs.flightlog import read_flight


@pytest.fixture
def small_disk(tmp_path):
    where = tmp_path / "small"
    where.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=200k", "tmpfs", str(where)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.decode().strip()}")
    yield where
    subprocess.run(["umount", str(where)], check=False)


def fill(disk: Path, kib: int) -> None:
    with open(disk / "fill", "wb") as f:
        try:
            f.write(b"\0" * kib * 1024)
        except OSError:
            pass


def cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "flighttest.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    d = tmp_path_factory.mktemp("flown")
    assert cli("plan", "--generate", "montecarlo:7", "--algorithm", "vwsga+", "--alpha", "46", "--z-min", "25",
               "--z-max", "40", "--out", d / "m.plan", cwd=d).returncode == 0
    done = cli("fly", d / "m.plan", "--speedup", "30", "--gcs", "none", "--out", d / "m.mcap", cwd=d)
    assert done.returncode == 0, done.stderr
    return d


@pytest.mark.slow
def test_a_recording_that_fills_the_disk_brings_the_vehicle_home_and_stays_readable(small_disk, flown):
    done = cli("fly", flown / "m.plan", "--speedup", "30", "--gcs", "none", "--out", small_disk / "f.mcap", cwd=flown)
    assert done.returncode == 1, done.stderr
    text = " ".join(done.stdout.split())
    assert "recording stopped at t =" in text and "No space left on device" in text
    log = read_flight(small_disk / "f.mcap")   # what reached the disk reads back, flagged truncated
    assert len(log.channel("/vehicle/global_position")) > 50
    assert any("truncated" in w for w in log.warnings)
    assert not list(small_disk.glob(".*partial"))


@pytest.mark.slow
def test_other_outputs_onto_a_full_disk_are_refused_by_path_leaving_nothing(small_disk, flown):
    fill(small_disk, 200)
    before = set(small_disk.iterdir())
    for args, path in ((("review", flown / "m.mcap", "--save", small_disk / "r.rrd"), small_disk / "r.rrd"),
                       (("show", flown / "m.plan", "--save", small_disk / "p.rrd"), small_disk / "p.rrd"),
                       (("repair", flown / "m.mcap", "--out", small_disk / "k.mcap"), small_disk / "k.mcap"),
                       (("report", flown / "m.mcap", "--out", small_disk / "rep", "--html"), small_disk / "rep"),
                       (("extract", flown / "m.mcap", "--out", small_disk / "x"), small_disk / "x"),
                       (("convert", flown / "m.mcap", "--out", small_disk / "c.mcap"), small_disk / "c.mcap"),
                       (("calibrate", flown / "m.mcap", "--out", small_disk / "p.toml"), small_disk / "p.toml"),
                       (("fly", flown / "m.plan", "--gcs", "none", "--out", small_disk / "g.mcap"), small_disk / "g.mcap")):
        done = cli(*args, cwd=flown)
        assert done.returncode == 2, (args[0], done.stderr)
        assert str(path) in done.stderr and "No space left on device" in done.stderr, (args[0], done.stderr)
        assert "Traceback" not in done.stderr and "internal error" not in done.stderr
        assert set(small_disk.iterdir()) == before, (args[0], sorted(small_disk.iterdir()))


@pytest.mark.slow
def test_run_onto_a_full_disk_ends_naming_its_run_folder(small_disk):
    """A scenario run whose folder fills: the flight's recording stops (a flight fault),
    and the run ends with exit 2 naming the run folder it could not finish, not exit 3."""
    fill(small_disk, 160)
    done = cli("run", "smoke", "--out", small_disk, cwd=small_disk.parent)
    assert done.returncode == 2, done.stderr
    folders = [p for p in small_disk.iterdir() if p.is_dir()]
    assert len(folders) == 1 and folders[0].name.startswith("smoke-")
    line = done.stderr.strip().splitlines()[-1]
    assert str(folders[0]) in line and "No space left on device" in line, done.stderr
    assert "Traceback" not in done.stderr and "internal error" not in done.stderr
