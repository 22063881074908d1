"""Make a PX4 profile's parameter table from PX4's own source (a git checkout), as the
parameters stand on a SITL vehicle at run time: the parameter definitions' defaults, then
`rc.mc_defaults`, then rcS's SITL settings, then the airframe file, then
`px4-rc.simulator` (PX4's airframe file
sources rc.mc_defaults first; rcS's `param set-default`s come before the airframe and the
airframe's win where both set one).

It only parses text (PARAM_DEFINE_* in .c files, `parameters:` in module.yaml files, the
unconditional `param set[-default] NAME NUMBER` lines of the startup scripts); it builds
nothing. Usage:

    python -m flighttest.sim.data.px4_param_table GIT_DIR COMMIT VERSION OUT.params [AIRFRAME]

writes OUT.params and OUT.ranges (NAME min max a line, from the definitions).

Definitions are taken from src/lib, from src/modules and src/drivers where the SITL board
(boards/px4/sitl/default.px4board) enables them (CONFIG_MODULES_X / CONFIG_DRIVERS_X),
and from src/modules/simulation (CONFIG_COMMON_SIMULATION). Not taken: serial-port
parameters (module.yaml `serial_config`) and actuator outputs (PWM_MAIN_*), which PX4
generates per board, and what a startup script sets under a condition (`if ... fi`) or
from a variable (but SYS_AUTOSTART: the airframe's number). The result is written
in QGroundControl's .params format (planner.vehicle.paramfile).
"""
from __future__ import annotations

import math
import re
import subprocess
import sys

from pathlib import Path

import yaml

from planner.vehicle.paramfile import ParamValue, format_qgc_params

SITL_BOARD = "boards/px4/sitl/default.px4board"
MC_DEFAULTS = "ROMFS/px4fmu_common/init.d/rc.mc_defaults"
SITL_RCS = "ROMFS/px4fmu_common/init.d-posix/rcS"
AIRFRAMES = "ROMFS/px4fmu_common/init.d-posix/airframes/"
SIMULATOR = "ROMFS/px4fmu_common/init.d-posix/px4-rc.simulator"   # rcS sources it after the airframe
C_DEFINE = re.compile(r"^\s*PARAM_DEFINE_(FLOAT|INT32)\(\s*([A-Za-z0-9_]+)\s*,\s*([-+0-9.eEf]+)\s*\)", re.M)
# A definition's doc block: "/** ... @min X ... @max Y ... */" right before it.
C_BLOCK = re.compile(r"/\*\*((?:(?!\*/).)*)\*/\s*PARAM_DEFINE_(?:FLOAT|INT32)\(\s*([A-Za-z0-9_]+)", re.S)
C_BOUND = re.compile(r"@(min|max)\s+([-+0-9.eE]+)")
SET_LINE = re.compile(r"^\s*param\s+(set-default|set)\s+(?:-s\s+)?([A-Za-z0-9_]+)\s+([-+0-9.eE]+)\s*(?:#.*)?$")


def git(git_dir: str, *args: str) -> str:
    return subprocess.run(["git", "--git-dir", git_dir, *args], check=True, capture_output=True,
                          text=True, errors="replace").stdout


def enabled_dirs(git_dir: str, commit: str, files: list[str]) -> tuple[str, ...]:
    """The source folders the SITL board builds: CONFIG_MODULES_A_B -> src/modules/a_b or
    src/modules/a/b (whichever exists), likewise drivers; src/lib always."""
    board = git(git_dir, "show", f"{commit}:{SITL_BOARD}")
    folders = {"/".join(f.split("/")[:n]) for f in files for n in range(2, 5)}
    dirs = ["src/lib/"]
    for kind, word in re.findall(r"^CONFIG_(MODULES|DRIVERS|COMMON)_([A-Z0-9_]+)=y", board, re.M):
        if kind == "COMMON":
            if word == "SIMULATION":
                dirs.append("src/modules/simulation/")
            continue
        parts = word.lower().split("_")
        base = f"src/{kind.lower()}"
        for cut in range(len(parts), 0, -1):   # a_b_c, a_b/c, a/b_c...
            for split in range(1, len(parts) + 1):
                candidate = f"{base}/{'_'.join(parts[:split])}" + (f"/{'_'.join(parts[split:])}" if split < len(parts) else "")
                if candidate in folders:
                    dirs.append(candidate + "/")
                    break
            else:
                continue
            break
    return tuple(dirs)


def _number(text: str) -> float:
    return float(text.rstrip("fF"))


Range = tuple[float, float]


def _yaml_range(spec: dict) -> Range | None:
    """min/max of a yaml definition; an enum's smallest and largest value, a boolean's 0..1."""
    kind = spec.get("type", "float")
    if kind == "boolean":
        return 0.0, 1.0
    if kind == "enum" and isinstance(spec.get("values"), dict) and "min" not in spec:
        values = [float(v) for v in spec["values"]]
        return min(values), max(values)
    if "min" in spec or "max" in spec:
        return float(spec.get("min", -math.inf)), float(spec.get("max", math.inf))
    return None


