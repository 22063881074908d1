"""Make the ArduCopter persona's SITL defaults file from ArduPilot's source (a git
checkout): the values Tools/autotest/default_params/copter.parm sets, which a SITL
started with `--defaults copter.parm` loads over its compiled defaults. The compiled
defaults of what the persona models are in flighttest/sim/arducopter.py (checked against
that firmware); this file lays copter.parm over them. It only reads text; it builds
nothing. Usage:

    python -m flighttest.sim.data.ardupilot_param_table GIT_DIR COMMIT VERSION OUT.params
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from planner.vehicle.paramfile import format_qgc_params, read_params

COPTER_PARM = "Tools/autotest/default_params/copter.parm"


def main(argv: list[str]) -> int:
    git_dir, commit, version, out = argv
    run = lambda *args: subprocess.run(["git", "--git-dir", git_dir, *args], check=True,   # noqa: E731
                                       capture_output=True, text=True).stdout
    full = run("rev-parse", commit).strip()
    date = run("show", "-s", "--format=%ci", full).strip()
    params = read_params(run("show", f"{full}:{COPTER_PARM}"))
    header = [f"ArduCopter {version}: ArduPilot commit {full} ({date})",
              f"the SITL defaults file {COPTER_PARM}, laid over the compiled defaults at boot",
              f"made by flighttest/sim/data/ardupilot_param_table.py; {len(params)} parameters"]
    Path(out).write_text(format_qgc_params(params, header=header))
    print(f"{out}: {len(params)} parameters", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
