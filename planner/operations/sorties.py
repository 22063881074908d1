"""Sorties under an endurance budget (the seed's Appendix B): a planned mission's
viewpoints split into flights from home points that each fit one battery.

The seed assigns the viewpoints V to K subsets V^k (Eq. B.1), each flown from a home
H^k (Eq. B.3) within t_k = 2 h_k / v_h + d_k / v_s < T_max (Eq. B.4), minimising the
total time (Eq. B.5) and the number of flights (Eq. B.6). Here the budget is the
battery's: every arc costs the time and the energy planner/operations/budget.py gives it under
the vehicle's energy model (the embedded SITL's battery model) — the takeoff climb at
home and the transit to the first viewpoint, the legs between viewpoints, each stop's
hold, the return and the descent at home — and a sortie may draw all but the landing
reserve. This is a multi-depot vehicle routing problem with a route duration limit,
solved by PyVRP: homes are depots, viewpoints clients (their hold's energy as service),
an arc's "distance" is its time in centiseconds (the objective, Eq. B.5) and its
"duration" its energy in joules, with the usable energy as every route's
shift_duration. k="auto" adds a fixed cost per sortie above any sortie's time, so the
fewest sorties come first (Eq. B.6) and the least total time among them; an int k asks
for exactly k (a bonus on every viewpoint-to-viewpoint arc makes each route worth
opening). The search runs a fixed number of iterations from a fixed seed, so a plan
is reproducible (a time limit stops it early on very large instances).

Each route becomes a Mission: takeoff at its home, its viewpoints in order with their
holds and stills, RTL home; the parent's camera, the fence round the area and the
home, and every leg cleared from the polyhedra and kept in the fence as plan_mission
does (planner/mission/saferoute.py). Its time and energy are measured again on that mission;
where a repair made a sortie overdraw, the routes are solved again under a budget
tightened by the overdraw. solver="smt" solves the seed's own formulation instead
(planner/operations/sortie_smt.py; small instances).

Several vehicles flying at once (`vehicles`) fly the same sorties with start times:
each vehicle takes the next sortie when its last has landed and the battery is
swapped; every sortie's planned trajectory is checked against those already
scheduled (planner/operations/separation.py) and its start put back until no two vehicles come
within 10 m horizontally and 5 m vertically.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..constraints import Constraints
from ..geometry.geodesy import enu_to_geodetic
from ..geometry.proxy import ProxyError, ProxyMap
from ..geometry.terrain import carried, follow_terrain, ground_amsl
from ..mission.mission import Mission
from ..mission.missionbuild import fence_polygon, mission_from_waypoints
from ..mission.missionfile import MissionError, check_mission
from ..mission.saferoute import FlightPath, make_clear
from ..pipeline import PlanResult, check_launch
from ..vehicle.vehicle import VEHICLES, VehicleProfile
from ..viewpoints.algorithms import algorithm as registered
from .budget import RTL_RETURN_ALT_M, FlightModel
from .operation import Home, Operation, OperationError, Sortie
from .separation import PAD_LEAD_S, TIMING_FLOOR_S, conflicts, pair, track, window

SOLVERS = ("pyvrp", "smt")
DEFAULT_RESERVE = 0.25
DEFAULT_ITERATIONS = 2000
DEFAULT_TIME_LIMIT_S = 60.0
SWAP_S = 180.0          # a battery swap and pre-flight check between two sorties of one vehicle
STAGGER_STEP_S = 10.0   # how far a start is put back at a time to resolve a planned conflict
MAX_REPLANS = 6
CENTISECONDS = 100.0


class SortieError(OperationError):
    """A plan that cannot be split as asked; the message says why (the budget, the
    viewpoint or the option at fault)."""


@dataclass(frozen=True)
class Stops:
    """The viewpoints to visit: `xyz` (n, 3) local x, y and height above the map
    origin's ground (AMSL - ground), `hold_s` (n,) each stop's hold, `waypoint` (n,)
    the index of each among the parent mission's waypoints."""

    xyz: np.ndarray
    hold_s: np.ndarray
    waypoint: np.ndarray

    @property
    def n(self) -> int:
        return len(self.xyz)


