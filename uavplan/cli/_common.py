"""Small helpers the command modules share: JSON output, progress bars (tqdm), warnings, plan loading, link hints."""

from __future__ import annotations

import json
import shutil
import sys
import warnings
from contextlib import contextmanager
from typing import Any, Callable, Iterator

from uavplan.errors import UavplanError
from uavplan.fileio import to_jsonable
from uavplan.options import OptionNames

# How the library's messages name the choices an operator makes: by this CLI's flags.
FLAGS = OptionNames(
    firmware="--firmware",
    sysid_map="--sysid-map",
    swap_delay="--swap-delay-s",
    min_slack_s="--min-slack-s",
    allow_infeasible="--allow-infeasible",
    smallest_fleet="--uavs auto",
    steps="--steps",
    steps_search="`uavplan plan --steps auto`",
    steps_mode="--steps-mode",
    base="--scenario",
    lost="--lost",
    planner="command line",
    connect="--connect",
    heartbeat_s="--timeout",
    source_system="--source-system",
    speed="--speed",
    seconds="--seconds",
    lost_after_s="--lost-after-s",
    replan_after_s="--replan-after-s",
    telemetry_hz="--telemetry-hz",
    log="--log",
    yes="--yes",
    replan_on_loss="--replan-on-loss",
    enable_fence="--enable-fence",
)


QUIET_HELP = (
    "print nothing on stdout; stderr keeps errors, one verdict line when the result is a failure, and "
    "safety warnings (the exit code is the result)"
)


def add_quiet(parser) -> None:
    """-q/--quiet, the same in every command: see ``QUIET_HELP``."""
    parser.add_argument("-q", "--quiet", action="store_true", help=QUIET_HELP)


def quiet_verdict(text: str) -> None:
    """Under --quiet, a failure's one verdict line (on stderr, so stdout stays empty)."""
    sys.stderr.write(text.rstrip("\n") + "\n")


def add_json(parser) -> None:
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")


