"""The README stays short and its links resolve; the documentation site builds with
`mkdocs build --strict` (no broken link or anchor, every page in the nav); the CLI
reference generated from flighttest.cli.build_parser() names every subcommand."""
from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
README_LIMIT = 15_000
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def _gen_cli():
    spec = importlib.util.spec_from_file_location("gen_cli", ROOT / "docs" / "gen_cli.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _relative_links(text: str) -> list[str]:
    links = []
    for target in LINK.findall(text):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue   # a URL (https:, mailto:) or an anchor on the page itself
        links.append(target)
    return links


def test_readme_is_short():
    size = len(README.read_text(encoding="utf-8"))
    assert size <= README_LIMIT, f"README.md has {size} characters, more than {README_LIMIT}: move detail into docs/"


def test_readme_relative_links_point_at_files():
    text = README.read_text(encoding="utf-8")
    links = _relative_links(text)
    assert links, "README.md links into docs/"
    missing = [link for link in links if not (ROOT / link.split("#", 1)[0]).exists()]
    assert not missing, f"README.md links to files that do not exist: {missing}"


def test_readme_anchors_exist():
    """README anchors on itself name one of its headings (GitHub's slugs)."""
    text = README.read_text(encoding="utf-8")
    slugs = {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-")
             for h in re.findall(r"^#+ (.+)$", text, flags=re.M)}
    anchors = [a[1:] for a in LINK.findall(text) if a.startswith("#")]
    assert all(a in slugs for a in anchors), f"README anchors without a heading: {set(anchors) - slugs}"


def test_cli_reference_names_every_subcommand():
    from flighttest.cli import build_parser

    gen = _gen_cli()
    page = gen.cli_markdown()
    names = [name for name, _, _ in gen.subcommands(build_parser())]
    assert len(names) >= 10, names
    for name in names:
        assert f"\n## {name}\n" in page, f"the CLI reference has no section for `flighttest {name}`"
        assert f"usage: flighttest {name}" in page, f"the CLI reference lacks the usage of `flighttest {name}`"


def test_cli_reference_lists_every_option():
    from flighttest.cli import build_parser

    gen = _gen_cli()
    page = gen.cli_markdown()
    for name, _, sub in gen.subcommands(build_parser()):
        section = page.split(f"\n## {name}\n", 1)[1].split("\n## ", 1)[0]
        for action in sub._actions:
            for option in action.option_strings:
                assert f"`{option}" in section or f", {option}" in section, \
                    f"the CLI reference of `flighttest {name}` does not list {option}"


def test_mkdocs_build_strict(tmp_path):
    pytest.importorskip("mkdocs", reason="mkdocs is not installed: pip install -e '.[docs]'")
    site = tmp_path / "site"
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"mkdocs build --strict failed:\n{done.stdout}\n{done.stderr}"
    cli = (site / "cli.html").read_text(encoding="utf-8")
    assert "flighttest plan" in cli and "flighttest fly" in cli
    assert not (ROOT / "docs" / "cli.md").exists(), "docs/cli.md is generated at build time: do not commit a copy"


def _recipe(text: str, heading: str) -> list[str]:
    """The `flighttest` lines of the first code block under `heading`."""
    block = text.split(heading, 1)[1].split("```\n", 2)[1]
    return [line.split("   #")[0].split("  #")[0].strip() for line in block.splitlines()
            if line.startswith("flighttest ")]


@pytest.mark.slow
@pytest.mark.parametrize("page, heading", [("README.md", "## A rehearsal by hand"),
                                           ("docs/lidar.md", "## A rehearsal on a LiDAR map")])
def test_a_rehearsal_recipe_plans_one_flight_within_the_battery(page, heading, tmp_path):
    """Pasted as written, a recipe's map and plan lines run, and the plan lands with the
    reserve: its `fly` line is one flight, so the plan must not need sorties (a default
    that changed under a recipe once made its flight end in the battery failsafe)."""
    from planner.maps.lidar.samples import sample_dir

    lines = [line for line in _recipe((ROOT / page).read_text(encoding="utf-8"), heading)
             if line.split()[1] in ("proxy", "plan")]
    assert any(line.split()[1] == "plan" for line in lines), f"{page}: no plan line under {heading!r}"
    shared = sample_dir()
    if any("../shared/" in line for line in lines):
        if shared is None:
            pytest.skip("the LiDAR samples are not beside the repository")
        lines = [line.replace("../shared/data/lidar/", f"{shared}/") for line in lines]
    for line in lines:
        args = line.split()[1:]
        done = subprocess.run([sys.executable, "-m", "flighttest.cli", *args], cwd=tmp_path,
                              capture_output=True, text=True, timeout=900)
        assert done.returncode == 0, f"{page}: `{line}` exited {done.returncode}:\n{done.stderr[-1500:]}"
        if args[0] == "plan":
            predicted = [row for row in done.stdout.splitlines() if row.startswith("predicted flight")]
            assert predicted and "above the" in predicted[0] and "sorties" not in predicted[0], \
                f"{page}: `{line}` is not one flight within the battery:\n{done.stdout[-1500:]}"