@dataclass(frozen=True)
class Arcs:
    """Costs the solvers see, homes first then stops: time_s[i, j] and energy_j[i, j]
    of flying from node i to node j (a home -> stop arc includes the takeoff; a stop ->
    home arc the return and landing), and each stop's hold."""

    time_s: np.ndarray
    energy_j: np.ndarray
    service_s: np.ndarray
    service_j: np.ndarray
    homes: int


@dataclass(frozen=True)
class Route:
    home: int                  # index into the homes
    stops: tuple[int, ...]     # indices into the Stops, in flying order


def viewpoint_stops(result: PlanResult) -> Stops:
    """The parent mission's waypoints that are the plan's viewpoints (not transit
    waypoints added for clearance or the terrain), with their holds."""
    mission, origin_ground = result.mission, result.mission.meta.get("origin", [0, 0, None])[2]
    ground0 = mission.launch_amsl_m if origin_ground is None else float(origin_ground)
    planned = {tuple(np.round(p, 6)) for p in np.asarray(result.viewpoints.points, float).reshape(-1, 3)}
    index = [i for i, w in enumerate(mission.waypoints) if tuple(np.round([w.x, w.y, w.z], 6)) in planned]
    if not index:
        raise SortieError(f"mission {mission.name}: no viewpoint to split into sorties")
    w = [mission.waypoints[i] for i in index]
    return Stops(np.array([[p.x, p.y, p.alt_amsl_m - ground0] for p in w]), np.array([p.hold_s for p in w]),
                 np.array(index))


def arc_costs(model: FlightModel, homes_xyz: np.ndarray, stops: Stops, takeoff_m: float) -> Arcs:
    """Every arc's time and energy under `model` (takeoff to `takeoff_m` above home)."""
    homes_xyz = np.asarray(homes_xyz, float).reshape(-1, 3)
    h, n = len(homes_xyz), stops.n
    nodes = np.vstack([homes_xyz, stops.xyz])
    dxy = np.hypot(nodes[None, :, 0] - nodes[:, None, 0], nodes[None, :, 1] - nodes[:, None, 1])
    dz = nodes[None, :, 2] - nodes[:, None, 2]
    t = np.zeros((h + n, h + n))
    e = np.zeros((h + n, h + n))
    t[h:, h:], e[h:, h:] = model.legs(dxy[h:, h:], dz[h:, h:], model.cruise_ms)
    np.fill_diagonal(t, 0.0)
    np.fill_diagonal(e, 0.0)
    takeoff = model.takeoff(takeoff_m)
    out_t, out_e = model.legs(dxy[:h, h:], dz[:h, h:] - takeoff_m, model.transit_ms, 180.0)
    t[:h, h:], e[:h, h:] = out_t + takeoff.time_s, out_e + takeoff.energy_j
    # RTL: up to the return altitude if lower, straight back, the descent (planner/operations/budget.py inbound).
    up = np.maximum(stops.xyz[:, 2][:, None], homes_xyz[:, 2][None, :] + RTL_RETURN_ALT_M)   # (n, h)
    climb_t, climb_e = model.legs(np.zeros_like(up), up - stops.xyz[:, 2][:, None], model.transit_ms)
    back_t, back_e = model.legs(dxy[h:, :h], np.zeros_like(up), model.transit_ms, 180.0)
    land = [[model.landing(u - homes_xyz[j, 2]) for j, u in enumerate(row)] for row in up]
    t[h:, :h] = climb_t + back_t + np.array([[c.time_s for c in row] for row in land]).reshape(n, h)
    e[h:, :h] = climb_e + back_e + np.array([[c.energy_j for c in row] for row in land]).reshape(n, h)
    hold = np.array([model.stop(s) for s in stops.hold_s])
    return Arcs(t, e, np.array([c.time_s for c in hold]), np.array([c.energy_j for c in hold]), h)