def print_json(obj: Any) -> None:
    sys.stdout.write(json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")


def print_warnings(caught: list[warnings.WarningMessage], quiet: bool = False) -> None:
    if quiet:
        return
    for w in caught:
        sys.stderr.write(f"warning: {w.message}\n")


@contextmanager
def collect_warnings() -> Iterator[list[warnings.WarningMessage]]:
    """Collect the library's UserWarnings so the CLI can print them as ``warning: …`` lines."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield caught


def progress_callback(total: int, desc: str, quiet: bool = False) -> tuple[Callable[[int], None] | None, Callable[[], None]]:
    """A ``(update, close)`` pair drawing a tqdm bar on stderr when it is a terminal, else ``(None, noop)``.

    ``update(n)`` sets the completed count to ``n``. Off a terminal (pipes, CI, tests) nothing at
    all is drawn, so the output stays what the command prints.
    """
    if quiet or not sys.stderr.isatty():
        return None, lambda: None
    from tqdm import tqdm  # type: ignore[import-untyped]  # tqdm ships no type hints (types-tqdm is separate)

    # A terminal that reports no size (a bare pty, some serial consoles) gets 80 x 24: tqdm would draw nothing.
    size = shutil.get_terminal_size((80, 24))
    bar = tqdm(total=total, desc=desc, file=sys.stderr, leave=True, ncols=size.columns or 80, nrows=size.lines or 24)

    def update(n: int) -> None:
        n = min(max(n, 0), total)
        if n != bar.n:
            bar.update(n - bar.n)

    return update, bar.close


class ProgressBar:
    """A ``progress(done, total)`` callback for the library, drawn as a tqdm bar on a terminal only.

    A new bar starts whenever the library reports ``progress(0, total)`` or a new ``total``
    (allocate restarts its count when a phase adds work). ``close()`` ends the line.
    """

    def __init__(self, desc: str, quiet: bool = False) -> None:
        self.desc, self.quiet = desc, quiet
        self.total: int | None = None
        self._update: Callable[[int], None] | None = None
        self._close: Callable[[], None] = lambda: None

    def __call__(self, done: int, total: int) -> None:
        if done == 0 or total != self.total or self._update is None:
            self._close()
            self.total = total
            self._update, self._close = progress_callback(total, self.desc, self.quiet)
        if self._update is not None:
            self._update(done)

    @property
    def enabled(self) -> bool:
        """Whether a bar is drawn at all (a terminal, not quiet)."""
        return not self.quiet and sys.stderr.isatty()

    def close(self) -> None:
        self._close()


def load_plan_arg(path: str):
    """``load_plan`` with a hint for the usual mix-up: a scenario .toml given where a plan.json is expected."""
    from uavplan.errors import PlanError
    from uavplan.planning.plan import load_plan

    if str(path).lower().endswith(".toml"):
        raise PlanError(f"{path}: is a scenario; this command takes the plan.json that `uavplan plan SCENARIO -o OUT/` writes")
    return load_plan(path)


def _scheme(url: str) -> str:
    return url.split(":", 1)[0].lower() if ":" in url else ""


def link_hints(message: str, urls: list[str]) -> list[str]:
    """``hint:`` lines for a link failure: the likely cause and the fix (port in use, udpin/udpout direction).

    ``message`` is the error text ('' when only the exit code is known); ``urls`` the --connect values.
    """
    schemes = {_scheme(u) for u in urls}
    text = message.lower()
    out = []
    if "errno 98" in text or "address already in use" in text or "errno 48" in text:
        out.append(
            "hint: another program holds that port (MAVProxy, QGroundControl, mavlink-router or a second uavplan): "
            "close it, or give the vehicle a second output port and use that one"
        )
        if schemes & {"udp", "udpin"}:
            out.append(
                "hint: udpin:/udp: listen on the port; if the vehicle listens there itself (SITL, a companion computer), "
                "send to it with udpout:HOST:PORT instead"
            )
        return out
    if "connection refused" in text and "tcp" in schemes:
        out.append("hint: nothing listens at that address: is the vehicle or SITL running? (ArduPilot SITL: tcp:127.0.0.1:5760)")
        return out
    if "heartbeat" in text or not text:
        if "udpin" in schemes or "udp" in schemes:
            sitl = [u for u in urls if _scheme(u) in ("udpin", "udp") and _sitl_tcp_port(u)]
            if sitl:
                host_port = sitl[0].split(":", 1)[1]
                out.append(
                    f"hint: port {host_port.rsplit(':', 1)[1]} is an ArduPilot SITL TCP port (5760 + 10·I, SERIAL1/2 at +2/+3): "
                    f"connect with tcp:{host_port}"
                )
            out.append(
                "hint: udpin: waits for a vehicle that sends to this port; if the vehicle is a TCP server (ArduPilot SITL, "
                "many Wi-Fi bridges, mavlink-router's TCP port) use tcp:HOST:PORT, if it listens on UDP use "
                "udpout:VEHICLE_IP:PORT (and check the port, and that no ground station takes its packets)"
            )
        if "udpout" in schemes:
            out.append(
                "hint: udpout: sends to a vehicle listening at that address; if the vehicle sends to you instead "
                "(most telemetry radios, SITL's --out), use udpin:0.0.0.0:PORT"
            )
        if "tcp" in schemes and "heartbeat" in text:
            out.append(
                "hint: the TCP connection opened but no heartbeat came: another program may hold the vehicle's link "
                "(ArduPilot SITL serves one client per port: close MAVProxy or QGroundControl, or use SERIAL1/2 at "
                "port + 2 / + 3), or the port is not a MAVLink one"
            )
    return out


def _sitl_tcp_port(url: str) -> bool:
    """Whether ``url``'s port is one of ArduPilot SITL's TCP ports (5760 + 10·I, + 2, + 3) for I < 40."""
    try:
        port = int(url.rsplit(":", 1)[1])
    except (ValueError, IndexError):
        return False
    return 5760 <= port < 6160 and (port - 5760) % 10 in (0, 2, 3)


def parse_sysid_map(text: str | None) -> dict[int, int]:
    """``1=1,2=12`` → {1: 1, 2: 12}."""
    out: dict[int, int] = {}
    if not text:
        return out
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        a, sep, b = part.partition("=")
        try:
            uav, sysid = int(a), int(b)
        except ValueError:
            raise UavplanError(f"--sysid-map: expected UAV=SYSID, got {part!r}") from None
        if not sep or not 1 <= sysid <= 255:
            raise UavplanError(f"--sysid-map: expected UAV=SYSID with SYSID in 1..255, got {part!r}")
        out[uav] = sysid
    return out
