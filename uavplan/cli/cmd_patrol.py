"""uavplan patrol: launch the fleet on its sortie missions and bring every UAV back into the air after each swap."""

from __future__ import annotations

import json
import sys
import threading
import time

from uavplan.cli._common import FLAGS, add_json, add_quiet
from uavplan.errors import EXIT_FAILED, EXIT_OK, UavplanError

NAME = "patrol"
ORDER = 76
PLANS = True  # a replan on a loss runs the planners: kernels.for_command (uavplan/cli/__init__.py)
HELP = "fly the patrol unattended: launch each UAV, and launch it again after every battery swap"
DESCRIPTION = """\
Everything `uavplan watch` does (each site's clock, the vehicles, alarms, the event log,
--replan-on-loss), plus the actions that keep a sortie patrol flying (docs/PATROL.md):

1. before launch, every vehicle must hold its UAV's mission, downloaded and compared. A mission
   that is missing or different is uploaded and verified, and a vehicle is never armed on a
   mission that is not verified. The export must pass upload's gate: a stale plan is refused,
   and an infeasible one too unless --allow-infeasible. A table shows each vehicle, its mission,
   battery and position, and what will happen. One confirmation launches the whole fleet
   (--yes skips it);
2. launch: ArduCopter GUIDED, arm, AUTO, MISSION_START; PX4 MISSION, arm. Each command is
   acknowledged, retried, and logged. A refused launch is retried, then raised as an alarm
   (launch-failed), and tried again, never skipped;
3. after each sortie the vehicle lands and disarms, and its battery is swapped.
   --swap manual (the default): type the UAV's number and Enter once it is swapped. A power
   cycle counts too: silence, then a new boot with the battery at --min-battery-pct.
   --swap auto --swap-wait-s S (docks, SITL): S s of vehicle time on the ground. Then the
   mission is checked again (and uploaded if a reboot lost it), and the next sortie starts.
   A vehicle silent on the ground is not lost during --swap-silence-s; after that it is;
4. stop: --cycles N sorties per UAV, --until HH:MM (UTC, no new sortie after it), or Ctrl-C.
   At Ctrl-C it asks what the UAVs in the air do: hold, rtl, land or leave. At any stop, a
   vehicle armed on the ground with no sortie running is disarmed.

The event log (--log, default OUT/patrol-YYYYMMDD-HHMMSS.jsonl) has the watch's events, plus
`sortie` (uav, cycle, phase: launched, landed, rebooted, swapped) and `action` (uav, command,
result). `uavplan report OUT/plan.json --flown LOG` reads it. Exit 0 when every sortie asked
for was flown and no site went overdue, 1 otherwise, 2 bad input, 3 link failure.

examples:
  uavplan patrol out/ --connect udpin:0.0.0.0:14550 --cycles 4
  uavplan patrol out/ --connect tcp:127.0.0.1:5760 --connect tcp:127.0.0.1:5770 --swap auto --swap-wait-s 60 --yes
  uavplan patrol out/ --connect udpin:0.0.0.0:14550 --until 18:30 --replan-on-loss
"""


def add_arguments(p) -> None:
    from uavplan.cli.cmd_watch import add_watch_arguments

    add_watch_arguments(p, patrol=True)
    p.add_argument(
        "--swap",
        choices=("manual", "auto"),
        default="manual",
        help="manual: confirm each swap at the terminal (or a power cycle); auto: --swap-wait-s on the ground (default manual)",
    )
    p.add_argument(
        "--swap-wait-s",
        type=float,
        default=0.0,
        metavar="S",
        help="--swap auto: vehicle seconds on the ground before the next sortie (needed with --swap auto)",
    )
    p.add_argument(
        "--swap-silence-s",
        type=float,
        default=300.0,
        metavar="S",
        help="a vehicle silent on the ground this long in a swap is lost (vehicle seconds, default 300)",
    )
    p.add_argument("--min-battery-pct", type=float, default=90.0, metavar="PCT", help="no launch below this battery (default 90)")
    p.add_argument("--cycles", type=int, default=None, metavar="N", help="sorties per UAV, then stop (default: until stopped)")
    p.add_argument("--until", default=None, metavar="HH:MM", help="no new sortie after this UTC time of day")
    p.add_argument(
        "--seconds",
        type=float,
        default=None,
        metavar="S",
        help="stop after S seconds of wall-clock time, leaving the UAVs in the air flying (default: no limit)",
    )
    add_json(p)
    add_quiet(p)