def lower_bound_k(arcs: Arcs, budget_j: float) -> int:
    """ceil(total work / budget): every stop is entered once, by its cheapest arc at
    best, and held; no sortie draws more than the budget."""
    h = arcs.homes
    into = arcs.energy_j[:, h:].copy()
    into[h:][np.diag_indices(len(into) - h)] = np.inf
    work = float(into.min(axis=0).sum() + arcs.service_j.sum())
    return max(1, math.ceil(work / budget_j - 1e-9))


def route_cost(arcs: Arcs, route: Route) -> tuple[float, float]:
    """(time s, energy J) of a route on the arcs."""
    h = arcs.homes
    nodes = [route.home, *(h + s for s in route.stops), route.home]
    legs = list(zip(nodes[:-1], nodes[1:]))
    held = [arcs.service_s[s] for s in route.stops], [arcs.service_j[s] for s in route.stops]
    return (sum(arcs.time_s[a, b] for a, b in legs) + sum(held[0]),
            sum(arcs.energy_j[a, b] for a, b in legs) + sum(held[1]))


def solve_pyvrp(arcs: Arcs, budget_j: float, caps: Sequence[int], *, exact: bool, iterations: int,
                time_limit_s: float, seed: int) -> list[Route] | None:
    """Routes from the homes (at most caps[h] from home h) covering every stop within
    `budget_j` each; exact: use every route allowed; None when PyVRP finds no
    feasible solution."""
    from pyvrp import Client, Depot, Location, ProblemData, VehicleType, solve
    from pyvrp.stop import MaxIterations, MaxRuntime, MultipleCriteria

    h, n = arcs.homes, len(arcs.service_j)
    distance = np.ceil(arcs.time_s * CENTISECONDS).astype(np.int64)
    duration = np.ceil(arcs.energy_j).astype(np.int64)
    # Above any one sortie's time: worth more than any time saved by flying one more sortie.
    big = int(math.ceil(budget_j / 10.0 * CENTISECONDS)) + int(distance.max())
    if exact:
        distance[h:, h:] += big
        np.fill_diagonal(distance, 0)
    data = ProblemData(
        [Location(0.0, 0.0) for _ in range(h + n)],
        [Client(location=h + i, service_duration=int(math.ceil(arcs.service_j[i]))) for i in range(n)],
        [Depot(location=j) for j in range(h)],
        [VehicleType(num_available=int(caps[j]), start_depot=j, end_depot=j, fixed_cost=0 if exact else big,
                     shift_duration=int(math.floor(budget_j)), name=f"home{j}") for j in range(h) if caps[j] > 0],
        [distance], [duration])
    used = [j for j in range(h) if caps[j] > 0]
    stop = MultipleCriteria([MaxIterations(iterations), MaxRuntime(time_limit_s)])
    best = solve(data, stop, seed=seed, collect_stats=False, display=False).best
    if not (best.is_feasible() and best.is_complete()):
        return None
    return [Route(used[r.vehicle_type()], tuple(a.idx for a in r if a.is_client())) for r in best.routes()]


