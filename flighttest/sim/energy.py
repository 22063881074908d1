"""Multirotor power draw and the battery it empties: the model lives in planner.vehicle.energy,
where the planner's sortie budget uses it too; the simulator imports it from here."""
from __future__ import annotations

from planner.vehicle.energy import (AIR_DENSITY, GRAVITY, Battery, discharge, electrical_power, full_battery,
                                    hover_power, induced_velocity, open_circuit_voltage, rotor_disk_area)

__all__ = ["AIR_DENSITY", "GRAVITY", "Battery", "discharge", "electrical_power", "full_battery", "hover_power",
           "induced_velocity", "open_circuit_voltage", "rotor_disk_area"]
