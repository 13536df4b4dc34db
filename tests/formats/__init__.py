"""Tests of the mission file formats (uavplan/formats): .plan, .waypoints, GeoJSON/KML, export folders, golden files."""