def plan_sorties(result: PlanResult, proxy: ProxyMap, constraints: Constraints, homes, *,
                 vehicle: str | VehicleProfile = "mavic2-ea", cruise_speed_ms: float | None = None,
                 transit_speed_ms: float | None = None, reserve: float = DEFAULT_RESERVE, k: int | str = "auto",
                 vehicles: int = 1, solver: str = "pyvrp", iterations: int = DEFAULT_ITERATIONS,
                 time_limit_s: float = DEFAULT_TIME_LIMIT_S, seed: int = 0, swap_s: float = SWAP_S,
                 name: str | None = None) -> Operation:
    """Split `result` (planned on `proxy` under `constraints`) into sorties from
    `homes` ((x, y) or (name, x, y) in the map's local frame) that each land with
    `reserve` of the `vehicle`'s battery; see the module's docstring.

    cruise_speed_ms: the survey speed v_s (default the mission's); transit_speed_ms:
    v_h to the first viewpoint and back (default v_s; not above it, as a mission
    carries one speed). k: "auto" (fewest that fit) or an int (exactly k; refused
    when k cannot fit). vehicles: how many fly at once (k "auto" then gives at least
    that many sorties). Raises SortieError naming what does not fit."""
    profile = _profile(vehicle)
    mission = result.mission
    v_s = mission.cruise_speed_ms if cruise_speed_ms is None else float(cruise_speed_ms)
    v_h = v_s if transit_speed_ms is None else float(transit_speed_ms)
    if v_h > v_s + 1e-9:
        raise SortieError(f"transit speed {v_h:g} m/s is above the survey speed {v_s:g} m/s: a mission file "
                          "carries one cruise speed, so a faster transit would not be flown")
    try:
        model = FlightModel(profile, v_s, v_h, reserve)
    except ValueError as exc:
        raise SortieError(str(exc)) from None
    if solver not in SOLVERS:
        raise SortieError(f"solver must be one of {', '.join(SOLVERS)}, got {solver!r}")
    if not (isinstance(vehicles, int) and vehicles >= 1):
        raise SortieError(f"vehicles must be a positive integer, got {vehicles!r}")
    if not (k == "auto" or (isinstance(k, int) and not isinstance(k, bool) and k >= 1)):
        raise SortieError(f"k must be 'auto' or a positive integer, got {k!r}")
    algo = registered(result.stats.get("algorithm", mission.algorithm))
    if algo.ordered or mission.capture.mode == "distance":
        raise SortieError(f"{mission.algorithm} flies transects in order; sorties split viewpoint plans "
                          "(vwsga, vwsga-capped, vwsga+, optimal)")
    home_list = _homes(homes, proxy)
    stops = viewpoint_stops(result)
    ground0 = proxy.origin.ground_amsl_m
    homes_xyz = np.array([[hm.x, hm.y, hm.amsl_m - ground0] for hm in home_list])
    arcs = arc_costs(model, homes_xyz, stops, constraints.z_min)
    usable = model.usable_j
    _check_singles(arcs, stops, usable, home_list, mission)
    bound = lower_bound_k(arcs, usable)
    if isinstance(k, int) and k > stops.n:
        raise SortieError(f"{k} sorties need at least {k} viewpoints; the plan has {stops.n}")
    cap = min(constraints.z_max, constraints.ceiling_agl) if algo.windowed else constraints.ceiling_agl
    cap_name = "z_max" if algo.windowed and constraints.z_max <= constraints.ceiling_agl else "the ceiling"

    budget, solve_s = usable, 0.0
    for _ in range(MAX_REPLANS):
        started = time.perf_counter()
        routes = _routes(arcs, budget, k, vehicles, bound, solver, stops, homes_xyz, model, iterations,
                         time_limit_s, seed, constraints.z_min)
        solve_s += time.perf_counter() - started
        if routes is None:
            wanted = f"{k} sorties" if isinstance(k, int) else "the sorties"
            tightened = (f" (its earlier routes overdrew the energy model, so the budget was tightened to "
                         f"{budget / 3600:.1f} Wh)" if budget < usable else "")
            raise SortieError(f"{wanted} cannot cover the {stops.n} viewpoints within the budget of "
                              f"{usable / 3600:.1f} Wh a sortie ({1 - reserve:.0%} of the {profile.name}'s "
                              f"{profile.battery_capacity_wh:g} Wh): {solver} found no feasible split{tightened}; "
                              f"the lower bound is {bound} sorties (total work / budget)")
        built = [_sortie_mission(result, proxy, constraints, stops, r, home_list[r.home], i + 1, cap, cap_name,
                                 v_s) for i, r in enumerate(routes)]
        costs = [model.mission(m) for m in built]
        worst = max(c.energy_j for c in costs)
        if worst <= usable * (1 + 1e-9):
            break
        budget *= usable / worst * 0.99   # a repair lengthened a sortie: solve again with less to spend
    else:
        raise SortieError(f"the sorties' clearance repairs keep overdrawing the budget ({worst / 3600:.1f} Wh "
                          f"against {usable / 3600:.1f} Wh) after {MAX_REPLANS} tries")
    visited = sorted(s for r in routes for s in r.stops)
    assert visited == list(range(stops.n)), "the sorties must visit every viewpoint exactly once"
    times = [c.time_s for c in costs]
    starts, vehicle_of, least = schedule(model, built, times, vehicles, swap_s)
    order = sorted(range(len(routes)), key=lambda i: (starts[i], i))
    sorties = tuple(
        Sortie(index=n + 1, vehicle=vehicle_of[i] + 1, home=home_list[routes[i].home].name, start_s=starts[i],
               mission=dataclasses.replace(built[i], name=f"{built[i].name}-{n + 1:02d}"),
               viewpoints=tuple(int(stops.waypoint[s]) for s in routes[i].stops),
               expected_time_s=float(costs[i].time_s), expected_energy_wh=float(costs[i].energy_j) / 3600.0,
               battery_at_landing=float(model.battery_after(costs[i])), distance_m=float(costs[i].distance_m))
        for n, i in enumerate(order))
    return Operation(
        name=name or f"{mission.name}-sorties", algorithm=mission.algorithm, homes=tuple(home_list),
        vehicles=vehicles, sorties=sorties, t_max_s=usable / model.flying_j_per_s(v_s), reserve=reserve,
        lower_bound_k=bound, solver=solver, solve_s=solve_s, least_separation_m=least,
        vehicle_profile=profile.name, cruise_speed_ms=v_s, transit_speed_ms=v_h, energy_budget_wh=usable / 3600.0)


