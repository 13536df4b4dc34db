"""uavplan mock-autopilot: run simulated PX4/ArduPilot vehicles on loopback UDP to try uploads."""

from __future__ import annotations

import math
import sys
import threading
import time

from uavplan.cli._common import add_quiet
from uavplan.errors import UavplanError

NAME = "mock-autopilot"
ORDER = 72
HELP = "run a mock PX4/ArduPilot vehicle (MAVLink 2 on UDP) to try upload/download without a drone"
DESCRIPTION = """\
Start one or more simulated vehicles that speak the MAVLink mission protocol like PX4 v1.16 or
ArduCopter 4.5.6 (heartbeats, upload/download/clear/set-current, parameters, per-firmware
content checks, a capacity limit). Faults can be injected to see how the uploader copes.
Runs until Ctrl-C (or --seconds; or, with --until-verified, until every vehicle has had a
mission uploaded and read back, as `uavplan upload` does, with --seconds as the time limit).

--listen udpin:HOST:PORT waits for a ground station (connect it with udpout:HOST:PORT);
--listen udpout:HOST:PORT sends to a ground station listening there (connect it with
udpin:HOST:PORT), as PX4 SITL does to 14550. With --vehicles N the vehicles get sysids
S..S+N-1 (S = --sysid) and, for udpin, consecutive ports PORT..PORT+N-1 (one --connect each);
for udpout they all send to the one port (one shared --connect, UAV n -> sysid n).

fault modes (--fail MODE[:TIMES], TIMES -1 = always): no-count-answer, wrong-sequence,
error-ack, drop-first-request, no-final-ack, cancel, duplicate, reorder, link-lost,
no-space-at-boot; --loss PCT drops PCT % each way.

--fly: the vehicles fly what is uploaded to them, in simulated time (--speed N times real
time), with the timing model of --timing (default: copter for ardupilot, px4 for px4) or of a
scenario (--timing SCENARIO.toml), and stream what a real autopilot streams (heartbeat with
armed and mode, MISSION_CURRENT, MISSION_ITEM_REACHED, GLOBAL_POSITION_INT, SYS_STATUS). They
accept arm, mode and MISSION_START commands; --autostart arms and starts each mission as soon
as it is uploaded. Faults for `uavplan watch`: --hold SYSID:S (stay S simulated seconds longer
on the ground at the next swap), --lose SYSID:T (go silent at T simulated seconds after boot),
--slow SYSID:F (flight items take F times as long: wind). --reboot-on-swap: at the end of a
mission run (the disarm after its final LAND) the battery is swapped as on a real vehicle, a
power cycle: 2 simulated seconds more on the ground, then silent for --reboot-s S simulated
seconds (default 20; commands unheard), then a fresh boot: disarmed, time_boot_ms from 0,
STABILIZE on ArduPilot, MISSION_CURRENT 0, battery full, the mission still on board, ready to
be armed and started again (what `uavplan patrol` expects between sorties).

examples (out/ from `uavplan plan scenario.toml --uavs 3 -o out/`; run each mock in its own
terminal, then the upload below it):
  uavplan mock-autopilot --listen udpin:127.0.0.1:14555 --firmware px4 --vehicles 3
  uavplan upload out/ --firmware px4 --connect udpout:127.0.0.1:14555 --connect udpout:127.0.0.1:14556 --connect udpout:127.0.0.1:14557

  uavplan mock-autopilot --listen udpout:127.0.0.1:14550 --firmware ardupilot --vehicles 3
  uavplan upload out/ --firmware ardupilot --connect udpin:127.0.0.1:14550

  uavplan mock-autopilot --listen udpin:127.0.0.1:14555 --firmware px4 --fail no-final-ack:1 --loss 10
  uavplan upload out/uav1-px4.plan --connect udpout:127.0.0.1:14555

  uavplan mock-autopilot --fly --speed 20 --autostart --firmware ardupilot --vehicles 3 --hold 2:120
  uavplan upload out/ --firmware ardupilot --connect udpout:127.0.0.1:14555 --connect udpout:127.0.0.1:14556 --connect udpout:127.0.0.1:14557

  uavplan mock-autopilot --fly --speed 20 --reboot-on-swap --reboot-s 30 --firmware px4
  uavplan upload out/uav1-px4.plan --connect udpout:127.0.0.1:14555
"""


