"""Sorties under an endurance budget (planner/operations/sorties.py, the seed's Appendix B) on
maps from a Sec. 4.2 Monte Carlo map to a 16 ha forest stand and the pycrown LiDAR
sample: for each, the plan's viewpoints split by PyVRP and, where the instance is
small (<= 30 viewpoints), by the seed's SMT formulation (z3) within a time limit.

Per row: viewpoints, homes, reserve, solver, K, the lower bound ceil(total work /
budget), total time (Eq. B.5), the longest sortie, the solve time, the least battery
at landing in the model and — each sortie flown in-process on the embedded SITL's
vehicle (flighttest.sim.offline) — on the simulator, with the simulator's energy over
the model's. Figures, not assertions.

Usage: .venv/bin/python bench/sorties.py [--quick] [--time-limit S] [--iterations N] [--smt-limit S]
       (--quick: the two Monte Carlo rows and the 4 ha stand, no simulator flights for the stand)
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from flighttest.adapter import adapter_for  # noqa: E402
from flighttest.mission_items import mission_items  # noqa: E402
from flighttest.sim.config import SimConfig  # noqa: E402
from flighttest.sim.offline import fly_mission  # noqa: E402
from flighttest.sim.vehicle import MissionItem  # noqa: E402
from planner.constraints import Constraints  # noqa: E402
from planner.maps.generators import CLEAR_LAUNCH_XY, forest_map, monte_carlo_map  # noqa: E402
from planner.maps.mapfile import save_map  # noqa: E402
from planner.operations.budget import FlightModel  # noqa: E402
from planner.operations.budget import RTL_RETURN_ALT_M  # noqa: E402
from planner.operations.sortie_smt import smt_sorties  # noqa: E402
from planner.pipeline import plan_mission  # noqa: E402
from planner.operations.sorties import (Route, SortieError, arc_costs, lower_bound_k, plan_sorties,  # noqa: E402
                                        route_cost, viewpoint_stops)
from planner.vehicle.vehicle import VEHICLES  # noqa: E402

LIDAR = Path(__file__).resolve().parents[2] / "shared" / "data" / "lidar"
SMT_MAX_VIEWPOINTS = 30


def cases(quick: bool):
    """(label, proxy maker, constraints, algorithm, homes, reserve, fly on the simulator?)."""
    mc = Constraints(alpha_deg=46, z_min=25, z_max=30)
    small = Constraints(alpha_deg=50, z_min=25, z_max=35)
    forest = Constraints(alpha_deg=60, z_min=30, z_max=40)
    yield "Sec. 4.2 montecarlo:2, optimal 50 deg", lambda: monte_carlo_map(2), small, "optimal", \
        [CLEAR_LAUNCH_XY, (42.0, 42.0)], 0.95, True
    yield "Sec. 4.2 montecarlo:2, optimal", lambda: monte_carlo_map(2), mc, "optimal", \
        [CLEAR_LAUNCH_XY, (42.0, 42.0)], 0.93, True
    yield "Sec. 4.2 montecarlo:3, vwsga+", lambda: monte_carlo_map(3), mc, "vwsga+", \
        [CLEAR_LAUNCH_XY, (42.0, 42.0)], 0.7, True
    yield "forest 4 ha (200 m, 424 trees)", lambda: forest_map(200, 200, 106, 1), forest, "vwsga+", \
        [CLEAR_LAUNCH_XY, (202.0, 202.0)], 0.25, not quick
    if quick:
        return
    yield "forest 16 ha (400 m, 1696 trees)", lambda: forest_map(400, 400, 106, 1), forest, "vwsga+", \
        [CLEAR_LAUNCH_XY, (402.0, 402.0), (-2.0, 402.0), (402.0, -2.0)], 0.25, True
    if (LIDAR / "pycrown_CHM.tif").is_file():
        yield "pycrown LiDAR (CHM + DTM)", _pycrown, None, "vwsga+", None, 0.25, True


def _pycrown():
    from planner.maps.lidar.build import proxy_from_file
    return proxy_from_file(LIDAR / "pycrown_CHM.tif", dtm=LIDAR / "pycrown_DTM.tif").proxy


def smt_baseline(result, proxy, constraints, homes, reserve: float, limit_s: float, k_max: int):
    """The seed's formulation alone (Eq. B.1-B.5, T_max net of the takeoff and landing):
    the fewest K <= k_max for which z3 finds sorties (a K it proves unsatisfiable or
    gives up on is passed over), its routes measured under the energy model. (status,
    K, total s, longest s, least battery at landing, solve s)."""
    model = FlightModel(VEHICLES["mavic2-ea"], result.mission.cruise_speed_ms, result.mission.cruise_speed_ms,
                        reserve)
    stops = viewpoint_stops(result)
    homes_xyz = [[x, y, 0.0] for x, y in homes] if proxy.terrain is None else None
    assert homes_xyz is not None, "the SMT rows run on flat maps"
    arcs = arc_costs(model, homes_xyz, stops, constraints.z_min)
    vertical = model.takeoff(constraints.z_min).energy_j + model.landing(max(constraints.z_min,
                                                                              RTL_RETURN_ALT_M)).energy_j
    t_max = (model.usable_j - vertical) / model.flying_j_per_s(model.cruise_ms)
    started = time.perf_counter()
    for k in range(lower_bound_k(arcs, model.usable_j), min(k_max, stops.n) + 1):
        answer = smt_sorties(stops.xyz, homes_xyz, k, t_max, model.cruise_ms, model.transit_ms, limit_s)
        if answer.routes:
            break
    seconds = time.perf_counter() - started
    if not answer.routes:
        return answer.status, k, math.nan, math.nan, math.nan, seconds
    costs = [route_cost(arcs, Route(h, c)) for h, c in answer.routes]
    return (answer.status, k, sum(t for t, _ in costs), max(t for t, _ in costs),
            min(1.0 - e / model.capacity_j for _, e in costs), seconds)


def simulated(op, proxy) -> tuple[float, float]:
    """(least battery at landing, the simulator's energy / the model's) over the sorties
    flown offline, over the map's terrain (its trees solid)."""
    least, ratio = 1.0, 0.0
    folder = tempfile.TemporaryDirectory()
    map_path = Path(folder.name) / "map.json"
    save_map(proxy, map_path)
    for s in op.sorties:
        raw = mission_items(s.mission, adapter_for("px4")).items
        items = tuple(MissionItem(r.seq, r.frame, r.command, r.current, r.autocontinue, r.param1, r.param2,
                                  r.param3, r.param4, r.x, r.y, r.z) for r in raw)
        config = SimConfig(home_lat_deg=s.mission.launch_lat_deg, home_lon_deg=s.mission.launch_lon_deg,
                           home_amsl_m=s.mission.launch_amsl_m, vehicle=op.vehicle_profile,
                           map_path=str(map_path))
        flown = fly_mission(config, items, timeout_s=4 * 3600.0)
        if "Mission finished" not in flown.texts:
            print(f"  sortie {s.index} did not finish on the simulator: {' / '.join(flown.texts[-3:])}")
        least = min(least, 1.0 - flown.battery_used_pct / 100.0)
        ratio = max(ratio, flown.energy_j / (s.expected_energy_wh * 3600.0))
    folder.cleanup()
    return least, ratio