def schedule(model: FlightModel, missions: list[Mission], times: list[float], vehicles: int,
             swap_s: float = SWAP_S) -> tuple[list[float], list[int], float | None]:
    """Start times and vehicles of the sorties, and the least planned separation.

    Longest sorties first, each to the vehicle free soonest (one vehicle: all in turn,
    `swap_s` apart); then, in order of start, each sortie's start is put back by
    STAGGER_STEP_S until its planned track has no conflict with any scheduled before
    it (planner/operations/separation.py) — at worst until they have all landed."""
    free, queue, vehicle_of = [0.0] * vehicles, [[] for _ in range(vehicles)], [0] * len(missions)
    for i in sorted(range(len(missions)), key=lambda i: (-times[i], i)):
        v = min(range(vehicles), key=lambda v: (free[v], v))
        vehicle_of[i] = v
        queue[v].append(i)
        free[v] += times[i] + swap_s
    ready, position, starts, fixed, owners = [0.0] * vehicles, [0] * vehicles, [0.0] * len(missions), [], []
    while any(position[v] < len(queue[v]) for v in range(vehicles)):
        v = min((v for v in range(vehicles) if position[v] < len(queue[v])), key=lambda v: (ready[v], v))
        i = queue[v][position[v]]
        start = ready[v]
        others = [f for f, owner in zip(fixed, owners) if owner != v]   # a vehicle never meets itself
        latest = max((f.end_s + float(window(f.end_s)) + TIMING_FLOOR_S + PAD_LEAD_S for f in others),
                     default=start)
        # (a later start also stands longer on the pad before it: the track is made again)
        while start <= latest and any(pair(track(model, missions[i], start), f)[0] is not None for f in others):
            start += STAGGER_STEP_S
        starts[i] = start
        fixed.append(track(model, missions[i], start))
        owners.append(v)
        ready[v] = start + times[i] + swap_s
        position[v] += 1
    remaining, least = conflicts(fixed, owners)
    assert not remaining, "staggered starts must leave no planned conflict"
    return [float(t) for t in starts], vehicle_of, least


