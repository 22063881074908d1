"""The aircraft: vehicle profiles and their files, energy model, cameras, autopilot parameter files.
Imports nothing of the planner; importing it imports nothing."""