def mmss(seconds: float) -> str:
    return f"{int(seconds // 60)}:{int(round(seconds % 60)) % 60:02d}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--time-limit", type=float, default=60.0, help="PyVRP's time limit, s (default 60)")
    ap.add_argument("--iterations", type=int, default=2000, help="PyVRP's iterations (default 2000)")
    ap.add_argument("--smt-limit", type=float, default=60.0, help="z3's time limit per K, s (default 60)")
    args = ap.parse_args(argv)
    print(f"{'map':38} {'viewpoints':>10} {'homes':>5} {'reserve':>7} {'solver':>6} {'K':>3} {'bound':>5} "
          f"{'total':>7} {'longest':>7} {'solve s':>8} {'battery':>7} {'sim bat':>7} {'sim/model':>9} {'plan s':>7}")
    for label, make, constraints, algorithm, homes, reserve, fly in cases(args.quick):
        started = time.perf_counter()
        proxy = make()
        if constraints is None:   # above the canopy, as bench/lidar_bench.py plans LiDAR maps
            z_min = math.ceil(proxy.z_top) + 5.0
            constraints = Constraints(alpha_deg=60, z_min=z_min, z_max=z_min + 10.0)
            # The south corners: an RTL straight back at a viewpoint's altitude to the northern ones
            # would cross the sample's ridge below its crest (and be refused).
            xs, ys = proxy.boundary[:, 0], proxy.boundary[:, 1]
            homes = [(float(xs.min()) - 2, float(ys.min()) - 2), (float(xs.max()) + 2, float(ys.min()) - 2)]
        options = {"time_limit": 10.0} if algorithm == "optimal" else None
        result = plan_mission(proxy, constraints, algorithm, launch_xy=homes[0], options=options)
        plan_s = time.perf_counter() - started
        n = result.mission.n
        op = None
        for solver in ["pyvrp"]:
            try:
                op = plan_sorties(result, proxy, constraints, homes, reserve=reserve, solver=solver,
                                  iterations=args.iterations, time_limit_s=args.time_limit)
            except SortieError as exc:
                print(f"{label:38} {n:>10} {len(homes):>5} {reserve:>7.2f} {solver:>6}   -     -  {exc}")
                continue
            model = FlightModel(VEHICLES[op.vehicle_profile], op.cruise_speed_ms, op.transit_speed_ms, reserve)
            battery = min(s.battery_at_landing for s in op.sorties)
            sim, ratio = simulated(op, proxy) if fly else (math.nan, math.nan)
            assert all(model.battery_after(model.mission(s.mission)) >= reserve for s in op.sorties)
            print(f"{label:38} {n:>10} {len(homes):>5} {reserve:>7.2f} {solver:>6} {op.k:>3} {op.lower_bound_k:>5} "
                  f"{mmss(op.total_time_s):>7} {mmss(op.longest_s):>7} {op.solve_s:>8.1f} {battery:>7.1%} "
                  f"{sim:>7.1%} {ratio:>9.3f} {plan_s:>7.1f}", flush=True)
        if n <= SMT_MAX_VIEWPOINTS and proxy.terrain is None:
            status, k, total, longest, battery, seconds = smt_baseline(result, proxy, constraints, homes, reserve,
                                                                       args.smt_limit, op.k + 1 if op else 4)
            note = "" if not battery < reserve else "  (fits Eq. B.4; overdraws the energy model)"
            print(f"{label:38} {n:>10} {len(homes):>5} {reserve:>7.2f} {'smt':>6} {k:>3} {'':>5} "
                  f"{mmss(total) if total == total else '-':>7} {mmss(longest) if longest == longest else '-':>7} "
                  f"{seconds:>8.1f} {battery:>7.1%} {'':>7} {'':>9} {'':>7}  z3: {status}{note}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