# ----------------------------------------------------------------------------- helpers

def _routes(arcs: Arcs, budget: float, k, vehicles: int, bound: int, solver: str, stops: Stops,
            homes_xyz: np.ndarray, model: FlightModel, iterations: int, time_limit_s: float,
            seed: int, takeoff_m: float) -> list[Route] | None:
    """The solver's routes: the fewest that fit (at least `vehicles`) or exactly k."""
    h = arcs.homes
    if solver == "smt":
        from .sortie_smt import solve_smt
        found = solve_smt(stops, homes_xyz, model, budget, k=k if isinstance(k, int) else None,
                          time_limit_s=time_limit_s, takeoff_m=takeoff_m,
                          at_least=max(vehicles, lower_bound_k(arcs, budget)))
        return None if found is None else [Route(home, order) for home, order in found]
    if k == "auto":
        routes = _fewest(arcs, budget, bound, iterations, time_limit_s, seed)
        if routes is None or len(routes) >= vehicles or vehicles > len(arcs.service_j):
            return routes
        k = vehicles
    if h == 1:
        return solve_pyvrp(arcs, budget, [k], exact=True, iterations=iterations, time_limit_s=time_limit_s,
                           seed=seed)
    # Several homes: share the k sorties among them as the fewest-sortie split uses them.
    fewest = _fewest(arcs, budget, bound, iterations, time_limit_s, seed)
    served = np.bincount([r.home for r in fewest], minlength=h) if fewest else np.ones(h)
    return solve_pyvrp(arcs, budget, _share(k, served), exact=True, iterations=iterations,
                       time_limit_s=time_limit_s, seed=seed)


def _fewest(arcs: Arcs, budget: float, bound: int, iterations: int, time_limit_s: float,
            seed: int) -> list[Route] | None:
    """The fewest sorties PyVRP finds, with room for up to twice the bound (and more
    when that does not fit) from every home."""
    n = len(arcs.service_j)
    room = min(n, 2 * bound + 2)
    while True:
        routes = solve_pyvrp(arcs, budget, [room] * arcs.homes, exact=False, iterations=iterations,
                             time_limit_s=time_limit_s, seed=seed)
        if routes is not None or room >= n:
            return routes
        room = min(n, 2 * room)


def _share(k: int, weights) -> list[int]:
    """k split over the homes in proportion to `weights` (largest remainders)."""
    w = np.asarray(weights, float)
    w = w / w.sum() if w.sum() > 0 else np.full(len(w), 1 / len(w))
    raw = k * w
    caps = np.floor(raw).astype(int)
    for j in np.argsort(-(raw - caps), kind="stable")[: k - caps.sum()]:
        caps[j] += 1
    return caps.tolist()


def _check_singles(arcs: Arcs, stops: Stops, usable: float, homes: list[Home], mission: Mission) -> None:
    """Refuse a viewpoint that no home can reach, hold and return from within the budget."""
    h = arcs.homes
    alone = arcs.energy_j[:h, h:] + arcs.energy_j[h:, :h].T + arcs.service_j[None, :]
    best = alone.min(axis=0)
    worst = int(np.argmax(best))
    if best[worst] > usable:
        w = mission.waypoints[int(stops.waypoint[worst])]
        home = homes[int(np.argmin(alone[:, worst]))]
        raise SortieError(f"waypoint {int(stops.waypoint[worst])} at ({w.x:.1f}, {w.y:.1f}, {w.z:.1f} m AGL) alone "
                          f"needs {best[worst] / 3600:.1f} Wh from the nearest home {home.name}, more than a "
                          f"sortie's budget of {usable / 3600:.1f} Wh: add a home nearer to it or lower the reserve")