def yaml_definitions(text: str, ranges: dict[str, Range] | None = None) -> dict[str, ParamValue]:
    """A module.yaml's parameters, instances expanded (${i} from instance_start on); their
    ranges into `ranges`."""
    found: dict[str, ParamValue] = {}
    doc = yaml.safe_load(text) or {}
    for group in doc.get("parameters", ()) or ():
        for name, spec in (group.get("definitions") or {}).items():
            is_int = spec.get("type", "float") != "float"
            count = int(spec.get("num_instances", 1))
            start = int(spec.get("instance_start", 0))
            default = spec.get("default", 0)
            for k in range(count):
                value = default[k] if isinstance(default, list) else default
                instance = str(start + k)
                found[name.replace("${i}", instance)] = ParamValue(float(value), is_int)
                bounds = _yaml_range(spec)
                if ranges is not None and bounds is not None:
                    ranges[name.replace("${i}", instance)] = bounds
    return found


def c_ranges(text: str) -> dict[str, Range]:
    """@min / @max of the doc blocks of a .c file's definitions."""
    ranges = {}
    for block, name in C_BLOCK.findall(text):
        bounds = dict(C_BOUND.findall(block))
        if bounds:
            ranges[name] = (float(bounds.get("min", -math.inf)), float(bounds.get("max", math.inf)))
    return ranges


def definitions(git_dir: str, commit: str, ranges: dict[str, Range]) -> dict[str, ParamValue]:
    files = git(git_dir, "ls-tree", "-r", "--name-only", commit, "src/").split("\n")
    dirs = enabled_dirs(git_dir, commit, files)
    found: dict[str, ParamValue] = {}
    for path in files:
        if not path.startswith(dirs) or "/test" in path:
            continue
        if path.endswith(".c"):
            try:
                text = git(git_dir, "show", f"{commit}:{path}")
            except subprocess.CalledProcessError:
                continue   # a large vendored file the snapshot lacks: no parameters in it
            for kind, name, value in C_DEFINE.findall(text):
                found[name] = ParamValue(_number(value), kind == "INT32")
            ranges.update(c_ranges(text))
        elif path.endswith((".yaml", ".yml")):   # module.yaml and the params_*.yaml it includes
            text = git(git_dir, "show", f"{commit}:{path}")
            if "parameters:" in text:
                found.update(yaml_definitions(text, ranges))
    return found


def script_sets(text: str) -> list[tuple[str, float]]:
    """The unconditional `param set[-default] NAME NUMBER` lines of a startup script."""
    sets, depth = [], 0
    for line in text.splitlines():
        word = line.split("#", 1)[0].strip().split(" ", 1)[0]
        if word in ("if", "case", "for", "while"):
            depth += 1
        elif word in ("fi", "esac", "done"):
            depth = max(0, depth - 1)
        match = SET_LINE.match(line)
        if match and depth == 0:
            sets.append((match.group(2), float(match.group(3))))
    return sets


def table(git_dir: str, commit: str, airframe: str,
          ranges: dict[str, Range]) -> tuple[dict[str, ParamValue], list[str]]:
    params = definitions(git_dir, commit, ranges)
    applied = []
    for path in (MC_DEFAULTS, SITL_RCS, AIRFRAMES + airframe, SIMULATOR):
        for name, value in script_sets(git(git_dir, "show", f"{commit}:{path}")):
            if name in params:   # a name the build does not define stays out, as PX4 refuses it
                params[name] = ParamValue(value, params[name].is_int)
        applied.append(path)
    # rcS sets SYS_AUTOSTART to the airframe's number ($REQUESTED_AUTOSTART, a variable)
    params["SYS_AUTOSTART"] = ParamValue(float(airframe.split("_", 1)[0]), True)
    return dict(sorted(params.items())), applied


def main(argv: list[str]) -> int:
    git_dir, commit, version, out, *rest = argv
    airframe = rest[0] if rest else "10040_sihsim_quadx"
    full = git(git_dir, "rev-parse", commit).strip()
    date = git(git_dir, "show", "-s", "--format=%ci", full).strip()
    ranges: dict[str, Range] = {}
    params, applied = table(git_dir, full, airframe, ranges)
    header = [f"PX4 {version}: PX4-Autopilot commit {full} ({date}), SITL airframe {airframe}",
              "defaults: PARAM_DEFINE_* and module.yaml of the SITL build, then " + ", then ".join(applied),
              f"made by flighttest/sim/data/px4_param_table.py; {len(params)} parameters"]
    Path(out).write_text(format_qgc_params(params, header=header))
    # The definitions' ranges beside it (a .params file has no column for them).
    rows = [f"{name}\t{lo!r}\t{hi!r}" for name, (lo, hi) in sorted(ranges.items()) if name in params]
    Path(out).with_suffix(".ranges").write_text(
        f"# {header[0]}\n# NAME\tmin\tmax (the definitions' @min/@max, an enum's values, a boolean's 0..1)\n"
        + "\n".join(rows) + "\n")
    print(f"{out}: {len(params)} parameters, {len(rows)} ranges", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
