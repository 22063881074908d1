"""Vehicle profiles: airframe, limits and power train of each multirotor the planner
budgets for and the embedded SITL flies (flighttest.sim re-exports them).

The energy terms feed planner.vehicle.energy (Abeywickrama et al. 2018); the kinematic limits
are in PX4's terms (MPC_* parameters), as the embedded SITL's PX4 persona reads them.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class VehicleProfile:
    """Airframe, limits and power-train of one multirotor.

    Energy-model terms follow Abeywickrama et al. 2018 (momentum-theory induced power
    with an empirical induced-power factor, blade profile power, parasite power and an
    electrical efficiency), see `planner.vehicle.energy`.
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
