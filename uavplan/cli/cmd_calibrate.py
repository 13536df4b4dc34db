"""uavplan calibrate: fit the copter timing model to a flown mission's telemetry log."""

from __future__ import annotations

import sys
from pathlib import Path

from uavplan.cli._common import FLAGS, add_json, add_quiet, collect_warnings, print_json, print_warnings
from uavplan.errors import ScenarioError

NAME = "calibrate"
ORDER = 85
HELP = "fit the copter timing model (take-off, landing, turn and stop overheads) to a flown mission's .tlog"
DESCRIPTION = """\
Read a MAVLink telemetry log (.tlog) of a flown uavplan mission: the mission as transferred
(MISSION_COUNT / MISSION_ITEM_INT) and when each item completed (MISSION_ITEM_REACHED, timed by
the vehicle's time_boot_ms). Fit the take-off, landing and RTL constants, the stop-start and
turn overheads for each speed flown, print the fit with each segment's residual, and write a
[timing] table to paste into the scenario (docs/TIMING.md).

examples:
  uavplan calibrate flight.tlog
  uavplan calibrate flight.tlog -o timing.toml --scenario site.toml
  uavplan calibrate flight.tlog --prior px4 --json
"""


def add_arguments(p) -> None:
    p.add_argument(
        "tlog", nargs="+", help="telemetry log(s) (.tlog) recorded while the mission was uploaded and flown; several: one fit"
    )
    p.add_argument("-o", "--output", default=None, help="write the fitted [timing] table to this .toml file")
    p.add_argument(
        "--scenario",
        default=None,
        help="the scenario flown: its base, cruise speed and timing model (copter or px4) as the prior",
    )
    p.add_argument(
        "--prior",
        choices=("copter", "px4"),
        default=None,
        help="start from this preset (default: the scenario's model, else copter)",
    )
    p.add_argument(
        "--speed",
        type=float,
        default=None,
        help="cruise speed (m/s) before any DO_CHANGE_SPEED (default: the scenario's, else 10)",
    )
    p.add_argument(
        "--fit-split",
        action="store_true",
        help="also fit turn_split, the share of a turn's overhead before the waypoint is reported reached "
        "(needs legs with different turns at their two ends; PX4 reports waypoints early)",
    )
    add_json(p)
    add_quiet(p)


def run(args) -> int:
    from uavplan.ops.calibrate import calibrate_tlog, format_report, timing_toml
    from uavplan.fileio import atomic_write_text
    from uavplan.model.timing import PRESETS, CopterTiming

    if args.quiet and not args.output and not args.json:
        raise ScenarioError("calibrate --quiet prints nothing: give -o FILE.toml for the fitted [timing] table (or drop -q)")
    prior = PRESETS[args.prior] if args.prior else None
    base = None
    speed = args.speed
    with collect_warnings() as caught:
        if args.scenario:
            from uavplan.model.scenario import load_scenario

            scen = load_scenario(args.scenario)
            base = (scen.base.lat, scen.base.lon)
            speed = scen.fleet.speed_mps if speed is None else speed
            if prior is None:
                if not isinstance(scen.timing, CopterTiming):
                    raise ScenarioError(
                        f"{args.scenario}: [fleet] timing is {scen.timing.name!r}; calibrate fits the copter "
                        f'model: set timing = "copter" or "px4" there, or give --prior'
                    )
                prior = scen.timing
    print_warnings(caught, quiet=args.quiet)
    if speed is not None and not speed > 0:
        raise ScenarioError(f"--speed must be > 0, got {speed}")
    result = calibrate_tlog(
        args.tlog,
        prior=prior or PRESETS["copter"],
        default_speed_mps=10.0 if speed is None else speed,
        base=base,
        fit_split=args.fit_split,
        names=FLAGS,
    )
    text = timing_toml(result)
    if args.output:
        atomic_write_text(args.output, text)
    if args.json:
        print_json(_result_json(result, args.output))
        return 0
    if args.quiet:
        return 0
    sys.stdout.write(format_report(result) + "\n\n")
    if args.output:
        sys.stdout.write(
            f"wrote {Path(args.output)}: paste its [timing] table into the scenario "
            f'(with [fleet] timing = "{result.model.name}")\n'
        )
    else:
        sys.stdout.write(text)
    return 0


def _result_json(result, output: str | None) -> dict:
    """calibrate --json: the fitted model, what was fitted, each segment flown vs modelled, the residual."""
    import numpy as np

    return {
        "timing": result.model.describe(),
        "fitted": result.fitted,
        "unexercised": list(result.unexercised),
        "segments": [
            {
                "kind": s.kind,
                "from": s.seq_from,
                "to": s.seq_to,
                "flown_s": s.duration_s,
                "model_s": float(p),
                "prior_s": float(q),
            }
            for s, p, q in zip(result.segments, result.predicted_s, result.prior_predicted_s)
        ],
        "residual_rms_s": float(np.sqrt(np.mean(result.residuals_s**2))),
        "output": output,
    }
