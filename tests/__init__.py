"""The test suite of uavplan, laid out like the package (tests/cli, tests/link, tests/formats)."""
