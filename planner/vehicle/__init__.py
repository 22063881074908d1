"""The aircraft: vehicle profiles and their TOML files, the energy model, camera models and
autopilot parameter files.

Imports nothing of the planner; nothing is imported here."""
