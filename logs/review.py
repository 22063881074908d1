"""Replay recorded flights into Rerun (0.41) for review.

One recording holds every flight given: the map (boundary and polyhedra as meshes) once
under /world/map, with its outlines under /geo/map so the map view shows the area
offline too (a flight over a different map gets its own /world/<flight>/map), the
target names once under /world/targets, and per flight
/world/<flight>/{planned,flown,vehicle,footprint,targets} (a flight's DRI balls stacked
above each target in flight order, their labels on hover), time series
/series/<quantity>/<flight> (in the flight's colour, named in the legend), its events
and status texts as a TextLog under /log/<flight>, and the geodetic track and targets
under /geo/<flight>.
Time-varying data sits on two timelines: `vehicle_time` (as recorded) and `mission_time`
(since takeoff, so flights line up). A blueprint lays out a 3D view (all flights, and a
tab per flight to look at one alone), the four time series (on the whole flight), the
text log and a map view.
"""
from __future__ import annotations

import os
import re
import sys
import uuid
from pathlib import Path
from typing import Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from planner.geometry.geodesy import enu_to_geodetic
from planner.geometry.occlusion import polyhedron_triangles
from planner.geometry.proxy import ProxyMap
from planner.mission.geozones import outline_lat_lon
from planner.mission.mission import Mission
from planner.outfile import write_bytes
from planner.vehicle.camera import Camera

from .dri import body_axes_enu
from .errors import LogError
from .plan_view import log_plan, plan_blueprint
from .report import FlightSummary, summarize
from .targets import Target
from .terrain_frame import draped, ground_z, on_terrain, terrain_mesh

QUANTITIES = ("altitude", "speed", "battery", "distance")
DRI_RGB = {"undetectable": (214, 39, 40), "detectable": (255, 127, 14),
           "recognizable": (188, 189, 34), "identifiable": (44, 160, 44)}
BOUNDARY_RGB, TREE_RGB = (220, 30, 30), (46, 125, 50)
TERRAIN_RGBA = (196, 164, 120, 255)
APP_ID = "flighttest-review"
TARGET_STACK_M = 2.5
MAX_FLIGHT_TABS = 12   # one 3D tab per flight up to this many (a campaign has hundreds)
PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189), (140, 86, 75),
           (227, 119, 194), (127, 127, 127), (23, 190, 207))


ZONE_RGB = {"fence": (220, 30, 30), "nofly": (150, 0, 60)}


def entity_name(label: str) -> str:
    """An entity-path-safe name: 'vwsga+' -> 'vwsga_plus'."""
    return re.sub(r"[^A-Za-z0-9_-]+", "_", label.replace("+", "_plus")).strip("_") or "flight"


def footprints(camera: Camera, pos: np.ndarray, rpy: np.ndarray, ground_z=0.0) -> np.ndarray:
    """(k, 5, 3) closed ground outline of the image for every pose, on the level ground
    at `ground_z` (a number, or one per pose: the terrain under the vehicle); a corner
    ray that never reaches it (tilted above the horizon) stays at the camera."""
    fwd, right, down = body_axes_enu(rpy)
    half_u = camera.width_px / 2 / camera.focal_px
    half_v = camera.height_px / 2 / camera.focal_px
    corners = []
    for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1), (-1, -1)):
        ray = down + su * half_u * right + sv * half_v * fwd
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(ray[:, 2] < 0, (ground_z - pos[:, 2]) / ray[:, 2], 0.0)
        corners.append(pos + np.clip(s, 0.0, None)[:, None] * ray)
    return np.stack(corners, axis=1)


def same_map(a: ProxyMap, b: ProxyMap) -> bool:
    """Same origin, boundary and polyhedra (maps read from two files are two objects)."""
    return (a.origin == b.origin and np.array_equal(a.boundary, b.boundary)
            and len(a.polyhedra) == len(b.polyhedra)
            and all(np.array_equal(p.bottom, q.bottom) and np.array_equal(p.top, q.top)
                    for p, q in zip(a.polyhedra, b.polyhedra)))