def parse_until(text: str | None, now: float | None = None) -> float | None:
    """``HH:MM`` (UTC) as the next such epoch time (tomorrow's when today's has passed)."""
    if text is None:
        return None
    try:
        hh, mm = (int(x) for x in text.split(":"))
        if not (0 <= hh < 24 and 0 <= mm < 60):
            raise ValueError
    except ValueError:
        raise UavplanError(f"--until must be a UTC time of day HH:MM (e.g. 18:30), got {text!r}") from None
    now = time.time() if now is None else now
    day = now - now % 86400
    t = day + hh * 3600 + mm * 60
    return t if t > now else t + 86400


def _launch_table(rows: list[dict], out) -> None:
    out.write(f"{'UAV':>3} {'sysid':>5} {'battery':>7}  {'position':<24} {'mission':<44} will fly\n")
    for r in rows:
        pos = "none" if r["position"] is None else f"{r['position'][0]:.6f}, {r['position'][1]:.6f}"
        batt = "-" if r["battery_pct"] is None else f"{r['battery_pct']} %"
        out.write(f"{r['uav']:>3} {r['sysid']:>5} {batt:>7}  {pos:<24} {r['mission']:<44} {r['plan']}\n")
        if r["problem"]:
            out.write(f"      not ready yet: {r['problem']} (the launch waits for it)\n")


def run(args) -> int:
    from uavplan.cli._common import parse_sysid_map
    from uavplan.cli.cmd_watch import event_line, print_summary, print_targets, print_web, watch_options
    from uavplan.ops.patrol import STOP_ACTIONS, PatrolSettings, run_patrol

    options = watch_options(args)
    if args.swap == "auto" and not args.swap_wait_s > 0:
        raise UavplanError(
            f"--swap auto needs --swap-wait-s S > 0, the seconds on the ground its dock or crew takes (got "
            f"{args.swap_wait_s:g}); without it a UAV would be relaunched at once on the battery it landed with"
        )
    for flag, v in (("--cycles", args.cycles),):
        if v is not None and v < 1:
            raise UavplanError(f"{flag} must be >= 1, got {v}")
    settings = PatrolSettings(
        swap=args.swap,
        swap_wait_s=args.swap_wait_s,
        swap_silence_s=args.swap_silence_s,
        min_battery_pct=args.min_battery_pct,
        cycles=args.cycles,
    )
    until_wall = parse_until(args.until)
    sysids = parse_sysid_map(args.sysid_map)
    tty = sys.stdin.isatty()
    out_stream = sys.stdout
    lock = threading.Lock()

    def emit(e: dict) -> None:
        with lock:
            if args.json:
                out_stream.write(json.dumps(e, allow_nan=False, default=str) + "\n")
                out_stream.flush()
                return
            if args.quiet and e["event"] not in ("alarm", "replan"):
                return
            line = _patrol_line(e) or event_line(e)
            if line is not None:
                (sys.stderr if e["event"] == "alarm" and args.quiet else out_stream).write(line + "\n")
                out_stream.flush()

    term = _Terminal() if tty else None

    def confirm_launch(rows: list[dict]) -> bool:
        err = sys.stderr
        _launch_table(rows, err)
        if term is None:
            err.write("launch not confirmed: no terminal to ask on (give --yes to launch unattended)\n")
            return False
        return term.ask(f"launch {len(rows)} UAV(s)? [y/N] ") in ("y", "yes")

    def on_patrol(patrol) -> None:
        if term is None:
            return

        def command(word: str) -> None:
            if word in ("q", "quit", "stop"):
                patrol.stop()
                sys.stderr.write("no new sortie starts; the UAVs in the air finish theirs (Ctrl-C for more)\n")
            elif word.isdigit() and args.swap == "manual":
                if not patrol.swapped(int(word)):
                    waiting = ", ".join(map(str, patrol.waiting_for_swap())) or "none"
                    sys.stderr.write(f"UAV {word} is not waiting for a battery swap (waiting: {waiting})\n")
            elif word:
                sys.stderr.write("type a UAV's number once its battery is swapped, or q to start no new sortie\n")

        term.on_command = command

    def ask_stop() -> str:
        if term is None:
            return "leave"
        try:
            word = term.ask(f"\nstop: what do the UAVs in the air do? [{'/'.join(STOP_ACTIONS)}] (default leave) ")
        except KeyboardInterrupt:
            return "leave"
        return word if word in STOP_ACTIONS else "leave"

    def confirm_replan(question: str) -> bool:
        if term is None:
            sys.stderr.write(f"{question} not asked (no terminal; give --yes to upload unattended)\n")
            return False
        return term.ask(f"{question} [y/N] ") in ("y", "yes")

    if args.json:
        sys.stdout = sys.stderr  # stdout carries the JSON events only
    try:
        result = run_patrol(
            args.source,
            args.connect,
            options,
            settings,
            sysid_map=sysids,
            confirm_launch=confirm_launch,
            confirm=confirm_replan,
            emit=emit,
            on_targets=lambda targets, log_path: print_targets(targets, log_path, not (args.json or args.quiet)),
            on_patrol=on_patrol,
            ask_stop=ask_stop,
            until_wall=until_wall,
            names=FLAGS,
            on_web=lambda url: print_web(url, args.bind),
        )
    finally:
        sys.stdout = out_stream
    if not args.json and not args.quiet:
        print_summary(result.snapshot, result.log_path, result.overdue)
        flown = ", ".join(f"UAV {u}: {n}" for u, n in sorted(result.sorties.items()))
        sys.stdout.write(f"sorties flown: {flown}\n")
    short = args.cycles is not None and any(n < args.cycles for n in result.sorties.values())
    return EXIT_FAILED if (result.overdue or short or not result.launched) else EXIT_OK