def add_arguments(p) -> None:
    p.add_argument(
        "--listen",
        default="udpin:127.0.0.1:14555",
        metavar="URL",
        help="udpin:HOST:PORT (wait for a GCS) or udpout:HOST:PORT (send to a GCS); default udpin:127.0.0.1:14555",
    )
    p.add_argument("--firmware", choices=("px4", "ardupilot"), default="px4", help="personality (default px4)")
    p.add_argument("--sysid", type=int, default=1, help="system id of the (first) vehicle (default 1)")
    p.add_argument("--vehicles", type=int, default=1, help="number of vehicles (default 1)")
    p.add_argument("--capacity", type=int, default=1000, help="mission items the vehicle can hold (default 1000)")
    p.add_argument(
        "--home", default=None, metavar="LAT,LON,ALT", help="ArduPilot home reported at seq 0 (default 0,0,0: not set)"
    )
    p.add_argument("--fail", action="append", default=[], metavar="MODE[:TIMES]", help="inject a fault (repeatable)")
    p.add_argument("--loss", type=float, default=0.0, metavar="PCT", help="random packet loss each way, percent")
    p.add_argument("--seed", type=int, default=0, help="seed of the random loss (default 0)")
    p.add_argument("--signing-key", default=None, metavar="FILE", help="require MAVLink 2 signing with this key")
    p.add_argument("--seconds", type=float, default=None, help="stop after this many seconds (default: run until Ctrl-C)")
    p.add_argument(
        "--until-verified",
        action="store_true",
        help="stop once every vehicle has accepted an upload and sent it back to a download (what `upload` verifies)",
    )
    p.add_argument("--fly", action="store_true", help="fly uploaded missions in simulated time and stream telemetry")
    p.add_argument("--speed", type=float, default=1.0, metavar="N", help="--fly: simulated seconds per second (default 1)")
    p.add_argument(
        "--timing", default=None, metavar="MODEL|SCENARIO", help="--fly: copter, px4, paper or a scenario .toml's [timing]"
    )
    p.add_argument("--autostart", action="store_true", help="--fly: arm and start each mission as soon as it is uploaded")
    p.add_argument(
        "--hold", action="append", default=[], metavar="SYSID:S", help="--fly: S s longer on the ground at the next swap"
    )
    p.add_argument("--lose", action="append", default=[], metavar="SYSID:T", help="--fly: go silent at T s after boot")
    p.add_argument("--slow", action="append", default=[], metavar="SYSID:F", help="--fly: flight items take F times as long")
    p.add_argument(
        "--reboot-on-swap",
        action="store_true",
        help="--fly: the battery swap at the end of a mission run is a power cycle (silent, then a fresh boot, mission kept)",
    )
    p.add_argument(
        "--reboot-s",
        type=float,
        default=None,
        metavar="S",
        help="--reboot-on-swap: simulated seconds the vehicle is without power (default 20)",
    )
    add_quiet(p)


def _per_sysid(specs: list[str], opt: str) -> dict[int, float]:
    out: dict[int, float] = {}
    for spec in specs:
        a, sep, b = spec.partition(":")
        try:
            sid, val = int(a), float(b)
        except ValueError:
            raise UavplanError(f"{opt} {spec}: expected SYSID:NUMBER, e.g. {opt} 2:60") from None
        if not sep or not 1 <= sid <= 255 or not val >= 0:
            raise UavplanError(f"{opt} {spec}: expected SYSID (1..255):NUMBER >= 0")
        out[sid] = val
    return out


def _timing(spec: str | None):
    if spec is None:
        return None
    from uavplan.model.timing import PRESETS, PaperTiming

    if spec in PRESETS:
        return PRESETS[spec]
    if spec == "paper":
        return PaperTiming()
    if spec.endswith(".toml"):
        from uavplan.model.scenario import load_scenario

        return load_scenario(spec).timing
    raise UavplanError(f"--timing {spec!r}: expected copter, px4, paper or a scenario .toml file")


def _failures(specs: list[str], loss: float):
    from uavplan.link.mock import Failure, FailureMode

    out = []
    names = {m.value: m for m in FailureMode}
    for spec in specs:
        name, _, times = spec.partition(":")
        mode = names.get(name.strip())
        if mode is None or mode == FailureMode.RANDOM_LOSS:
            raise UavplanError(f"--fail {spec}: unknown mode; one of {', '.join(n for n in names if n != 'random-loss')}")
        try:
            n = int(times) if times else 1
        except ValueError:
            raise UavplanError(f"--fail {spec}: TIMES must be an integer") from None
        out.append(Failure(mode, times=n))
    if loss:
        out.append(Failure(FailureMode.RANDOM_LOSS, loss_pct=loss))
    return out


