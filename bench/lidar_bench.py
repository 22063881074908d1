"""LiDAR -> proxy -> VWSGA+ benchmark on the public samples (../shared/data/lidar or
$FLIGHTTEST_LIDAR_DIR).

1. Throughput: every sample from file to a saved map; points per second, and that rate
   as a ratio to the first sample's (the baseline measured in the same run).
2. Scaling: a sample tiled 2x2 (4x the points) and 4x4 (16x), written as LAZ and run
   file to map again; time ratios against the 1x run (linear scaling reads 4 and 16).
3. Plans: VWSGA+ on each sample's map, cropped to a window the size of the seed's test
   area (Table 5.1: 17,066 m^2, i.e. 130 x 130 m, at the sample's centre; the whole
   sample when smaller). Constraints follow Table 5.1's 46 deg (thermal) case: the
   window opens 3 m above the tallest polyhedron (160 m AMSL over 156.8 m trees) and is
   35 m tall (160 .. 195 m AMSL), z_sm = 0.5 m.

    .venv/bin/python bench/lidar_bench.py [--quick]

The MixedConifer window is also planned with RDP contours instead of boxes.

MixedConifer, Megaplot and pycrown_POINTS are height-normalised and pycrown_CHM.tif
has no elevation: `flighttest proxy` refuses them without a ground altitude, so the
bench gives them an assumed one (ASSUMED_GROUND_AMSL_M, not the sites' altitude). The
others carry real elevations; where their ground has relief the map keeps a terrain
grid ("terrain" column: its relief, or "flat").

--quick: MixedConifer and the pycrown CHM raster only, tiling MixedConifer to 4x.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import laspy
import numpy as np

from planner.constraints import Constraints
from planner.maps.lidar.build import LidarProxy, proxy_from_file
from planner.maps.lidar.raster import read_geotiff
from planner.maps.lidar.samples import ENV, sample_dir
from planner.maps.lidar.segmentation import SegmentParams
from planner.maps.mapfile import save_map
from planner.pipeline import plan_mission

ALL = ["lidR_MixedConifer.laz", "lidR_Megaplot.laz", "lidR_Topography.laz", "lasR_bcts_1.laz",
       "lasR_bcts_2.laz", "lasR_bcts_3.laz", "lasR_bcts_4.laz", "pycrown_POINTS.laz", "pycrown_CHM.tif"]
QUICK = ["lidR_MixedConifer.laz", "pycrown_CHM.tif"]
NO_ELEVATION = {"lidR_MixedConifer.laz", "lidR_Megaplot.laz", "pycrown_POINTS.laz", "pycrown_CHM.tif"}
ASSUMED_GROUND_AMSL_M = 2000.0
WINDOW_M = 130.0
LAUNCH_XY = (-2.0, -2.0)   # 2 m outside the window's corner, clear of any crown (as the README's recipe)
ALPHA_DEG, CLEARANCE_M, WINDOW_HEIGHT_M = 46.0, 3.0, 35.0


def file_to_map(path: Path, out: Path, **options) -> tuple[LidarProxy, float]:
    """The map and the best of up to 3 timings (runs under a second are repeated: the
    machine is shared, and the fastest run is the least disturbed)."""
    best = math.inf
    if any(path.name.endswith(name) for name in NO_ELEVATION):   # tiled copies end with the sample's name
        options.setdefault("ground_amsl", ASSUMED_GROUND_AMSL_M)
    for _ in range(3):
        started = time.perf_counter()
        result = proxy_from_file(path, **options)
        save_map(result.proxy, out)
        best = min(best, time.perf_counter() - started)
        if best > 1.0:
            break
    return result, best


def tiled(src: Path, dst: Path, side: int) -> Path:
    """`side` x `side` copies of the cloud, shifted by its extent plus 1 m, as LAZ."""
    las = laspy.read(src)
    x, y, z = np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)
    dx, dy = np.ptp(x) + 1.0, np.ptp(y) + 1.0
    shifts = [(i * dx, j * dy) for i in range(side) for j in range(side)]
    out = laspy.LasData(las.header)
    out.x = np.concatenate([x + sx for sx, _ in shifts])
    out.y = np.concatenate([y + sy for _, sy in shifts])
    out.z = np.tile(z, len(shifts))
    out.classification = np.tile(np.asarray(las.classification), len(shifts))
    out.write(dst)
    return dst


def extent(path: Path) -> tuple[float, float, float, float]:
    if path.suffix == ".tif":
        return read_geotiff(path).extent
    with laspy.open(path) as f:
        (x0, y0, _), (x1, y1, _) = f.header.mins, f.header.maxs
    return x0, y0, x1, y1


def centre_window(path: Path) -> tuple[float, float, float, float] | None:
    x0, y0, x1, y1 = extent(path)
    if x1 - x0 <= WINDOW_M and y1 - y0 <= WINDOW_M:
        return None
    cx, cy, half = (x0 + x1) / 2, (y0 + y1) / 2, WINDOW_M / 2
    return cx - half, cy - half, cx + half, cy + half


def throughput(folder: Path, names: list[str], tmp: Path) -> None:
    print(f"\n1. file -> map (defaults: 0.5 m CHM, boxes)   samples: {folder}")
    print(f"{'sample':24} {'points':>9} {'s':>6} {'points/s':>10} {'x base':>7} {'trees':>6} "
          f"{'heights m':>11} {'cover':>6} {'eps m':>6} {'terrain':>8}  ground")
    file_to_map(folder / names[0], tmp / "warm-up.json")  # imports and caches out of the timing
    base = None
    for name in names:
        result, seconds = file_to_map(folder / name, tmp / f"{name}.json")
        proxy = result.proxy
        heights = [p.z_max for p in proxy.polyhedra]
        rate = result.points / seconds
        base = base or rate
        rates = f"{rate:>10,.0f} {rate / base:7.2f}" if result.points else f"{'-':>10} {'-':>7}"
        print(f"{name:24} {result.points:>9,} {seconds:6.2f} {rates} "
              f"{len(heights):>6} {min(heights):5.1f}-{max(heights):<5.1f} {result.cover:6.1%} "
              f"{proxy.epsilon:6.1f} {_terrain(proxy):>8}  {result.canopy.ground}")


def scaling(folder: Path, names: list[str], sides: list[int], tmp: Path) -> None:
    print("\n2. scaling with cloud size (tiled copies, file -> map)")
    print(f"{'sample':24} {'tiles':>5} {'points':>11} {'s':>7} {'points/s':>10} {'t / t(1x)':>9} {'trees':>6}")
    for name in names:
        first = None
        for side in sides:
            path = folder / name if side == 1 else tiled(folder / name, tmp / f"tiled{side}_{name}", side)
            result, seconds = file_to_map(path, tmp / f"tiled{side}.json")
            first = first or seconds
            print(f"{name:24} {side * side:>5} {result.points:>11,} {seconds:7.2f} "
                  f"{result.points / seconds:>10,.0f} {seconds / first:9.2f} {len(result.proxy.polyhedra):>6}")


def plans(folder: Path, runs: list[tuple[str, str]], tmp: Path) -> None:
    """`runs`: (sample, polyhedron shape) pairs."""
    print(f"\n3. VWSGA+ on a {WINDOW_M:g} m window (Table 5.1 size), alpha {ALPHA_DEG:g} deg, "
          f"z window from {CLEARANCE_M:g} m above the canopy, {WINDOW_HEIGHT_M:g} m tall")
    print(f"{'sample':24} {'shape':>7} {'area m2':>8} {'trees':>6} {'z_P m':>6} {'eps m':>6} {'terrain':>8} {'z_min':>6} "
          f"{'z_max':>6} {'waypoints':>9} {'coverage':>9} {'route m':>8} {'plan s':>7}")
    for name, shape in runs:
        area = centre_window(folder / name)
        result, _ = file_to_map(folder / name, tmp / "window.json", area=area,
                                params=SegmentParams(shape=shape))
        proxy = result.proxy
        z_min = math.ceil(proxy.z_top) + CLEARANCE_M
        constraints = Constraints(alpha_deg=ALPHA_DEG, z_min=z_min, z_max=z_min + WINDOW_HEIGHT_M)
        started = time.perf_counter()
        plan = plan_mission(proxy, constraints, "vwsga+", launch_xy=LAUNCH_XY)
        seconds = time.perf_counter() - started
        boundary_area = _area(proxy.boundary)
        print(f"{name:24} {shape:>7} {boundary_area:8,.0f} {len(proxy.polyhedra):>6} {proxy.z_top:6.1f} "
              f"{proxy.epsilon:6.1f} {_terrain(proxy):>8} {constraints.z_min:6.0f} {constraints.z_max:6.0f} "
              f"{plan.mission.n:>9} {plan.coverage.percent:8.2f}% {plan.route_length_m:8.0f} {seconds:7.2f}")


def _terrain(proxy) -> str:
    """The map's terrain relief ("51.2 m"), or "flat" without a terrain grid."""
    return "flat" if proxy.terrain is None else f"{proxy.terrain.relief_m:.1f} m"


def _area(ring: np.ndarray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="two samples, tiling to 4x only")
    args = parser.parse_args(argv)
    folder = sample_dir()
    if folder is None:
        print(f"lidar_bench: samples not found; set {ENV} or provide ../shared/data/lidar", file=sys.stderr)
        return 0
    names = [n for n in (QUICK if args.quick else ALL) if (folder / n).exists()]
    with tempfile.TemporaryDirectory(prefix="lidar_bench_") as tmp:
        tmp = Path(tmp)
        throughput(folder, names, tmp)
        if args.quick:
            scaling(folder, ["lidR_MixedConifer.laz"], [1, 2], tmp)
        else:
            scaling(folder, ["lidR_MixedConifer.laz", "pycrown_POINTS.laz"], [1, 2, 4], tmp)
        runs = [(name, "box") for name in (names[:1] if args.quick else names)]
        plans(folder, runs + [("lidR_MixedConifer.laz", "contour")], tmp)
    return 0


if __name__ == "__main__":
    sys.exit(main())
