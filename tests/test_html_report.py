"""The self-contained HTML report (issue 12, item 3), loaded in a real headless browser:
Debian's chromium (`.ci/run` installs it; the browser checks skip where it is absent)."""
import json
import re
import shutil
import subprocess

import matplotlib.image
import pytest

from flight_fixtures import small_study
from flighttest.cli import main

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--allow-file-access-from-files"]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("html")
    flights = small_study(folder)
    assert main(["report", *map(str, flights), "--out", str(folder / "report"), "--html", "--seed-reference"]) == 0
    return folder / "report" / "report.html"


def test_the_page_carries_everything_in_itself(report):
    page = report.read_text()
    pngs = sorted(p.name for p in report.parent.glob("*.png"))
    assert pngs and page.count('src="data:image/png;base64,') == len(pngs)
    assert all(name in page for name in pngs)
    assert "Table 5.3 comparison" in page and "min clearance to trees" in page
    assert re.search(r"<td>A</td><td>none</td>", page)              # per-target DRI rows
    assert "tree-1" not in page or "COLLISION" not in page
    assert not re.search(r'(src|href)="(?!data:)[^"#]+"', page)      # no file or URL beside it is needed


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (.ci/run installs it)")
def test_the_page_renders_in_chromium_with_every_plot_decoded_and_no_console_error(report, tmp_path):
    url = report.resolve().as_uri()
    dom = subprocess.run([CHROMIUM, *FLAGS, "--dump-dom", url], capture_output=True, text=True, timeout=120)
    n = page_pngs = report.read_text().count('src="data:image/png;base64,')
    assert f"<title>plots {n}/{page_pngs}</title>" in dom.stdout          # every picture decoded by the browser
    shot = tmp_path / "page.png"
    run = subprocess.run([CHROMIUM, *FLAGS, "--enable-logging=stderr", "--v=0", "--window-size=1400,2200",
                          f"--screenshot={shot}", url], capture_output=True, text=True, timeout=120)
    console = [line for line in run.stderr.splitlines() if "CONSOLE" in line or "Uncaught" in line]
    assert not console, console
    image = matplotlib.image.imread(shot)
    assert image.shape[:2] == (2200, 1400) and image[..., :3].std() > 0.05   # drawn, not a blank page


def test_scenario_runs_write_the_page_with_their_verdicts(tmp_path):
    from scenarios.registry import find_scenario
    from scenarios.runner import run_scenario
    import asyncio
    result = asyncio.run(run_scenario(find_scenario("smoke"), out=tmp_path, progress=False))
    page = (result.run_dir / "report.html").read_text()
    assert "Verdicts" in page and ("PASS" if result.passed else "FAIL") in page
    assert json.loads((result.run_dir / "run.json").read_text())["files"]["report.html"].endswith("report.html")