def _home(text: str | None):
    if text is None:
        return None
    try:
        lat, lon, alt = (float(x) for x in text.split(","))
    except ValueError:
        raise UavplanError(f"--home: expected LAT,LON,ALT, got {text!r}") from None
    return lat, lon, alt


def _flying_factory(args, timing, holds: dict, loses: dict, slows: dict):
    """Makes each vehicle a FlyingAutopilot with the --fly options and its own --hold/--lose/--slow."""
    from uavplan.link.flying import FlyingAutopilot

    def make(**kw):
        sid = kw["sysid"]
        fm = FlyingAutopilot(
            **kw,
            timing=timing,
            speed=args.speed,
            autostart=args.autostart,
            silent_after_s=loses.get(sid),
            reboot_on_swap=args.reboot_on_swap,
            **({} if args.reboot_s is None else {"reboot_s": args.reboot_s}),
        )
        if sid in holds:
            fm.hold(holds[sid])
        if sid in slows:
            fm.slow(slows[sid] or 1.0)
        return fm

    return make


def run(args) -> int:
    from uavplan.link import load_signing_key
    from uavplan.link.mock import parse_listen, start_mocks

    if args.vehicles < 1 or not 1 <= args.sysid <= 255 or args.sysid + args.vehicles - 1 > 255:
        raise UavplanError("--sysid and --vehicles must give system ids within 1..255")
    mode, host, port = parse_listen(args.listen)
    if mode == "udpin" and port and port + args.vehicles - 1 > 65535:
        raise UavplanError(
            f"--listen {args.listen} --vehicles {args.vehicles}: ports {port}..{port + args.vehicles - 1} exceed 65535"
        )
    failures = _failures(args.fail, args.loss)
    key = load_signing_key(args.signing_key) if args.signing_key else None
    home = _home(args.home)
    fly_opts = [args.hold, args.lose, args.slow, args.autostart, args.timing, args.speed != 1.0, args.reboot_on_swap]
    if not args.fly and any(fly_opts):
        raise UavplanError("--speed, --timing, --autostart, --hold, --lose, --slow and --reboot-on-swap need --fly")
    if args.fly and not (args.speed > 0):
        raise UavplanError(f"--speed must be > 0, got {args.speed}")
    if args.reboot_s is not None:
        if not args.reboot_on_swap:
            raise UavplanError("--reboot-s needs --reboot-on-swap")
        if not (math.isfinite(args.reboot_s) and args.reboot_s >= 0):
            raise UavplanError(f"--reboot-s must be >= 0 simulated seconds, got {args.reboot_s}")
    holds, loses, slows = (_per_sysid(x, o) for x, o in ((args.hold, "--hold"), (args.lose, "--lose"), (args.slow, "--slow")))
    factory = _flying_factory(args, _timing(args.timing), holds, loses, slows) if args.fly else None
    mocks = start_mocks(
        args.listen,
        args.vehicles,
        args.sysid,
        seed=args.seed,
        factory=factory,
        firmware=args.firmware,
        capacity=args.capacity,
        failures=failures,
        signing_key=key,
        home=home,
    )
    try:
        for m in mocks:
            if mode == "udpin":
                where = f"listening on udpin:{host}:{m.port}; connect with --connect {m.url}"
            else:
                where = f"sending to {host}:{port}; connect with --connect udpin:{host}:{port}"
            if not args.quiet:
                sys.stdout.write(f"mock {args.firmware} vehicle sysid {m.sysid} {where}\n")
        sys.stdout.flush()
        try:
            if args.until_verified:
                deadline = None if args.seconds is None else time.monotonic() + args.seconds
                for m in mocks:
                    if not m.wait_verified(None if deadline is None else max(0.0, deadline - time.monotonic())):
                        break  # --seconds ran out first
            else:
                threading.Event().wait(args.seconds)
        except KeyboardInterrupt:
            pass
    finally:
        for m in mocks:
            m.stop()
    for m in mocks if not args.quiet else ():
        sys.stdout.write(f"sysid {m.sysid}: {m.completed} upload(s) accepted, holds {len(m.mission)} items\n")
    return 0
