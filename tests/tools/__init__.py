"""Tests of the developer tools in tools/ (not part of the installed package)."""
