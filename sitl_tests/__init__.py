"""Tests against real SITL autopilots (started by the tests; see docs/LINK.md, "SITL tests")."""
