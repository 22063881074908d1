"""The aircraft: vehicle profiles and their files, energy model, cameras, autopilot parameter files.
Imports only the planner's jsontext leaf (its files read bounded); importing it imports nothing."""
