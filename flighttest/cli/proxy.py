"""`flighttest proxy`: a LiDAR cloud or CHM raster -> a map file the planners accept."""
from __future__ import annotations

import argparse
import sys
import time

from planner.maps.lidar.segment_params import SegmentParams

_DEFAULTS = SegmentParams()


class _DefaultsHelp(argparse.ArgumentDefaultsHelpFormatter):
    """Shows an option's default unless it has none."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        return action.help if action.default is None else super()._get_help_string(action)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `proxy` subcommand to the console script."""
    p = sub.add_parser("proxy", help="build a polyhedron map from a LiDAR cloud or CHM (Sec. 4.1.1)",
                       description="LAS/LAZ point cloud (or a GeoTIFF canopy height model) -> "
                       "CHM -> blur, morphological filter, adaptive threshold, contours -> "
                       "boxes or simplified contours with their max heights -> map file.",
                       formatter_class=_DefaultsHelp)
    p.add_argument("source", help="a .las/.laz point cloud or a .tif CHM raster")
    p.add_argument("--out", required=True, help="map file to write (JSON, docs/map-format.md)")
    p.add_argument("--resolution", type=float, default=0.5, help="CHM cell size for a point cloud, m")
    p.add_argument("--shape", choices=("box", "contour"), default=_DEFAULTS.shape,
                   help="polyhedron footprint: bounding box (the seed's choice) or RDP contour")
    p.add_argument("--min-height", type=float, default=_DEFAULTS.min_height, help="smallest tree, m")
    p.add_argument("--min-area", type=float, default=_DEFAULTS.min_area, help="smallest crown, m^2")
    p.add_argument("--blur", type=int, default=_DEFAULTS.blur, help="Gaussian kernel, px (odd)")
    p.add_argument("--close", type=int, default=_DEFAULTS.close, help="morphological kernel, px")
    p.add_argument("--block", type=int, default=_DEFAULTS.block,
                   help="adaptive threshold neighbourhood, px (odd)")
    p.add_argument("--c", type=float, default=_DEFAULTS.c,
                   help="adaptive threshold constant, m (negative: higher than surroundings)")
    p.add_argument("--rdp", type=float, default=_DEFAULTS.rdp, help="contour simplification, m")
    p.add_argument("--gap", type=float, default=0.5, help="least gap between polyhedra and to the boundary, m")
    p.add_argument("--inset", type=float, default=0.1, help="top face inset inside the bottom, m")
    p.add_argument("--max-cover", type=float, default=0.9, help="refuse maps whose canopy covers a larger share of the area")
    p.add_argument("--origin", type=_floats, help="LAT,LON[,ALT] of the local origin "
                   "(default the south-west corner, ALT the DTM there; required when the input "
                   "has no CRS); write --origin=-33.9,151.2 when it starts with a minus")
    p.add_argument("--ground-amsl", type=float, metavar="M", help="the ground altitude AMSL at the origin "
                   "(default the DTM there); required, unless --origin gives ALT or --dtm a DTM, for a "
                   "height-normalised cloud (ground near 0 m) and a CHM without a DTM")
    p.add_argument("--area", type=_floats, help="area of interest (the map boundary) in the input's "
                   "CRS units: XMIN,YMIN,XMAX,YMAX or a polygon X1,Y1,X2,Y2,X3,Y3,... "
                   "(default the whole input; --area=-10,... when negative)")
    p.add_argument("--dtm", help="a DTM GeoTIFF in the input's CRS: on the CHM's grid for a .tif CHM, "
                   "covering the area for a cloud (e.g. the DTM a normalised cloud was normalised by)")
    p.add_argument("--figure", help="write a PNG like Fig. 4.2 (d), (f)")
    p.set_defaults(func=run_claimed)


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def run_claimed(args: argparse.Namespace) -> int:
    """`proxy`, its --out held while it builds the map: a second writer is refused at once."""
    from planner.outfile import claimed

    with claimed(args.out, "--out"):
        return run(args)


def run(args: argparse.Namespace) -> int:
    from planner.maps.mapfile import save_map
    from planner.maps.lidar.build import proxy_from_file  # heavy imports (cv2, laspy) only when used
    started = time.perf_counter()
    params = SegmentParams(blur=args.blur, close=args.close, block=args.block, c=args.c,
                           min_height=args.min_height, min_area=args.min_area,
                           shape=args.shape, rdp=args.rdp)
    result = proxy_from_file(args.source, resolution=args.resolution, area=args.area,
                             params=params, origin=args.origin, ground_amsl=args.ground_amsl,
                             dtm=args.dtm, gap=args.gap,
                             inset=args.inset, max_cover=args.max_cover)
    for note in result.canopy.notes:
        print(f"flighttest proxy: warning: {note}", file=sys.stderr)
    save_map(result.proxy, args.out)
    if args.figure:
        from planner.maps.lidar.figure import save_figure
        save_figure(result, args.figure)
    proxy = result.proxy
    heights = [p.z_max for p in proxy.polyhedra]
    elapsed = time.perf_counter() - started
    rate = f", {result.points / elapsed:,.0f} points/s" if result.points else ""
    print(f"{args.source}: {len(proxy.polyhedra)} trees (polyhedra) from "
          f"{len(result.segmentation.crowns)} crowns, heights {min(heights):.1f}-{max(heights):.1f} m, "
          f"proxy covers {result.cover:.1%} of the area, ground {result.canopy.ground}, "
          f"epsilon {proxy.epsilon:.2f} m")
    o, meta = proxy.origin, proxy.meta
    print(f"origin {o.lat_deg:.6f}, {o.lon_deg:.6f} ({meta.get('origin_from', '?')}); ground "
          f"{o.ground_amsl_m:.2f} m AMSL ({meta.get('ground_amsl_from', '?')})")
    t = proxy.terrain
    if t is None:
        print(f"terrain: flat at {o.ground_amsl_m:.2f} m AMSL (relief inside the area {proxy.epsilon:.2f} m, "
              "taken as epsilon)")
    else:
        print(f"terrain: {t.shape[1]} x {t.shape[0]} nodes every {t.cell_m:g} m, "
              f"{t.heights_amsl.min():.2f}..{t.heights_amsl.max():.2f} m AMSL (relief {t.relief_m:.2f} m); "
              "heights are above it")
    print(f"wrote {args.out}" + (f" and {args.figure}" if args.figure else "")
          + f" in {elapsed:.2f} s{rate}")
    return 0
