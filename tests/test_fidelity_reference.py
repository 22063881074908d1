"""Does the embedded simulator still fly like the real autopilot? Each reference
recording under tests/data/reference/<autopilot>/ is a flight our harness made on a real
SITL (see the README there); its attached mission is flown again on the embedded
simulator's matching profile and compared phase by phase (logs.fidelity): whole mission
time within 5 %, distance within 2 %, takeoff / waypoint legs / RTL / landing within 10 %."""
import json
from pathlib import Path

import pytest

from flighttest.cli import main

REFERENCE = Path(__file__).parent / "data" / "reference"
# The embedded profile that stands for each reference autopilot's airframe, and the
# persona the embedded simulator speaks as for it.
PROFILE = {"px4": "px4-sih-quadx", "ardupilot": "ardupilot-sitl-quad"}
PERSONA = {"px4": "px4", "ardupilot": "ardupilot"}
SPEEDUP = "40"
RECORDINGS = sorted(p for d in PROFILE for p in (REFERENCE / d).glob("*.mcap"))


def test_the_reference_set_is_there_and_documented():
    for autopilot in PROFILE:
        assert len(list((REFERENCE / autopilot).glob("*.mcap"))) >= 6, autopilot
    readme = (REFERENCE / "README.md").read_text()
    for path in RECORDINGS:
        assert path.name in readme, f"{path.name} is not described in {REFERENCE / 'README.md'}"
    assert sum(p.stat().st_size for p in REFERENCE.rglob("*.mcap")) < 15 * 2**20


@pytest.mark.slow
@pytest.mark.parametrize("recording", RECORDINGS, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_embedded_flies_the_reference_mission_like_the_autopilot(recording, tmp_path, capsys):
    out = tmp_path / "fidelity"
    autopilot = recording.parent.name
    code = main(["fidelity", str(recording), "--embedded", PROFILE[autopilot],
                 "--embedded-autopilot", PERSONA[autopilot], "--speedup", SPEEDUP, "--out", str(out), "--check"])
    report = json.loads((out / "fidelity.json").read_text())
    table = (out / "fidelity.txt").read_text()
    assert report["failures"] == [], table
    assert code == 0, capsys.readouterr().err
    phases = {row["name"]: row for row in report["phases"]}
    for name in ("takeoff", "waypoint legs", "landing", "whole mission"):
        assert phases[name]["ratio"] is not None, f"{name} not measured:\n{table}"
    candidate = report["candidate"]
    assert len(candidate["closest_approach_m"]) == len(report["reference"]["closest_approach_m"])
