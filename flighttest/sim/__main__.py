"""`python -m flighttest.sim`: run one embedded SITL until SIGTERM."""
from __future__ import annotations

import argparse
import sys

from .config import AUTOPILOTS, FIRMWARES, STREAM_BUDGET_HZ, VEHICLES, SimConfig, SimConfigError, parse_fault, parse_home, parse_param, parse_wind
from .gcs_link import DEFAULT_GCS, format_gcs, parse_gcs
from .runner import main_ready_line, run


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m flighttest.sim",
        description="Embedded MAVLink SITL (PX4 or ArduCopter persona). Binds its own UDP port "
        "(printed on its READY line) and sends to udp 127.0.0.1:PORT (connect MAVSDK with "
        "udpin://127.0.0.1:PORT), or with --port 0 answers the first ground station that sends to "
        "its own port (connect MAVSDK with udpout://127.0.0.1:<READY port>).")
    parser.add_argument("--port", type=int, default=14540,
                        help="UDP port the ground station listens on; 0: answer the first one that calls")
    parser.add_argument("--bind-port", type=int, default=0, help="the simulator's own UDP port (0: any free one)")
    parser.add_argument("--sysid", type=int, default=1, help="MAVLink system id of the vehicle (1..254)")
    parser.add_argument("--speedup", type=float, default=1.0, help="vehicle seconds per wall second")
    parser.add_argument("--stream-budget", type=float, default=STREAM_BUDGET_HZ, metavar="HZ",
                        help="wall messages per second all periodic streams may total; above it every "
                        "stream is thinned by one factor (default %(default)g)")
    parser.add_argument("--home", default="47.397742,8.545594,488.0", help="LAT,LON,AMSL of home")
    parser.add_argument("--vehicle", default="mavic2-ea", help=f"profile: {', '.join(VEHICLES)}")
    parser.add_argument("--wind", default="0@0", help="SPEED@FROM_DEG[~GUST], m/s and compass degrees")
    parser.add_argument("--fault", action="append", default=[],
                        help="KIND@AT_S[:duration=S][:value=V]; KIND one of battery_low, gps_loss, "
                        "link_loss (both ways; value=1: uplink only), motor_failure; AT_S is vehicle time after arming")
    parser.add_argument("--seed", type=int, default=0, help="random seed (gusts)")
    parser.add_argument("--autopilot", default="px4", choices=AUTOPILOTS,
                        help="the autopilot it speaks as: px4 (PX4 modes, streams on) or ardupilot "
                        "(ArduCopter modes, streams off until requested, mission item 0 = home)")
    parser.add_argument("--param", action="append", default=[],
                        help="NAME=VALUE: set an autopilot parameter at boot (as a defaults file does)")
    parser.add_argument("--firmware", default="", choices=("", *sorted({f for fs in FIRMWARES.values() for f in fs})),
                        help="the autopilot version whose parameter table it has (PX4: v1.16, the default, or main; "
                        "ArduCopter: 4.6, the default, or 4.7-dev)")
    parser.add_argument("--gcs", default=format_gcs(DEFAULT_GCS), metavar="udp://HOST:PORT|none",
                        help="the ground-station link, as PX4 SITL's: heartbeat, telemetry at PX4's normal-mode "
                        "rates, missions, parameters and commands (default %(default)s; none: off)")
    parser.add_argument("--map", default="", metavar="MAP.json",
                        help="a map whose polyhedra are solid: flying into one is a crash (a collision)")
    return parser


def parse_config(argv: list[str] | None = None) -> SimConfig:
    args = build_parser().parse_args(argv)
    lat, lon, alt = parse_home(args.home)
    return SimConfig(home_lat_deg=lat, home_lon_deg=lon, home_amsl_m=alt, port=args.port,
                     speedup=args.speedup, vehicle=args.vehicle, wind=parse_wind(args.wind),
                     faults=tuple(parse_fault(f) for f in args.fault), seed=args.seed,
                     autopilot=args.autopilot, params=tuple(parse_param(p) for p in args.param),
                     system_id=args.sysid, bind_port=args.bind_port, map_path=args.map,
                     stream_budget_hz=args.stream_budget, firmware=args.firmware, gcs=_gcs(args.gcs))


def _gcs(text: str) -> tuple[str, int] | None:
    try:
        return parse_gcs(text)
    except ValueError as exc:
        raise SimConfigError(f"--gcs: {exc}") from None


def main(argv: list[str] | None = None) -> int:
    try:
        return run(parse_config(argv), announce=main_ready_line)
    except SimConfigError as exc:   # bad options, or a port it cannot bind
        print(f"python -m flighttest.sim: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
