"""Which autopilot parameters differ between the flights a report compares: each
recording's full set (FlightLog.parameters, the `autopilot.params` attachment), side by
side for the names whose values are not the same in all of them."""
from __future__ import annotations

from collections.abc import Sequence

from planner.vehicle.paramfile import differences

MAX_ROWS = 60   # a full dump of another version differs in hundreds: the table says how many more


def differing(sets: Sequence[dict[str, float]]) -> list[str]:
    """Names not equal (or missing) in some of the sets, sorted."""
    names: set[str] = set()
    for other in sets[1:]:
        names |= set(differences(sets[0], other))
    return sorted(names)


def format_param_differences(labels: Sequence[str], sets: Sequence[dict[str, float]]) -> str:
    """A table of the differing parameters ("-": the flight's autopilot lacks it), or a
    line saying why there is none."""
    recorded = [(label, params) for label, params in zip(labels, sets) if params]
    if len(recorded) < 2:
        missing = [label for label, params in zip(labels, sets) if not params]
        return ("parameters: fewer than two flights record their autopilot's parameters"
                + (f" (none in: {', '.join(missing)})" if missing else "") + "\n")
    names = differing([p for _, p in recorded])
    if not names:
        return f"parameters: the {len(recorded)} flights' {len(recorded[0][1])} parameters are all the same\n"
    width = max(len(label) for label, _ in recorded) + 2
    lines = [f"parameters that differ ({len(names)}):", "".ljust(18) + "".join(l.ljust(width) for l, _ in recorded)]
    for name in names[:MAX_ROWS]:
        cells = [f"{p[name]:g}" if name in p else "-" for _, p in recorded]
        lines.append(name.ljust(18) + "".join(c.ljust(width) for c in cells))
    if len(names) > MAX_ROWS:
        lines.append(f"... and {len(names) - MAX_ROWS} more")
    skipped = [label for label, params in zip(labels, sets) if not params]
    if skipped:
        lines.append(f"(no parameters recorded: {', '.join(skipped)})")
    return "\n".join(line.rstrip() for line in lines) + "\n"