def log_map(rec: rr.RecordingStream, proxy: ProxyMap, entity: str = "world/map", geo: str = "geo/map") -> None:
    """The boundary and polyhedra in 3D (standing on the map's terrain, which is drawn
    too, where it has one: the flown paths are in true altitudes), and their outlines
    on the map view too, so the map view shows the area even offline (where no map
    tiles load)."""
    b = np.asarray(proxy.boundary, dtype=float)
    ring = np.column_stack([b[:, 0], b[:, 1], np.zeros(len(b))])
    closed = np.vstack([ring, ring[:1]])
    rec.log(f"{entity}/boundary", rr.LineStrips3D([draped(proxy, closed)], colors=[BOUNDARY_RGB]), static=True)
    if proxy.terrain is not None:
        vertices, triangles = terrain_mesh(proxy)
        rec.log(f"{entity}/terrain", rr.Mesh3D(vertex_positions=vertices, triangle_indices=triangles,
                                               albedo_factor=TERRAIN_RGBA), static=True)
    rec.log(f"{geo}/boundary", rr.GeoLineStrings(lat_lon=[enu_to_geodetic(proxy.origin, closed)[:, :2]],
                                                 colors=[BOUNDARY_RGB], radii=rr.Radius.ui_points(2.0)),
            static=True)
    if proxy.polyhedra:
        tris = np.concatenate([polyhedron_triangles(p) for p in proxy.polyhedra])
        rec.log(f"{entity}/polyhedra", rr.Mesh3D(
            vertex_positions=on_terrain(proxy, tris.reshape(-1, 3)),
            triangle_indices=np.arange(len(tris) * 3).reshape(-1, 3),
            albedo_factor=(46, 125, 50, 170)), static=True)
        outlines = [enu_to_geodetic(proxy.origin, np.vstack([p.bottom, p.bottom[:1]]))[:, :2]
                    for p in proxy.polyhedra]
        rec.log(f"{geo}/polyhedra", rr.GeoLineStrings(lat_lon=outlines, colors=[TREE_RGB],
                                                      radii=rr.Radius.ui_points(1.0)), static=True)


def _coverage_faces(rec: rr.RecordingStream, world: str, s: FlightSummary) -> None:
    """The map's side faces coloured seen / unseen as flown (logs.flown_coverage)."""
    from .flown_coverage import coloured_faces

    tris, colours = coloured_faces(s.proxy, s.flown)
    rec.log(f"{world}/coverage_as_flown", rr.Mesh3D(
        vertex_positions=on_terrain(s.proxy, tris.reshape(-1, 3)), triangle_indices=np.arange(len(tris) * 3).reshape(-1, 3),
        vertex_colors=np.repeat(colours, 3, axis=0)), static=True)


def _series(rec: rr.RecordingStream, entity: str, t: np.ndarray, t0: float, values: np.ndarray) -> None:
    ok = np.isfinite(values)
    if not ok.any():
        return
    rec.send_columns(entity, indexes=[rr.TimeColumn("vehicle_time", duration=t[ok]),
                                      rr.TimeColumn("mission_time", duration=t[ok] - t0)],
                     columns=rr.Scalars.columns(scalars=values[ok]))


def log_route(rec: rr.RecordingStream, name: str, planned: np.ndarray, zones, colour) -> None:
    """A flight's planned path ((k, 3) in the frame) and the geofence and no-fly zones it
    was given (logs.planned.planned_zones), in 3D and on the map view."""
    if len(planned):
        rec.log(f"world/{name}/planned", rr.LineStrips3D([planned], colors=[colour], radii=[0.15]), static=True)
    for i, (zone, ring) in enumerate(zones):
        kind = "fence" if zone.inclusion else "nofly"
        flat = np.column_stack([ring, np.zeros(len(ring))])
        rec.log(f"world/{name}/{kind}/{i}", rr.LineStrips3D([flat], colors=[ZONE_RGB[kind]], radii=[0.25],
                                                            labels=[zone.describe()]), static=True)
        rec.log(f"geo/{name}/{kind}/{i}", rr.GeoLineStrings(lat_lon=[outline_lat_lon(zone)], colors=[ZONE_RGB[kind]],
                                                            radii=rr.Radius.ui_points(2.5)), static=True)


