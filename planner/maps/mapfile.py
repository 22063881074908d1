"""The JSON map file format of docs/map-format.md: load, save, parse and serialise.

Errors name the file, the JSON path of the bad field (`polyhedra[3].top[2]`) and what
is wrong. Loading also validates the geometry (planner/geometry/validation.py), so a map that
loads is a map every planner accepts.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..geometry.proxy import GeoOrigin, NoFlyZone, Polyhedron, ProxyError, ProxyMap
from ..geometry.terrain import AMSL_RANGE_M, CELL_RANGE_M, MAX_NODES, Terrain, check_terrain, check_terrain_fits
from ..geometry.validation import MAX_EPSILON_M, validate_map
from ..jsontext import JsonTextError, parse_json, read_text_bounded
from ..outfile import write_text

FORMAT = "occlusion-proxy-map"
VERSION = 1
_TOP_KEYS = {"format", "version", "name", "origin", "epsilon_m", "boundary", "polyhedra", "meta", "terrain", "no_fly"}
_NO_FLY_KEYS = {"name", "polygon", "circle"}
_TERRAIN_KEYS = ("x0_m", "y0_m", "cell_m", "heights_amsl_m")
_ORIGIN_KEYS = ("lat_deg", "lon_deg", "ground_amsl_m")
_POLY_KEYS = {"name", "bottom", "top"}
MAX_MAP_BYTES = 1 << 30   # a LiDAR-derived map of 100,000 trees is ~250 MiB
# Ranges of the numbers a map holds (docs/map-format.md): local coordinates within
# 100 km of the origin (the local tangent plane is no model beyond), heights within
# 1 km of the ground, the ground between the Dead Sea shore and Everest's summit.
MAX_EXTENT_M = 100_000.0
MAX_HEIGHT_M = 1_000.0
_AXIS_RANGES = ((-MAX_EXTENT_M, MAX_EXTENT_M), (-MAX_EXTENT_M, MAX_EXTENT_M), (-MAX_HEIGHT_M, MAX_HEIGHT_M))
_ORIGIN_RANGES = {"lat_deg": (-90.0, 90.0), "lon_deg": (-180.0, 180.0), "ground_amsl_m": (-500.0, 9_000.0)}


def loads_map(text: str, *, source: str = "<string>") -> ProxyMap:
    """Parse and validate a map from JSON text; `source` names it in errors."""
    try:
        doc = parse_json(text)
    except JsonTextError as exc:
        raise ProxyError(f"{source}: {exc}") from None
    try:
        proxy = validate_map(_parse(doc))
        if proxy.terrain is not None:
            check_terrain_fits(proxy.terrain, proxy.boundary, proxy.origin.ground_amsl_m)
        return proxy
    except ProxyError as exc:
        raise ProxyError(f"{source}: {exc}") from None


def load_map(path: str | Path) -> ProxyMap:
    """Read and validate a map file."""
    try:
        text = read_text_bounded(path, max_bytes=MAX_MAP_BYTES, what="map file")
    except OSError as exc:
        raise ProxyError(f"{path}: cannot read map file: {exc.strerror or exc}") from None
    except JsonTextError as exc:
        raise ProxyError(f"{path}: {exc}") from None
    return loads_map(text, source=str(path))


def dumps_map(proxy: ProxyMap) -> str:
    """Serialise a (valid) map to JSON text; numbers keep full precision."""
    proxy = validate_map(proxy)
    if proxy.terrain is not None:
        check_terrain_fits(proxy.terrain, proxy.boundary, proxy.origin.ground_amsl_m)
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "name": proxy.name,
        "origin": {"lat_deg": proxy.origin.lat_deg, "lon_deg": proxy.origin.lon_deg,
                   "ground_amsl_m": proxy.origin.ground_amsl_m},
        "epsilon_m": float(proxy.epsilon),
        "boundary": np.asarray(proxy.boundary, dtype=float).tolist(),
        "polyhedra": [{"name": p.name, "bottom": np.asarray(p.bottom, dtype=float).tolist(),
                       "top": np.asarray(p.top, dtype=float).tolist()} for p in proxy.polyhedra],
        "meta": proxy.meta,
    }
    if proxy.no_fly:
        doc["no_fly"] = [{"name": z.name, "circle": list(z.circle)} if z.circle is not None
                         else {"name": z.name, "polygon": np.asarray(z.ring, float).tolist()} for z in proxy.no_fly]
    if proxy.terrain is not None:
        t = proxy.terrain
        doc["terrain"] = {"x0_m": float(t.x0), "y0_m": float(t.y0), "cell_m": float(t.cell_m),
                          "heights_amsl_m": np.asarray(t.heights_amsl, dtype=float).tolist()}
    try:
        return json.dumps(doc, indent=1, allow_nan=False) + "\n"
    except (TypeError, ValueError) as exc:
        raise ProxyError(f"meta: cannot be written as JSON: {exc}") from None


def save_map(proxy: ProxyMap, path: str | Path) -> None:
    """Write a map file (validated first, so what is saved loads again)."""
    text = dumps_map(proxy)
    try:
        write_text(path, text)   # claimed, and whole or not at all
    except OSError as exc:
        raise ProxyError(f"{path}: cannot write map file: {exc}") from None


def _parse(doc) -> ProxyMap:
    _require_object(doc, "the document", _TOP_KEYS)
    if doc.get("format", FORMAT) != FORMAT:
        raise ProxyError(f"format: expected {FORMAT!r}, got {doc['format']!r}")
    if "version" not in doc:
        raise ProxyError("version: missing (this reader knows version 1)")
    if doc["version"] != VERSION or isinstance(doc["version"], bool):
        raise ProxyError(f"version: this reader knows version {VERSION}, got {doc['version']!r}")
    origin = doc.get("origin")
    if origin is None:
        raise ProxyError("origin: missing (lat_deg, lon_deg, ground_amsl_m of local (0, 0, 0))")
    _require_object(origin, "origin", set(_ORIGIN_KEYS))
    geo = GeoOrigin(*(_number(origin.get(k), f"origin.{k}", _ORIGIN_RANGES[k]) for k in _ORIGIN_KEYS))
    epsilon = _number(doc.get("epsilon_m", 0.0), "epsilon_m", (0.0, MAX_EPSILON_M))
    if "boundary" not in doc:
        raise ProxyError("boundary: missing (list of [x, y] vertices, metres)")
    boundary = _vertices(doc["boundary"], "boundary", dims=2)
    polyhedra_doc = doc.get("polyhedra", [])
    if not isinstance(polyhedra_doc, list):
        raise ProxyError(f"polyhedra: expected a list, got {type(polyhedra_doc).__name__}")
    polyhedra = tuple(_polyhedron(p, f"polyhedra[{i}]") for i, p in enumerate(polyhedra_doc))
    name = doc.get("name", "")
    if not isinstance(name, str):
        raise ProxyError(f"name: expected a string, got {name!r}")
    meta = doc.get("meta", {})
    if not isinstance(meta, dict):
        raise ProxyError(f"meta: expected an object, got {type(meta).__name__}")
    terrain = _terrain(doc["terrain"]) if "terrain" in doc else None
    zones = doc.get("no_fly", [])
    if not isinstance(zones, list):
        raise ProxyError(f"no_fly: expected a list of zones, got {type(zones).__name__}")
    return ProxyMap(boundary=boundary, polyhedra=polyhedra, origin=geo, epsilon=epsilon, name=name, meta=meta,
                    terrain=terrain, no_fly=tuple(_no_fly(z, f"no_fly[{i}]") for i, z in enumerate(zones)))


def _no_fly(doc, where: str) -> NoFlyZone:
    """A zone: {"name", "polygon": [[x, y], ...]} or {"name", "circle": [x, y, radius]}."""
    _require_object(doc, where, _NO_FLY_KEYS)
    name = doc.get("name", where)
    if not isinstance(name, str):
        raise ProxyError(f"{where}.name: expected a string, got {name!r}")
    if ("polygon" in doc) == ("circle" in doc):
        raise ProxyError(f"{where}: give either polygon ([[x, y], ...]) or circle ([x, y, radius]), not "
                         f"{'both' if 'polygon' in doc else 'neither'}")
    if "circle" in doc:
        c = doc["circle"]
        if not (isinstance(c, list) and len(c) == 3):
            raise ProxyError(f"{where}.circle: expected [x, y, radius], got {json.dumps(c)[:80]}")
        x, y = (_number(v, f"{where}.circle", _AXIS_RANGES[k]) for k, v in enumerate(c[:2]))
        radius = _number(c[2], f"{where}.circle radius", (1e-3, 1e5))
        return NoFlyZone(name, circle_ring(x, y, radius), (x, y, radius))
    ring = _vertices(doc["polygon"], f"{where}.polygon", dims=2)
    if len(ring) < 3:
        raise ProxyError(f"{where}.polygon: needs 3 or more [x, y] vertices, got {len(ring)}")
    return NoFlyZone(name, ring)


def circle_ring(x: float, y: float, radius: float, sides: int = 64) -> np.ndarray:
    """A circle's outline as a polygon whose sides stay outside the circle (a no-fly
    zone drawn as polygon is no smaller than the circle)."""
    a = np.linspace(0.0, 2 * math.pi, sides, endpoint=False)
    r = radius / math.cos(math.pi / sides)
    return np.column_stack([x + r * np.cos(a), y + r * np.sin(a)])


def _terrain(doc) -> Terrain:
    """The optional terrain grid (docs/map-format.md, "Terrain"): rows of equal length,
    every height a finite number in range."""
    _require_object(doc, "terrain", set(_TERRAIN_KEYS))
    for key in _TERRAIN_KEYS:
        if key not in doc:
            raise ProxyError(f"terrain.{key}: missing (terrain needs {', '.join(_TERRAIN_KEYS)})")
    x0 = _number(doc["x0_m"], "terrain.x0_m", _AXIS_RANGES[0])
    y0 = _number(doc["y0_m"], "terrain.y0_m", _AXIS_RANGES[1])
    cell = _number(doc["cell_m"], "terrain.cell_m", CELL_RANGE_M)
    rows = doc["heights_amsl_m"]
    if not isinstance(rows, list) or not rows:
        raise ProxyError("terrain.heights_amsl_m: expected a list of rows (south first) of heights, m AMSL")
    width = None
    values = []
    for r, row in enumerate(rows):
        where = f"terrain.heights_amsl_m[{r}]"
        if not isinstance(row, list):
            raise ProxyError(f"{where}: expected a row (list) of heights, got {json.dumps(row)[:80]}")
        if width is None:
            width = len(row)
        elif len(row) != width:
            raise ProxyError(f"{where}: {len(row)} heights, but row 0 has {width} (rows must be equally long)")
        values.append([_number(v, f"{where}[{c}]", AMSL_RANGE_M) for c, v in enumerate(row)])
        if len(values) * width > MAX_NODES:
            raise ProxyError(f"terrain.heights_amsl_m: more than {MAX_NODES:,} nodes")
    return check_terrain(Terrain(x0, y0, cell, np.array(values, dtype=float).reshape(len(values), width)))


def _polyhedron(doc, where: str) -> Polyhedron:
    _require_object(doc, where, _POLY_KEYS)
    name = doc.get("name", "")
    if not isinstance(name, str):
        raise ProxyError(f"{where}.name: expected a string, got {name!r}")
    for key in ("bottom", "top"):
        if key not in doc:
            raise ProxyError(f"{where}.{key}: missing (list of [x, y, z] vertices, metres)")
    return Polyhedron(bottom=_vertices(doc["bottom"], f"{where}.bottom", dims=3),
                      top=_vertices(doc["top"], f"{where}.top", dims=3), name=name)


def _vertices(doc, where: str, dims: int) -> np.ndarray:
    if not isinstance(doc, list):
        raise ProxyError(f"{where}: expected a list of vertices, got {type(doc).__name__}")
    shape = "[x, y]" if dims == 2 else "[x, y, z]"
    rows = []
    for i, vertex in enumerate(doc):
        if not isinstance(vertex, list) or len(vertex) != dims:
            raise ProxyError(f"{where}[{i}]: expected {shape}, got {json.dumps(vertex)[:80]}")
        rows.append([_number(v, f"{where}[{i}]", _AXIS_RANGES[k]) for k, v in enumerate(vertex)])
    return np.array(rows, dtype=float).reshape(len(rows), dims)


def _number(value, where: str, limits: tuple[float, float]) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProxyError(f"{where}: expected a number, got {json.dumps(value)[:80]}")
    low, high = limits
    if not (math.isfinite(value) and low <= value <= high):
        raise ProxyError(f"{where}: {value:g} is outside {low:g}..{high:g}")
    return float(value)


def _require_object(doc, where: str, allowed: set[str]) -> None:
    if not isinstance(doc, dict):
        raise ProxyError(f"{where}: expected a JSON object, got {type(doc).__name__}")
    unknown = sorted(set(doc) - allowed)
    if unknown:
        raise ProxyError(f"{where}: unknown field {unknown[0]!r} (known: {', '.join(sorted(allowed))})")