def _sortie_mission(result: PlanResult, proxy: ProxyMap, constraints: Constraints, stops: Stops, route: Route,
                    home: Home, number: int, cap: float, cap_name: str, cruise_ms: float) -> Mission:
    """The route as a Mission from its home, cleared, fenced and checked as plan_mission
    does, with the parent's holds, stills and camera at its viewpoints."""
    parent = result.mission
    launch = (home.x, home.y)
    index = np.array(route.stops)
    agl = np.array([[w.x, w.y, w.z] for w in (parent.waypoints[int(stops.waypoint[s])] for s in index)])
    what = f"sortie {number} from {home.name}"
    path = FlightPath(np.asarray(launch, float), constraints.z_min, agl, index, "rtl", cruise_ms=cruise_ms)
    fence = fence_polygon(proxy, launch)
    path, _ = make_clear(path, proxy, constraints.clearance, cap=cap, cap_name=cap_name, what=what, fence=fence)
    flown, source = path.waypoints, np.asarray(path.source)
    if proxy.terrain is not None:
        flown, added = follow_terrain(proxy.terrain, flown, ceiling_agl=constraints.ceiling_agl, home_xy=launch)
        source = carried(source, added, -1)
    mission = mission_from_waypoints(flown, result.viewpoints, proxy, constraints, launch_xy=launch,
                                     takeoff_alt_agl=path.takeoff_alt, cruise_speed_ms=cruise_ms, end="rtl",
                                     name=f"{parent.name}-{home.name}")
    try:
        check_mission(mission, ceiling_agl=constraints.ceiling_agl, geofence=fence, origin=proxy.origin,
                      terrain=proxy.terrain)
    except MissionError as exc:
        raise SortieError(f"{what} refused: {exc}") from None
    waypoints = tuple(w if s < 0 else dataclasses.replace(
        w, hold_s=parent.waypoints[int(stops.waypoint[s])].hold_s, photo=parent.waypoints[int(stops.waypoint[s])].photo,
        acceptance_m=parent.waypoints[int(stops.waypoint[s])].acceptance_m) for w, s in zip(mission.waypoints, source))
    meta = {**mission.meta, "sortie": {"home": home.name, "viewpoints": [int(stops.waypoint[s]) for s in index]},
            "transit_waypoints": [int(i) for i in np.flatnonzero(source < 0)]}
    return dataclasses.replace(mission, waypoints=waypoints, camera=parent.camera, capture=parent.capture, meta=meta)


def _homes(homes, proxy: ProxyMap) -> list[Home]:
    """Home points as Homes (named H1, H2, ... unless named), each checked as a launch point."""
    out = []
    if not homes:
        raise SortieError("at least one home point is needed")
    for i, h in enumerate(homes):
        name, xy = (h[0], h[1:]) if len(h) == 3 else (f"H{i + 1}", h)
        try:
            x, y = check_launch(proxy, xy)
        except ProxyError as exc:
            raise SortieError(f"home {name}: {exc}") from None
        amsl = float(ground_amsl(proxy.terrain, proxy.origin.ground_amsl_m, [(x, y)])[0])
        lat, lon, _ = enu_to_geodetic(proxy.origin, np.array([[x, y, amsl - proxy.origin.ground_amsl_m]]))[0]
        out.append(Home(str(name), x, y, float(lat), float(lon), amsl))
    if len({h.name for h in out}) != len(out):
        raise SortieError(f"home names must differ, got {', '.join(h.name for h in out)}")
    return out


def _profile(vehicle: str | VehicleProfile) -> VehicleProfile:
    if isinstance(vehicle, VehicleProfile):
        return vehicle
    if vehicle not in VEHICLES:
        raise SortieError(f"vehicle {vehicle!r} is unknown; known: {', '.join(VEHICLES)}")
    return VEHICLES[vehicle]
