"""The fidelity overlay: ground speed and height above home over mission time, the
reference and the candidate flight of one mission on the same axes, with the phase
boundaries logs.fidelity found marked in each flight's colour."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from planner.outfile import save_figure  # noqa: E402

from .fidelity import WHOLE, FidelityReport, FlightFidelity, ground_speed  # noqa: E402
from .flightlog import FlightLog  # noqa: E402
from .track import local_track  # noqa: E402

# More legs than this and only the takeoff / RTL / landing boundaries get a name.
MAX_NAMED_LEGS = 12


def _boundaries(flight: FlightFidelity) -> list[tuple[float, str]]:
    """(time since takeoff, name of the phase that ends there) of every phase but the whole."""
    phases = [p for p in flight.phases if p.name != WHOLE]
    if not phases:
        return []
    t0 = phases[0].start_s
    return [(p.end_s - t0, p.name) for p in phases]


def _draw_flight(axes, log: FlightLog, flight: FlightFidelity, colour: str, role: str) -> None:
    whole = flight.phase(WHOLE)
    t0 = whole.start_s if whole is not None else 0.0
    t, speed = ground_speed(log)
    axes[0].plot(t - t0, speed, color=colour, linewidth=1.3, label=f"{role}: {flight.label}")
    lt, xyz = local_track(log)
    axes[1].plot(lt - t0, xyz[:, 2], color=colour, linewidth=1.3)
    for ax in axes:
        for at, _ in _boundaries(flight):
            ax.axvline(at, color=colour, linestyle=":", linewidth=0.9, alpha=0.8)


def overlay_plot(report: FidelityReport, reference: FlightLog, candidate: FlightLog, path: Path) -> Path:
    """Write the PNG to `path` (time 0 = each flight's takeoff) and return it."""
    fig, axes = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    _draw_flight(axes, reference, report.reference, "C0", "reference")
    _draw_flight(axes, candidate, report.candidate, "C3", "candidate")
    ends = _boundaries(report.reference)
    legs = sum(name.startswith("leg ") for _, name in ends)
    for at, name in ends:
        if legs <= MAX_NAMED_LEGS or not name.startswith("leg "):
            axes[0].annotate(name, (at, 1.0), xycoords=("data", "axes fraction"), xytext=(-2, -4),
                             textcoords="offset points", rotation=90, ha="right", va="top", fontsize=7,
                             color="C0")
    axes[0].set_ylabel("ground speed (m/s)")
    axes[1].set_ylabel("height above home (m)")
    axes[1].set_xlabel("mission time since takeoff (s); dotted: end of each phase")
    axes[0].set_title("fidelity: reference vs candidate")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="center right")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path, dpi=110)   # whole or not at all
    plt.close(fig)
    return path