def log_series_lines(rec: rr.RecordingStream, name: str, colour, title: str) -> None:
    """The flight's own colour and name in every plot (the legend names it)."""
    for quantity in QUANTITIES:
        rec.log(f"series/{quantity}/{name}", rr.SeriesLines(colors=[colour], names=[title]), static=True)


def _flight(rec: rr.RecordingStream, s: FlightSummary, name: str, colour, index: int, title: str) -> None:
    sr = s.series
    t, pos = sr.t, sr.xyz
    t0 = sr.takeoff_s if sr.takeoff_s is not None else (t[0] if len(t) else 0.0)
    world = f"world/{name}"
    log_route(rec, name, s.planned, s.zones, colour)
    if len(pos):
        rec.log(f"{world}/flown", rr.LineStrips3D([pos], colors=[colour], radii=[0.1]), static=True)
        if s.failed:   # where it stopped, and why, on hover
            rec.log(f"{world}/stopped", rr.Points3D([pos[-1]], radii=[1.5], colors=[(176, 0, 32)],
                                                    labels=[f"{title} {s.status_text}"], show_labels=True), static=True)
        times = [rr.TimeColumn("vehicle_time", duration=t), rr.TimeColumn("mission_time", duration=t - t0)]
        rec.send_columns(f"{world}/vehicle", indexes=times,
                         columns=rr.Points3D.columns(positions=pos, radii=np.full(len(pos), 0.6)))
        if s.camera is not None:
            rpy = sr.rpy if sr.rpy is not None else np.zeros((len(t), 3))
            ground = ground_z(s.proxy, pos[:, :2]) if s.proxy is not None else 0.0
            strips = footprints(s.camera, pos, rpy, ground)   # one array: rerun's fast path
            rec.send_columns(f"{world}/footprint", indexes=times, columns=rr.LineStrips3D.columns(strips=strips))
        lla = enu_to_geodetic(sr.origin, pos)
        rec.log(f"geo/{name}/track", rr.GeoLineStrings(lat_lon=[lla[:, :2]], colors=[colour]), static=True)
        rec.send_columns(f"geo/{name}/vehicle", indexes=times,
                         columns=rr.GeoPoints.columns(positions=lla[:, :2]))
    if s.flown is not None and s.proxy is not None and s.proxy.polyhedra:
        _coverage_faces(rec, world, s)
    if s.dri and sr.origin is not None:
        target_lla = enu_to_geodetic(sr.origin, np.array([r.position for r in s.dri]))
        rec.log(f"geo/{name}/targets", rr.GeoPoints(
            lat_lon=target_lla[:, :2], radii=rr.Radius.ui_points(8.0),
            colors=[DRI_RGB[r.dri_class] for r in s.dri]), static=True)
    if s.dri:
        # One ball per flight stacked above each target (flight i at i x 2.5 m), its DRI
        # class's colour; the label shows on hover, so six flights' labels do not overlap.
        lift = np.array([0.0, 0.0, 1.0 + TARGET_STACK_M * index])
        rec.log(f"{world}/targets", rr.Points3D(
            [np.asarray(r.position, float) + lift for r in s.dri], radii=[1.0] * len(s.dri),
            colors=[DRI_RGB[r.dri_class] for r in s.dri], show_labels=False,
            labels=[f"{title}: {r.target.name} {r.pixels:.0f} px {r.dri_class}" for r in s.dri]), static=True)
    log_series_lines(rec, name, colour, title)
    for quantity, tt, values in (("altitude", sr.t, sr.alt_amsl_m), ("speed", sr.t, sr.speed_ms),
                                 ("battery", sr.battery_t, sr.battery_pct),
                                 ("distance", sr.t, sr.distance_m)):
        _series(rec, f"series/{quantity}/{name}", tt, t0, values)
    if s.texts:
        t_text = np.array([r[0] for r in s.texts])
        rec.send_columns(f"log/{name}", indexes=[rr.TimeColumn("vehicle_time", duration=t_text),
                                                 rr.TimeColumn("mission_time", duration=t_text - t0)],
                         columns=rr.TextLog.columns(text=[r[2] for r in s.texts], level=[r[1].upper() for r in s.texts]))


