"""What to simulate: vehicle profiles, wind, faults and the run configuration.

Everything here is an immutable value; the command line (`python -m flighttest.sim`)
and `SitlProcess` both go through `to_argv` / `parse_*` so the two never disagree.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from planner.vehicle.vehicle import VEHICLES, VehicleProfile   # the planner budgets with the same profiles
from planner.vehicle.vehiclefile import VehicleFileError, is_vehicle_file, vehicle_profile

DEFAULT_GCS = ("127.0.0.1", 14550)   # PX4 SITL's ground-station port, where QGroundControl listens
# How the simulator's STATUSTEXT begins when a ground station takes the flight over
# (flighttest.sim.gcs_link); the harness records it as a gcs_command event.
GCS_TEXT = "GCS: "
FAULT_KINDS = ("battery_low", "gps_loss", "link_loss", "motor_failure")
AUTOPILOTS = ("px4", "ardupilot")   # the MAVLink personas (flighttest.sim.persona)
# The versions whose parameter tables each persona holds (flighttest.sim.params).
FIRMWARES = {"px4": ("v1.16", "main"), "ardupilot": ("4.6", "4.7-dev")}
UPLINK_ONLY = 1.0   # link_loss `value` that cuts the uplink alone (the downlink keeps flowing)


class SimConfigError(ValueError):
    """A simulator option is malformed or out of range; the message names it."""


SPEEDUP_RANGE = (0.1, 1000.0)   # sim seconds per wall second the simulator can be asked for
# Messages per wall second one simulator's periodic streams may total: what a Python
# ground station takes in for one vehicle (MAVSDK hands every message to Python through
# one callback thread per connection, which must win the GIL from the harness's own work;
# a queue that backs up is dropped from, heartbeats and command results too). A harness
# flying K vehicles at once gives each simulator a K-th of it.
STREAM_BUDGET_HZ = 1500.0
MAX_WIND_MS = 60.0   # beyond a hurricane's 1-minute mean; no multirotor flies in it


@dataclass(frozen=True)
class Wind:
    """Steady wind plus seeded gusts. `direction_deg` is where the wind blows FROM
    (compass, 0 = north, 90 = east), as a weather report gives it."""

    speed_ms: float = 0.0
    direction_deg: float = 0.0
    gust_ms: float = 0.0

    def __post_init__(self) -> None:
        for name in ("speed_ms", "gust_ms"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= MAX_WIND_MS):
                raise SimConfigError(f"wind {name} must be within 0..{MAX_WIND_MS:g} m/s, got {value!r}")
        if not math.isfinite(self.direction_deg):
            raise SimConfigError(f"wind direction_deg must be finite, got {self.direction_deg!r}")


MAX_FAULT_S = 86_400.0   # a day of vehicle time: longer than any battery lasts


@dataclass(frozen=True)
class Fault:
    """A fault injected at `at_s` seconds of vehicle time after the first arming.

    The fault clock stands at 0 until the vehicle arms, so `at_s=0` means "present
    from boot" (e.g. `Fault("gps_loss", at_s=0)` makes arming fail).
    - battery_low: the state of charge drops to `value` % (default: BAT_CRIT_THR,
      which makes the PX4-like failsafe return to launch; BAT_EMERGEN_THR, 2 points
      or about 30 s of flight lower, lands wherever the vehicle is).
    - gps_loss: no GPS fix for `duration_s` (None: for good).
    - link_loss: the radio link is cut both ways for `duration_s` (None: for good): no
      telemetry reaches the ground station and nothing it sends reaches the vehicle,
      whose data-link-loss failsafe (NAV_DLL_ACT after COM_DL_LOSS_T) acts on the
      silent uplink. `value=1` (UPLINK_ONLY) cuts only the uplink: telemetry flows on.
    - motor_failure: one motor stops; the quadrotor cannot hold altitude.
    """

    kind: str
    at_s: float
    duration_s: float | None = None
    value: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise SimConfigError(f"fault kind {self.kind!r} is not one of {', '.join(FAULT_KINDS)}")
        if not (math.isfinite(self.at_s) and 0.0 <= self.at_s <= MAX_FAULT_S):
            raise SimConfigError(f"fault {self.kind} at_s must be within 0..{MAX_FAULT_S:g} s, got {self.at_s!r}")
        if self.duration_s is not None and not (math.isfinite(self.duration_s) and 0 < self.duration_s <= MAX_FAULT_S):
            raise SimConfigError(f"fault {self.kind} duration_s must be within (0, {MAX_FAULT_S:g}] s, "
                                 f"got {self.duration_s!r}")
        if self.value is not None and not (math.isfinite(self.value) and 0.0 <= self.value <= 100.0):
            raise SimConfigError(f"fault {self.kind} value must be a percentage 0..100, got {self.value!r}")

    def active(self, fault_clock_s: float) -> bool:
        """Whether the fault is present at this fault-clock time."""
        if fault_clock_s < self.at_s:
            return False
        return self.duration_s is None or fault_clock_s < self.at_s + self.duration_s


@dataclass(frozen=True)
class SimConfig:
    """One simulator instance.

    The simulator binds its own UDP port first (`bind_port`; 0: the kernel picks a free
    one, which it reports on its READY line), so no other process can be handed it.
    `port` says whom it talks to: a ground station listening on 127.0.0.1:`port`
    (MAVSDK `udpin://127.0.0.1:<port>`, as PX4 SITL's API link pushes), or, with 0, the
    first ground station that sends to the simulator's own port (MAVSDK
    `udpout://127.0.0.1:<bound port>`); either way it answers that one peer only.
    `system_id` is its MAVLink system id: each instance a harness runs gets its own, so
    a ground station can tell its vehicle's messages from any other's."""

    home_lat_deg: float = 47.397742
    home_lon_deg: float = 8.545594
    home_amsl_m: float = 488.0
    port: int = 14540
    speedup: float = 1.0
    vehicle: str = "mavic2-ea"
    wind: Wind = field(default_factory=Wind)
    faults: tuple[Fault, ...] = ()
    seed: int = 0
    autopilot: str = "px4"          # the persona it speaks as: "px4" | "ardupilot"
    params: tuple[tuple[str, float], ...] = ()   # parameters set at boot (a defaults file)
    system_id: int = 1              # MAVLink system id (1..254; 255 is a GCS's by convention)
    bind_port: int = 0              # the simulator's own UDP port; 0: any free one
    map_path: str = ""              # a map.json whose polyhedra are solid (flying into one is a crash)
    stream_budget_hz: float = STREAM_BUDGET_HZ   # wall messages/s of all periodic streams together
    firmware: str = ""              # the autopilot version whose parameters it has ("": the latest release's)
    # Where the ground-station link pushes (PX4 SITL's UDP 14550, flighttest.sim.gcs_link);
    # None: no such link.
    gcs: tuple[str, int] | None = DEFAULT_GCS

    def __post_init__(self) -> None:
        if not (-90.0 <= self.home_lat_deg <= 90.0):
            raise SimConfigError(f"home latitude must be within -90..90, got {self.home_lat_deg!r}")
        if not (-180.0 <= self.home_lon_deg <= 180.0):
            raise SimConfigError(f"home longitude must be within -180..180, got {self.home_lon_deg!r}")
        if not math.isfinite(self.home_amsl_m):
            raise SimConfigError(f"home altitude must be finite, got {self.home_amsl_m!r}")
        for name in ("port", "bind_port"):
            value = getattr(self, name)
            if not (isinstance(value, int) and 0 <= value <= 65535):
                raise SimConfigError(f"{name} must be an integer 0..65535, got {value!r}")
        if not (isinstance(self.system_id, int) and 1 <= self.system_id <= 254):
            raise SimConfigError(f"system_id must be an integer 1..254, got {self.system_id!r}")
        if not (math.isfinite(self.speedup) and SPEEDUP_RANGE[0] <= self.speedup <= SPEEDUP_RANGE[1]):
            raise SimConfigError(f"speedup must be within {SPEEDUP_RANGE[0]:g}..{SPEEDUP_RANGE[1]:g}, "
                                 f"got {self.speedup!r}")
        if not (math.isfinite(self.stream_budget_hz) and self.stream_budget_hz >= 10.0):
            raise SimConfigError(f"stream budget must be at least 10 messages/s, got {self.stream_budget_hz!r}")
        if is_vehicle_file(self.vehicle):   # a fitted profile (flighttest calibrate)
            try:
                vehicle_profile(self.vehicle)
            except VehicleFileError as exc:
                raise SimConfigError(str(exc)) from None
        elif self.vehicle not in VEHICLES:
            raise SimConfigError(f"vehicle {self.vehicle!r} is unknown; known: {', '.join(VEHICLES)}")
        if self.autopilot not in AUTOPILOTS:
            raise SimConfigError(f"autopilot {self.autopilot!r} is not one of {', '.join(AUTOPILOTS)}")
        if self.firmware and self.firmware not in FIRMWARES[self.autopilot]:
            raise SimConfigError(f"firmware {self.firmware!r} is not one of {self.autopilot}'s "
                                 f"{', '.join(FIRMWARES[self.autopilot])}")
        for name, value in self.params:
            if not (isinstance(name, str) and name and math.isfinite(value)):
                raise SimConfigError(f"parameter {name!r} = {value!r} is not NAME = finite number")

    @property
    def profile(self) -> VehicleProfile:
        return vehicle_profile(self.vehicle)


def parse_home(text: str) -> tuple[float, float, float]:
    """'lat,lon,amsl' -> floats."""
    try:
        lat, lon, alt = (float(part) for part in text.split(","))
    except ValueError:
        raise SimConfigError(f"--home must be LAT,LON,AMSL (three numbers), got {text!r}") from None
    return lat, lon, alt


def parse_wind(text: str) -> Wind:
    """'SPEED@FROM_DEG[~GUST]', e.g. '8@270' or '8@270~3'."""
    try:
        speed, _, rest = text.partition("@")
        direction, _, gust = rest.partition("~")
        return Wind(float(speed), float(direction or 0.0), float(gust or 0.0))
    except ValueError as exc:
        if isinstance(exc, SimConfigError):
            raise
        raise SimConfigError(f"--wind must be SPEED@FROM_DEG[~GUST], got {text!r}") from None


def parse_fault(text: str) -> Fault:
    """'KIND@AT_S[:duration=S][:value=V]', e.g. 'battery_low@120:value=20'."""
    head, *options = text.split(":")
    kind, sep, at = head.partition("@")
    if not sep:
        raise SimConfigError(f"--fault must be KIND@AT_S[:duration=S][:value=V], got {text!r}")
    extra: dict[str, float] = {}
    try:
        at_s = float(at)
        for option in options:
            key, _, number = option.partition("=")
            if key not in ("duration", "value"):
                raise SimConfigError(f"--fault option {key!r} in {text!r} is not duration or value")
            extra[key] = float(number)
    except ValueError as exc:
        if isinstance(exc, SimConfigError):
            raise
        raise SimConfigError(f"--fault {text!r} has a value that is not a number") from None
    return Fault(kind, at_s, extra.get("duration"), extra.get("value"))


def parse_param(text: str) -> tuple[str, float]:
    """'NAME=VALUE', e.g. 'MAV1_POSITION=10'."""
    name, sep, value = text.partition("=")
    try:
        number = float(value)
    except ValueError:
        number = math.nan
    if not sep or not name.strip() or not math.isfinite(number):
        raise SimConfigError(f"--param must be NAME=VALUE (a number), got {text!r}")
    return name.strip(), number


def parse_param_file(text: str) -> tuple[tuple[str, float], ...]:
    """An ArduPilot defaults (.parm) file or a QGroundControl .params dump (planner.vehicle.paramfile)."""
    from planner.vehicle.paramfile import ParamFileError, read_param_lines

    try:
        return tuple((p.name, p.value) for p in read_param_lines(text if "\n" in text else text + "\n"))
    except ParamFileError as exc:
        raise SimConfigError(str(exc).replace("parameter text", "parameter file")) from None


def format_fault(fault: Fault) -> str:
    text = f"{fault.kind}@{fault.at_s!r}"
    if fault.duration_s is not None:
        text += f":duration={fault.duration_s!r}"
    if fault.value is not None:
        text += f":value={fault.value!r}"
    return text


def to_argv(config: SimConfig) -> list[str]:
    """The `python -m flighttest.sim` arguments that reproduce `config`."""
    wind = config.wind
    argv = [
        "--port", str(config.port),
        "--speedup", repr(config.speedup),
        # "=": a southern or western home starts with "-", which argparse takes for an option.
        f"--home={config.home_lat_deg!r},{config.home_lon_deg!r},{config.home_amsl_m!r}",
        "--vehicle", config.vehicle,
        "--wind", f"{wind.speed_ms!r}@{wind.direction_deg!r}~{wind.gust_ms!r}",
        "--seed", str(config.seed),
        "--autopilot", config.autopilot,
        "--sysid", str(config.system_id),
        "--bind-port", str(config.bind_port),
        "--stream-budget", repr(config.stream_budget_hz),
    ]
    argv += ["--gcs", "none" if config.gcs is None else f"udp://{config.gcs[0]}:{config.gcs[1]}"]
    if config.map_path:
        argv += ["--map", config.map_path]
    if config.firmware:
        argv += ["--firmware", config.firmware]
    for name, value in config.params:
        argv += ["--param", f"{name}={value!r}"]
    for fault in config.faults:
        argv += ["--fault", format_fault(fault)]
    return argv
