"""Tests of the MAVLink layer (uavplan/link): the mission-protocol client, the mock autopilot, signing, fleets."""