class _Terminal:
    """One reader of the terminal for the whole patrol: a line typed while a question is open answers it; any other
    line is a command (a UAV's number: its battery is swapped; q: no new sortie). Two readers of one stdin would
    each take some of the operator's lines."""

    def __init__(self) -> None:
        import queue

        self.answers: queue.Queue = queue.Queue()
        self.asking = threading.Event()
        self.on_command = lambda word: None
        threading.Thread(target=self._read, name="patrol terminal", daemon=True).start()

    def _read(self) -> None:
        for line in sys.stdin:
            word = line.strip().lower()
            if self.asking.is_set():
                self.answers.put(word)
            else:
                self.on_command(word)
        self.answers.put("")  # end of input: every open question gets no

    def ask(self, prompt: str) -> str:
        while not self.answers.empty():
            self.answers.get_nowait()
        self.asking.set()
        try:
            sys.stderr.write(prompt)
            sys.stderr.flush()
            return self.answers.get()
        finally:
            self.asking.clear()


def _patrol_line(e: dict) -> str | None:
    stamp = time.strftime("%H:%M:%S", time.gmtime(e.get("wall", time.time())))
    kind = e["event"]
    if kind == "sortie":
        extra = f" ({e['by']}, {e['ground_s']:.0f} s on the ground)" if e.get("phase") == "swapped" else ""
        return f"{stamp} sortie UAV {e['uav']} sortie {e['cycle']}: {e['phase']}{extra}"
    if kind == "action":
        return f"{stamp} action UAV {e['uav']}: {e['result']}" + ("" if e.get("ok") else "  (REFUSED)")
    if kind in ("patrol", "warning"):
        return f"{stamp} {kind:<6} {e['message']}"
    if kind == "link-reopened":
        return f"{stamp} LINK   {e['message']}"
    return None
