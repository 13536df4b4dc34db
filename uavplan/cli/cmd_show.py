"""uavplan show: PNG plots of a plan (allocation map, revisits vs periods, history, timelines)."""

from __future__ import annotations

import sys
from pathlib import Path

from uavplan.cli._common import FLAGS, add_json, add_quiet, collect_warnings, load_plan_arg, print_json, print_warnings
from uavplan.errors import UavplanError

NAME = "show"
ORDER = 56
HELP = "draw a plan as PNG plots: allocation map, longest revisit vs period, balancing history, timelines"
DESCRIPTION = """\
Write four PNG plots of a plan into a folder (no display needed):
  allocation.png  nodes coloured by UAV, every route, the base, each node's period; with
                  zones, the keep-out zones (red) and keep-in area (green) with their
                  margins dashed, the rally points, and the routes along their corners;
                  with several bases, every base named and ringed in its UAVs' colours
  revisits.png    longest revisit vs period per node (the paper's Figures 6(b), 9(b,c))
  history.png     max deviation C_max - C_min over the allocator's iterations (Figure 10)
  timelines.png   per UAV, each node's waiting time / period over the first simulated cycles
The revisits and timelines come from a --cycles simulation (with --swap-delay-s if given).
Everything is drawn before anything is written.

examples:
  uavplan show out/plan.json -o out/plots
  uavplan show out/plan.json -o out/plots --swap-delay-s const:30
"""


def add_arguments(p) -> None:
    p.add_argument("plan", help="plan.json written by `uavplan plan`")
    p.add_argument("-o", "--outdir", required=True, metavar="DIR", help="folder to write the PNG files into")
    p.add_argument("--cycles", type=int, default=20, help="cycles simulated (default 20)")
    p.add_argument(
        "--swap-delay-s",
        default=None,
        metavar="SPEC",
        help="extra delay at each swap for the simulation: const:D, uniform:A:B, exp:MEAN (default none)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of random swap delays (default 0)")
    add_json(p)
    add_quiet(p)


def run(args) -> int:
    import numpy as np

    from uavplan.analysis.report import render_plots, write_plots
    from uavplan.analysis.simulate import SimulationError, parse_delay_spec, simulate

    if args.cycles < 1:
        raise SimulationError(f"--cycles must be >= 1, got {args.cycles}")
    spec = parse_delay_spec(args.swap_delay_s, FLAGS) if args.swap_delay_s is not None else None
    outdir = Path(args.outdir)
    if outdir.exists() and not outdir.is_dir():
        raise UavplanError(f"-o {outdir}: exists and is not a folder")
    with collect_warnings() as caught:
        plan, scen = load_plan_arg(args.plan)
    sim = simulate(plan, scen, cycles=args.cycles, swap_delay=spec, rng=np.random.default_rng(args.seed))
    plots = render_plots(plan, scen, sim)
    written = write_plots(plots, outdir)
    if args.json:
        print_json({"outdir": str(outdir), "written": [str(p) for p in written]})
        return 0
    print_warnings(caught, args.quiet)
    if not args.quiet:
        for p in written:
            sys.stdout.write(f"wrote {p}\n")
    return 0
