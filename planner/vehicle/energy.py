"""Multirotor power draw and the battery it empties.

Power follows the comprehensive energy model of Abeywickrama et al. 2018 ("Comprehensive
energy consumption model for unmanned aerial vehicles, based on empirical studies of
battery performance", IEEE Access 6), which the seed uses in Sec. 4.2: the electrical
power is the rotor power (induced + blade profile + parasite) divided by a propulsion
efficiency, plus the avionics/payload draw. Induced power comes from momentum theory
with Glauert's forward-flight inflow, so hovering, horizontal flight (induced power falls,
parasite rises with airspeed), climbing (costs the potential-energy rate) and descending
(recovers part of it) each cost what they should; payload and wind enter through the
thrust and the airspeed.

The embedded SITL's battery (flighttest.sim.energy re-exports this module) and the
planner's sortie budget (planner/operations/sorties.py) both draw on it, so the two agree.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

from .vehicle import VehicleProfile

AIR_DENSITY = 1.225  # kg/m^3, sea-level ISA
GRAVITY = 9.80665

# Li-ion polymer open-circuit voltage per cell against state of charge.
_OCV_TABLE = (
    (0.00, 3.27), (0.05, 3.61), (0.10, 3.69), (0.20, 3.73), (0.30, 3.77), (0.40, 3.79),
    (0.50, 3.82), (0.60, 3.87), (0.70, 3.92), (0.80, 3.98), (0.90, 4.06), (1.00, 4.20),
)


@cache
def rotor_disk_area(profile: VehicleProfile) -> float:
    return profile.rotor_count * math.pi * profile.rotor_radius_m**2


def induced_velocity(thrust_n: float, airspeed_h: float, climb_ms: float, disk_area: float) -> float:
    """Rotor inflow v_i from momentum theory with Glauert's forward-flight correction:
    v_i = v_h^2 / sqrt(V_h^2 + (v_z + v_i)^2), solved by Newton steps from the hover value."""
    v_h2 = thrust_n / (2.0 * AIR_DENSITY * disk_area)
    v_i = math.sqrt(v_h2)
    for _ in range(6):
        root = math.sqrt(airspeed_h * airspeed_h + (climb_ms + v_i) ** 2)
        residual = v_i - v_h2 / root
        derivative = 1.0 + v_h2 * (climb_ms + v_i) / root**3
        v_i = max(0.05 * math.sqrt(v_h2), v_i - residual / derivative)
    return v_i


def electrical_power(
    profile: VehicleProfile, *, thrust_n: float, airspeed_h: float, climb_ms: float
) -> float:
    """Electrical power (W) drawn at this thrust, horizontal airspeed and climb rate.

    P = (kappa*T*(v_i + v_z) + P_profile*(1 + 3 V^2/U_tip^2) + D*V) / eta + P_avionics
    (Abeywickrama et al. 2018, hover/horizontal/vertical terms). In descent the induced
    term keeps a floor because a rotor in its own wake (vortex ring) cannot regenerate.
    """
    area = rotor_disk_area(profile)
    v_i = induced_velocity(thrust_n, airspeed_h, climb_ms, area)
    hover_induced = thrust_n * math.sqrt(thrust_n / (2.0 * AIR_DENSITY * area))
    induced = max(profile.induced_power_factor * thrust_n * (v_i + climb_ms), 0.3 * hover_induced)
    blade = profile.profile_power_w * (1.0 + 3.0 * airspeed_h**2 / profile.rotor_tip_speed_ms**2)
    parasite = 0.5 * AIR_DENSITY * profile.drag_area_m2 * airspeed_h**3
    return (induced + blade + parasite) / profile.propulsion_efficiency + profile.avionics_power_w


def hover_power(profile: VehicleProfile, payload_kg: float = 0.0) -> float:
    """Electrical power to hover in still air."""
    weight = (profile.mass_kg + payload_kg) * GRAVITY
    return electrical_power(profile, thrust_n=weight, airspeed_h=0.0, climb_ms=0.0)


def open_circuit_voltage(profile: VehicleProfile, state_of_charge: float) -> float:
    soc = min(1.0, max(0.0, state_of_charge))
    for (s0, v0), (s1, v1) in zip(_OCV_TABLE, _OCV_TABLE[1:]):
        if soc <= s1:
            return profile.battery_cells * (v0 + (v1 - v0) * (soc - s0) / (s1 - s0))
    return profile.battery_cells * _OCV_TABLE[-1][1]


@dataclass(frozen=True)
class Battery:
    """Pack state: energy drawn from the cells (J) and the last electrical load."""

    capacity_wh: float
    consumed_j: float = 0.0
    voltage_v: float = 0.0
    current_a: float = 0.0
    power_w: float = 0.0

    @property
    def state_of_charge(self) -> float:
        return max(0.0, 1.0 - self.consumed_j / (self.capacity_wh * 3600.0))

    def with_state_of_charge(self, soc: float) -> "Battery":
        return Battery(self.capacity_wh, (1.0 - soc) * self.capacity_wh * 3600.0,
                       self.voltage_v, self.current_a, self.power_w)


def full_battery(profile: VehicleProfile) -> Battery:
    return Battery(profile.battery_capacity_wh, voltage_v=open_circuit_voltage(profile, 1.0))


def discharge(profile: VehicleProfile, battery: Battery, power_w: float, dt: float) -> Battery:
    """Draw `power_w` at the terminals for `dt` seconds.

    Terminal voltage sags under current through the internal resistance R:
    V = (OCV + sqrt(OCV^2 - 4 P R)) / 2, I = P / V; the cells lose OCV * I * dt,
    so resistive loss is paid from the pack too.
    """
    ocv = open_circuit_voltage(profile, battery.state_of_charge)
    r = profile.battery_resistance_ohm
    disc = ocv * ocv - 4.0 * power_w * r
    voltage = (ocv + math.sqrt(max(disc, 0.0))) / 2.0
    current = power_w / voltage if voltage > 0 else 0.0
    consumed = min(battery.consumed_j + ocv * current * dt, battery.capacity_wh * 3600.0)
    return Battery(battery.capacity_wh, consumed, voltage, current, power_w)
