"""What to simulate: vehicle profiles, wind, faults and the run configuration.

Everything here is an immutable value; the command line (`python -m flighttest.sim`)
and `SitlProcess` both go through `to_argv` / `parse_*` so the two never disagree.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

FAULT_KINDS = ("battery_low", "gps_loss", "link_loss", "motor_failure")
AUTOPILOTS = ("px4", "ardupilot")   # the MAVLink personas (flighttest.sim.persona)
UPLINK_ONLY = 1.0   # link_loss `value` that cuts the uplink alone (the downlink keeps flowing)


class SimConfigError(ValueError):
    """A simulator option is malformed or out of range; the message names it."""


SPEEDUP_RANGE = (0.1, 1000.0)   # sim seconds per wall second the simulator can be asked for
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
class VehicleProfile:
    """Airframe, limits and power-train of one multirotor.

    Energy-model terms follow Abeywickrama et al. 2018 (momentum-theory induced power
    with an empirical induced-power factor, blade profile power, parasite power and an
    electrical efficiency), see `flighttest.sim.energy`.
    """

    name: str
    mass_kg: float
    rotor_count: int
    rotor_radius_m: float
    rotor_tip_speed_ms: float
    drag_area_m2: float            # Cd * frontal area of the body
    induced_power_factor: float    # kappa >= 1: real rotor vs ideal actuator disk
    profile_power_w: float         # blade profile power in hover
    propulsion_efficiency: float   # motor * ESC * prop efficiency (shaft -> electric)
    avionics_power_w: float        # flight controller, radio, camera, gimbal
    battery_cells: int
    battery_capacity_wh: float
    battery_resistance_ohm: float  # pack internal resistance (voltage sag)
    max_speed_ms: float            # horizontal ground speed limit (MPC_XY_VEL_MAX)
    cruise_speed_ms: float         # default mission speed (MPC_XY_CRUISE)
    max_airspeed_ms: float         # what the tilt limit allows against the wind
    max_accel_ms2: float           # horizontal acceleration limit (MPC_ACC_HOR)
    max_climb_ms: float            # MPC_Z_VEL_MAX_UP
    max_descent_ms: float          # MPC_Z_VEL_MAX_DN
    max_vert_accel_ms2: float
    land_speed_ms: float           # MPC_LAND_SPEED, below land_slow_alt_m
    max_yaw_rate_dps: float        # MPC_YAWRAUTO_MAX
    max_thrust_to_weight: float
    linear_drag_ns_m: float = 0.0  # N per m/s of airspeed (PX4 SIH's SIH_KDV), beside the quadratic drag
    jerk_ms3: float = 4.0          # MPC_JERK_AUTO
    max_yaw_accel_dps2: float = 20.0   # MPC_YAWRAUTO_ACC
    max_tilt_deg: float = 45.0     # MPC_TILTMAX_AIR
    px4_autostart: int = 4001      # SYS_AUTOSTART: the PX4 airframe this profile stands for
    rangefinder: bool = False      # a downward distance sensor (PX4 crawls the last metre, MPC_LAND_CRWL)
    # Half the motor-to-motor diagonal plus a propeller: closer than this to a tree is a
    # collision (a Mavic 2: 354 mm diagonal, 8.7" props).
    body_radius_m: float = 0.3


VEHICLES: dict[str, VehicleProfile] = {
    # DJI Mavic 2 Enterprise Advanced: 0.909 kg, 4S 3850 mAh 59.29 Wh, 8.7" props (DJI's
    # spec sheet). Power calibrated so a survey mission at 3-5 m/s draws the ~135 W mean
    # that the seed's Table 5.3 implies (hover ~147 W; DJI's own 29 min hover figure would
    # mean 122 W). Kinematics: DJI states 5 m/s ascent and 4 m/s descent in P-mode and
    # 20 m/s top speed (S-mode); it flies waypoints through PX4's logic here, so the
    # acceleration (3 m/s^2), jerk (4 m/s^3), yaw rate (100 deg/s) and tilt are guesses
    # in PX4's terms, and 3 m/s descent is kept below DJI's figure as the seed's flights did.
    "mavic2-ea": VehicleProfile(
        name="mavic2-ea", mass_kg=0.909, rotor_count=4, rotor_radius_m=0.110,
        rotor_tip_speed_ms=80.0, drag_area_m2=0.022, induced_power_factor=1.15,
        profile_power_w=9.0, propulsion_efficiency=0.49, avionics_power_w=26.0,
        battery_cells=4, battery_capacity_wh=59.29, battery_resistance_ohm=0.035,
        max_speed_ms=20.0, cruise_speed_ms=5.0, max_airspeed_ms=22.0, max_accel_ms2=3.0,
        max_climb_ms=5.0, max_descent_ms=3.0, max_vert_accel_ms2=3.0, land_speed_ms=0.7,
        max_yaw_rate_dps=100.0, max_thrust_to_weight=2.5, max_yaw_accel_dps2=60.0,
        max_tilt_deg=35.0,
    ),
    # A PX4 x500-like quad: 2.0 kg, 4S 5000 mAh, 13" props (Holybro X500 V2 kit figures);
    # limits are PX4's multicopter defaults (MPC_* of v1.16), the power train a guess.
    "generic-quad": VehicleProfile(
        name="generic-quad", mass_kg=2.0, rotor_count=4, rotor_radius_m=0.165,
        rotor_tip_speed_ms=110.0, drag_area_m2=0.06, induced_power_factor=1.15,
        profile_power_w=20.0, propulsion_efficiency=0.55, avionics_power_w=8.0,
        battery_cells=4, battery_capacity_wh=74.0, battery_resistance_ohm=0.030,
        max_speed_ms=12.0, cruise_speed_ms=5.0, max_airspeed_ms=15.0, max_accel_ms2=3.0,
        max_climb_ms=3.0, max_descent_ms=1.5, max_vert_accel_ms2=3.0, land_speed_ms=0.7,
        max_yaw_rate_dps=60.0, max_thrust_to_weight=2.0,
    ),
    # PX4's SIH quadrotor (airframe 10040 sihsim_quadx): SIH_MASS 1 kg, four rotors of
    # SIH_T_MAX 5 N (thrust/weight 2.04), first-order drag SIH_KDV 1 N/(m/s) and no
    # quadratic drag, and a simulated downward distance sensor; limits are PX4's
    # multicopter defaults, which that airframe keeps.
    # SIH models no rotor or battery (PX4 SITL's battery is a timer): rotor size and the
    # power train are guesses for a 1 kg quad on 10" props, so its battery figures are ours.
    "px4-sih-quadx": VehicleProfile(
        name="px4-sih-quadx", mass_kg=1.0, rotor_count=4, rotor_radius_m=0.127,
        rotor_tip_speed_ms=90.0, drag_area_m2=0.0, induced_power_factor=1.15,
        profile_power_w=10.0, propulsion_efficiency=0.5, avionics_power_w=6.0,
        battery_cells=4, battery_capacity_wh=74.0, battery_resistance_ohm=0.030,
        max_speed_ms=12.0, cruise_speed_ms=5.0, max_airspeed_ms=12.0, max_accel_ms2=3.0,
        max_climb_ms=3.0, max_descent_ms=1.5, max_vert_accel_ms2=3.0, land_speed_ms=0.7,
        max_yaw_rate_dps=60.0, max_thrust_to_weight=2.04, linear_drag_ns_m=1.0,
        px4_autostart=10040, rangefinder=True,
    ),
    # ArduPilot SITL's built-in multicopter (`arducopter --model +`: SIM_Frame's default
    # model, ArduPilot master of Feb 2026). Sourced from SIM_Frame.h: mass 3.0 kg, four
    # rotors of 0.385 m^2 disc area in all (radius 0.175 m), hover at ThO 0.39 with
    # MOT_THST_EXPO 0.65 (thrust ~ 0.35 x + 0.65 x^2: hover is 0.235 of full thrust, so
    # thrust/weight 4.25), 3S pack (maxVoltage 12.6 V, refBatRes 0.01 ohm), hover power
    # refCurrent 29.3 A x refVoltage 12.09 V = 354 W. Drag derived as SIM_Frame does from
    # its reference test (45 deg tilt holds 15.08 m/s at 593 m AMSL): momentum drag
    # mdrag_coef 0.2 gives ~6.5 N there (~0.43 N per m/s, linear), the rest is body drag
    # areaCd = 0.175 m^2. Tilt limit ATC_ANGLE_MAX 30 deg. Battery: copter.parm's
    # BATT_CAPACITY 3300 mAh at 11.1 V nominal = 36.6 Wh (SITL's own pack is unlimited:
    # its percentage only follows consumed charge). The split of the 354 W between rotor
    # profile power, efficiency and avionics is a guess; the limits below are the PX4
    # fields of the profile, which the ArduCopter persona does not read (it has its own
    # WPNAV_*/PSC_* parameters) except the tilt, yaw rate and thrust.
    "ardupilot-sitl-quad": VehicleProfile(
        name="ardupilot-sitl-quad", mass_kg=3.0, rotor_count=4, rotor_radius_m=0.175,
        rotor_tip_speed_ms=100.0, drag_area_m2=0.175, induced_power_factor=1.15,
        profile_power_w=20.0, propulsion_efficiency=0.6, avionics_power_w=5.0,
        battery_cells=3, battery_capacity_wh=36.6, battery_resistance_ohm=0.01,
        max_speed_ms=12.5, cruise_speed_ms=10.0, max_airspeed_ms=15.0, max_accel_ms2=2.5,
        max_climb_ms=2.5, max_descent_ms=1.5, max_vert_accel_ms2=1.0, land_speed_ms=0.5,
        max_yaw_rate_dps=60.0, max_thrust_to_weight=4.25, linear_drag_ns_m=0.43,
        jerk_ms3=1.0, max_tilt_deg=30.0,
    ),
}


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
        if self.vehicle not in VEHICLES:
            raise SimConfigError(f"vehicle {self.vehicle!r} is unknown; known: {', '.join(VEHICLES)}")
        if self.autopilot not in AUTOPILOTS:
            raise SimConfigError(f"autopilot {self.autopilot!r} is not one of {', '.join(AUTOPILOTS)}")
        for name, value in self.params:
            if not (isinstance(name, str) and name and math.isfinite(value)):
                raise SimConfigError(f"parameter {name!r} = {value!r} is not NAME = finite number")

    @property
    def profile(self) -> VehicleProfile:
        return VEHICLES[self.vehicle]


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
    """An ArduPilot defaults (.parm) file: 'NAME VALUE' (or NAME,VALUE) a line, '#' comments."""
    params = []
    for number, line in enumerate(text.splitlines(), 1):
        words = line.split("#", 1)[0].replace(",", " ").split()
        if not words:
            continue
        try:
            params.append((words[0], float(words[1])))
        except (IndexError, ValueError):
            raise SimConfigError(f"parameter file line {number}: {line.strip()!r} is not NAME VALUE") from None
    return tuple(params)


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
        "--home", f"{config.home_lat_deg!r},{config.home_lon_deg!r},{config.home_amsl_m!r}",
        "--vehicle", config.vehicle,
        "--wind", f"{wind.speed_ms!r}@{wind.direction_deg!r}~{wind.gust_ms!r}",
        "--seed", str(config.seed),
        "--autopilot", config.autopilot,
        "--sysid", str(config.system_id),
        "--bind-port", str(config.bind_port),
    ]
    if config.map_path:
        argv += ["--map", config.map_path]
    for name, value in config.params:
        argv += ["--param", f"{name}={value!r}"]
    for fault in config.faults:
        argv += ["--fault", format_fault(fault)]
    return argv
