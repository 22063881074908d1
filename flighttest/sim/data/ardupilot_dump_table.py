"""Make the ArduCopter persona's table of a released firmware from a real SITL's own full
parameter dump (QGroundControl .params, as the harness records it over MAVLink): every
name, value and type that SITL listed, as it boots with its defaults file
(Tools/autotest/default_params/copter.parm). The dump was read with the harness's own
defaults file laid over that (docker/ardupilot/flighttest-copter.parm, the dump's header
says so); the embedded SITL lays that file over its table at boot as the real one did, so
the names it sets go back to ArduCopter's compiled defaults (COMPILED, read from that
firmware's source). Nothing else is changed, added or left out; the header names the dump.
Each keeps the MAV_PARAM_TYPE the SITL reported it with (the dump's fifth column: INT8,
INT16, INT32 or REAL32, the AP_Int8 / AP_Int16 / AP_Int32 / AP_Float it is declared as),
so the persona answers PARAM_VALUE with the real types. It only reads text. Usage:

    python -m flighttest.sim.data.ardupilot_dump_table DUMP.params BOOT.parm VERSION OUT.params

The persona's table of ArduCopter 4.6 (flighttest/sim/data/arducopter-4.6-sitl.params):

    python -m flighttest.sim.data.ardupilot_dump_table \\
        tests/data/reference/ardupilot-4.6/autopilot.params docker/ardupilot/flighttest-copter.parm 4.6 \\
        flighttest/sim/data/arducopter-4.6-sitl.params
"""
from __future__ import annotations

import sys
from pathlib import Path

from planner.vehicle.paramfile import INT16, ParamValue, format_qgc_params, header_lines, read_param_lines, read_params

# ArduCopter V4.6.2's compiled defaults (ArduPilot 1a132e4b) of the names the harness's
# defaults file sets: the stream rates of the first port, 0 (ArduCopter/GCS_Mavlink.cpp,
# GCS_MAVLINK_Parameters::var_info: AP_GROUPINFO("POSITION", 4, ..., streamRates[4], 0)
# and the rest alike), and the waypoint radius, 200 cm (libraries/AC_WPNav/AC_WPNav.cpp,
# WPNAV_WP_RADIUS). copter.parm sets none of them. The stream rates are AP_Int16 (INT16 in
# the dump), the radius an AP_Float.
COMPILED = {"4.6": {**{f"SR0_{group}": ParamValue(0.0, True, INT16) for group in (
    "RAW_SENS", "EXT_STAT", "RC_CHAN", "RAW_CTRL", "POSITION", "EXTRA1", "EXTRA2", "EXTRA3", "PARAMS", "ADSB")},
    "WPNAV_RADIUS": ParamValue(200.0, False)}}


def table_text(dump: Path, boot: Path, version: str) -> str:
    """The persona's table file for `version`, made from `dump` with `boot` taken back out."""
    params = read_params(dump)
    booted = sorted({p.name for p in read_param_lines(boot.read_text())} & set(params))
    unknown = [name for name in booted if name not in COMPILED[version]]
    if unknown:
        raise SystemExit(f"{boot}: no compiled default of {', '.join(unknown)} for ArduCopter {version}")
    for name in booted:
        params[name] = COMPILED[version][name]
    # The dump's own lines (the firmware's commit, how the SITL ran, what was read), not
    # QGroundControl's generic first line.
    told = [line for line in header_lines(dump) if line and not line.startswith(("Onboard parameters", "Vehicle-Id"))]
    header = [f"ArduCopter {version}: the full parameter set of a real SITL, as it boots with copter.parm",
              *told,
              f"made by flighttest/sim/data/ardupilot_dump_table.py from {dump.as_posix()}, with what "
              f"{boot.as_posix()} set ({', '.join(booted)}) back at the compiled defaults; {len(params)} parameters"]
    return format_qgc_params(dict(sorted(params.items())), header=header)


def main(argv: list[str]) -> int:
    dump, boot, version, out = argv
    text = table_text(Path(dump), Path(boot), version)
    Path(out).write_text(text)
    print(f"{out}: {len(read_params(text))} parameters", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
