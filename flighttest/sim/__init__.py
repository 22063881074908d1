"""Embedded MAVLink SITL: an autopilot that MAVSDK flies like a real one, speaking and
flying as PX4 (default; docs/flight-model.md) or as ArduCopter (`autopilot="ardupilot"`).

    with start_sitl(SimConfig(port=14600, speedup=30)) as sitl:
        await mavsdk.add_any_connection(sitl.url)
"""
from .config import VEHICLES, Fault, SimConfig, SimConfigError, VehicleProfile, Wind
from .process import SitlError, SitlProcess, start_sitl

__all__ = ["VEHICLES", "Fault", "SimConfig", "SimConfigError", "SitlError", "SitlProcess",
           "VehicleProfile", "Wind", "start_sitl"]
