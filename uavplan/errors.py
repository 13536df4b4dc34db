"""The exceptions uavplan raises for input and link problems.

Everything a user can cause (a bad file, a bad route, a vehicle that refuses a mission) is a
``UavplanError`` and carries a message that names what, where and which value. The CLI
turns each into ``error: …`` on stderr and the exit code in ``exit_code``; any other
exception is a bug.
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_FAILED = 1  # the plan is infeasible, or a vehicle failed
EXIT_INPUT = 2  # bad input
EXIT_LINK = 3  # link failure (no heartbeat, timeout, connection refused)


class UavplanError(Exception):
    """Base of every error a user can cause; ``exit_code`` is the CLI's exit status."""

    exit_code = EXIT_INPUT


class ScenarioError(UavplanError):
    """A scenario file (or a node file it names) is missing, malformed or inconsistent."""


class RouteError(UavplanError):
    """A route given by the user is not a valid path for the scenario."""


class PlanError(UavplanError):
    """A plan.json is malformed or does not match its scenario."""


class InfeasibleError(UavplanError):
    """The fleet cannot meet every period (raised only where the caller asked for a feasible plan)."""

    exit_code = EXIT_FAILED


class AirspaceError(UavplanError):
    """A mission would fly into a keep-out zone (or out of the keep-in area) of the fence it goes up with."""

    exit_code = EXIT_FAILED


class SimulationError(UavplanError):
    """A simulation input is bad: a swap-delay spec, a cycle or trial count (CLI exit 2)."""


class CalibrationError(UavplanError):
    """A telemetry log holds no usable mission or no usable item timings."""


class MissionError(UavplanError):
    """A mission cannot be built or exported (too many items for the firmware, bad option)."""


class LinkError(UavplanError):
    """The MAVLink link failed: no heartbeat, a timeout, a connection that cannot be opened."""

    exit_code = EXIT_LINK


class UploadError(LinkError):
    """The vehicle refused or lost a mission transfer; the message names the item and result.

    ``partial``: whether the vehicle may hold part of the mission (some item was sent before the
    transfer failed). Unknown counts as yes: ArduPilot stores items as they arrive.
    """

    exit_code = EXIT_FAILED
    partial: bool = True

    def __init__(self, *args: object, partial: bool = True) -> None:
        super().__init__(*args)
        self.partial = partial


class VerifyError(UploadError):
    """What the vehicle holds after an upload differs from what was sent."""
