"""Missions: the plan as MAVLink mission items, the files ground stations open, and the gates before a vehicle.

``items`` (a UAV's mission for PX4 or ArduPilot: take-off, waypoints, the battery swap, landing),
``formats`` (.plan for QGroundControl, .waypoints for Mission Planner and MAVProxy, GeoJSON/KML
maps, the export folder's manifests, the vehicle record) and ``gates`` (the checks ``export`` and
``upload`` pass missions through: never a stale or infeasible plan without a loud word). It
imports the analysis layer and below. Layers: docs/ARCHITECTURE.md.
"""
