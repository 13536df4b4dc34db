"""Tests of the command line (uavplan/cli): one module per command where a command has several tests."""