def _whole_flight() -> list:
    """Time series show the whole flight on both timelines, not a window round the cursor."""
    return [rrb.VisibleTimeRange(timeline, start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.infinite())
            for timeline in ("vehicle_time", "mission_time")]


def _whole_axis():
    """The x axis opens on the whole flight: visible ranges choose the data drawn, the axis
    range what the plot shows (else a window round the cursor, -20 s .. +30 s)."""
    return rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(),
                                                 end=rrb.TimeRangeBoundary.infinite()))


def _target_names(rec: rr.RecordingStream, summaries: Sequence[FlightSummary]) -> None:
    first = next((s for s in summaries if s.dri), None)
    if first is not None:
        log_target_names(rec, [r.position for r in first.dri], [r.target.name for r in first.dri])


def log_target_names(rec: rr.RecordingStream, positions, names: Sequence[str]) -> None:
    """Each target's name once, on the ground under its stack of per-flight balls."""
    rec.log("world/targets", rr.Points3D(positions, radii=[0.4] * len(names), colors=[(60, 60, 60)],
                                         labels=list(names), show_labels=True), static=True)


def blueprint(names: Sequence[str] = ()) -> rrb.Blueprint:
    """3D (all flights, then one tab per flight so each can be looked at alone), the map
    view, the four time series on the whole flight and the text log."""
    units = {"altitude": "altitude (m AMSL)", "speed": "speed (m/s)", "battery": "battery (%)",
             "distance": "distance (m)"}
    everything = rrb.Spatial3DView(origin="/world", name="all flights: map, paths, footprints, targets")
    alone = [rrb.Spatial3DView(origin="/world", name=name, contents=["+ /world/map/**", "+ /world/targets",
                                                                      f"+ /world/{name}/**"])
             for name in names[:MAX_FLIGHT_TABS]] if len(names) > 1 else []
    space = rrb.Tabs(everything, *alone, active_tab=0) if alone else everything
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Vertical(space, rrb.MapView(origin="/geo", name="geodetic track"), row_shares=[3, 2]),
        rrb.Vertical(*(rrb.TimeSeriesView(origin=f"/series/{q}", name=units[q], time_ranges=_whole_flight(),
                                          axis_x=_whole_axis(), plot_legend=rrb.PlotLegend(visible=True))
                       for q in QUANTITIES),
                     rrb.TextLogView(origin="/log", name="events and status texts"),
                     row_shares=[1, 1, 1, 1, 1.2]),
        column_shares=[3, 2]),
        # Paused: a playing (or following) viewer pans the plots to a window round the cursor.
        rrb.TimePanel(timeline="vehicle_time", play_state="paused"))


def spawn_viewer(rec: rr.RecordingStream) -> None:
    """Start the viewer that ships with rerun-sdk (in this interpreter's bin directory,
    which need not be on PATH); a clear error on a machine without a display."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise LogError("review: no display (DISPLAY / WAYLAND_DISPLAY unset) to show the Rerun "
                       "viewer on; use --save FILE.rrd and open it elsewhere")
    viewer = Path(sys.executable).with_name("rerun")
    try:
        rr.spawn(connect=False, recording=rec, executable_path=str(viewer) if viewer.exists() else None)
    except Exception as exc:  # rerun raises plain exceptions for a missing binary
        raise LogError(f"review: cannot spawn the Rerun viewer ({exc}); use --save FILE.rrd") from None


def flight_names(summaries: Sequence[FlightSummary]) -> list[str]:
    """One entity name per flight: its label (with the FOV where flights of several
    groups mix), numbered where two would be the same."""
    seen: dict[str, int] = {}
    several_groups = len({s.group for s in summaries}) > 1
    names = []
    for s in summaries:
        name = entity_name(f"{s.label}_{s.fov_key}deg" if several_groups else s.label)
        seen[name] = seen.get(name, 0) + 1
        names.append(name if seen[name] == 1 else f"{name}_{seen[name]}")
    return names


def write_rerun(paths: Sequence[Path], *, save: Path | None = None, spawn: bool = False,
                targets: Sequence[Target] | None = None, camera: Camera | None = None,
                summaries: Sequence[FlightSummary] | None = None,
                colours: Sequence[tuple[int, int, int]] | None = None) -> Path | None:
    """Log the flights to one Rerun recording: saved to `save` (.rrd, headless) and/or
    streamed to a spawned viewer. Returns the saved path, if any. `colours`: one per
    flight (an operation's vehicle colours); default the palette in flight order."""
    _check_sinks(save, spawn)
    summaries = list(summaries or [summarize(p, targets=targets, camera=camera) for p in paths])
    names = flight_names(summaries)
    rec, memory = _recording(save, spawn, blueprint(names))
    proxy = next((s.proxy for s in summaries if s.proxy is not None), None)
    if proxy is not None:
        log_map(rec, proxy)
    _target_names(rec, summaries)
    several_groups = len({s.group for s in summaries}) > 1
    for i, (s, name) in enumerate(zip(summaries, names)):
        if s.proxy is not None and not same_map(s.proxy, proxy):
            log_map(rec, s.proxy, f"world/{name}/map", f"geo/{name}/map")  # flown over another map
        title = f"{s.label} {s.fov_key}°" if several_groups else s.label   # the legend's name
        colour = colours[i] if colours is not None else PALETTE[i % len(PALETTE)]
        _flight(rec, s, name, colour, i, title)
    _finish(rec, memory, save)
    return save


def write_plan_rerun(mission: Mission, proxy: ProxyMap | None, *, save: Path | None = None,
                     spawn: bool = False) -> Path | None:
    """A plan before any flight (logs/plan_view.py), saved and/or shown like write_rerun."""
    _check_sinks(save, spawn)
    rec, memory = _recording(save, spawn, plan_blueprint())
    if proxy is not None:
        log_map(rec, proxy)
    log_plan(rec, mission, proxy)
    _finish(rec, memory, save)
    return save


def _check_sinks(save: Path | None, spawn: bool) -> None:
    if save is None and not spawn:
        raise LogError("review: nothing to do: give a file to save to (--save) or spawn the viewer")


def _recording(save: Path | None, spawn: bool, layout: rrb.Blueprint):
    """A recording stream to the spawned viewer (and the file), or, to save only, to
    memory: _finish then writes the file whole or not at all (a full disk left Rerun's
    file sink half-written, or hung). (stream, its memory sink or None)."""
    rec = rr.RecordingStream(APP_ID, recording_id=str(uuid.uuid4()))
    if spawn:
        spawn_viewer(rec)
        sinks = [rr.GrpcSink()]
        if save is not None:
            Path(save).parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(save)))
        rec.set_sinks(*sinks, default_blueprint=layout)
    else:
        memory = rec.memory_recording()
        rec.send_blueprint(layout, make_active=True, make_default=True)
        return rec, memory
    return rec, None


def _finish(rec: rr.RecordingStream, memory, save: Path | None = None) -> None:
    data = None
    try:
        rec.flush()
        if memory is not None and save is not None:
            data = memory.drain_as_bytes()
    except RuntimeError as exc:  # the spawned viewer went away (or never came up)
        raise LogError(f"review: the Rerun viewer did not take the data ({exc}); "
                       "use --save FILE.rrd") from None
    finally:
        rec.disconnect()
    if data is not None:   # there complete or not at all (planner.outfile)
        Path(save).parent.mkdir(parents=True, exist_ok=True)
        write_bytes(save, data, "--save")
