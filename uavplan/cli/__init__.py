"""The ``uavplan`` command line: a thin layer, one module per command.

Each command lives in ``uavplan/cli/cmd_<name>.py`` and defines ``NAME``, ``HELP``,
``DESCRIPTION`` (with an example), ``ORDER`` (its place in ``--help``), ``add_arguments(parser)``
and ``run(args) -> int``; ``PLANS = True`` marks the commands that run the planners (they run in
``kernels.for_command``: the compiled kernels once compiled, see uavplan/kernels.py). The commands are discovered here, so adding one touches no other
file. A command parses, makes one library call, prints or writes. Commands do not import each
other: what several share lives in ``_common.py`` (output options, JSON, progress bars, warnings),
``_planning.py`` (plan and replan) and ``_routes.py`` (evaluate and route).

Exit codes: 0 ok, 1 the plan is infeasible or a vehicle failed, 2 bad input, 3 link failure.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys
from typing import NoReturn

from uavplan.cli._common import link_hints
from uavplan.errors import EXIT_INPUT, EXIT_LINK, LinkError, UavplanError

EPILOG = """\
exit codes: 0 ok, 1 plan infeasible or a vehicle failed, 2 bad input, 3 link failure

typical workflow:
  uavplan validate missions/paper-43.toml
  uavplan plan missions/paper-43.toml -o out/
  uavplan simulate out/plan.json --cycles 20
  uavplan upload out/ --connect udpin:127.0.0.1:14550
"""


def _command_modules():
    import uavplan.cli as pkg

    mods = []
    for info in pkgutil.iter_modules(pkg.__path__):
        if info.name.startswith("cmd_"):
            mods.append(importlib.import_module(f"uavplan.cli.{info.name}"))
    mods.sort(key=lambda m: (getattr(m, "ORDER", 100), m.NAME))
    return mods


class _Parser(argparse.ArgumentParser):
    """argparse that exits with our bad-input code and an ``error:`` line."""

    def error(self, message: str) -> NoReturn:  # noqa: D401 - argparse API
        self.print_usage(sys.stderr)
        sys.stderr.write(f"error: {message}\n")
        raise SystemExit(EXIT_INPUT)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="uavplan",
        description=(
            "Plan balanced persistent-monitoring patrols for a fleet of multirotor UAVs, "
            "turn them into PX4/ArduPilot missions, and upload and verify them over MAVLink."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=_version())
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details to stderr")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for mod in _command_modules():
        p = sub.add_parser(
            mod.NAME,
            help=mod.HELP,
            description=getattr(mod, "DESCRIPTION", mod.HELP),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run, _plans=getattr(mod, "PLANS", False))
    return parser


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"uavplan {version('uavplan')}"
    except PackageNotFoundError:  # running from a source tree
        return "uavplan (source)"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s: %(message)s",
    )
    logging.captureWarnings(True)
    if not getattr(args, "_run", None):
        parser.print_help(sys.stderr)
        return EXIT_INPUT
    urls = list(getattr(args, "connect", None) or [])
    if isinstance(getattr(args, "connect", None), str):
        urls = [args.connect]
    try:
        if args._plans:
            from uavplan import kernels

            with kernels.for_command("uavplan.planning.compile_kernels"):
                code = int(args._run(args) or 0)
        else:
            code = int(args._run(args) or 0)
        sys.stdout.flush()  # a closed pipe (`uavplan validate … | head -3`) shows up here, not at exit
    except UavplanError as exc:
        sys.stderr.write(f"error: {exc}\n")
        if isinstance(exc, LinkError) and exc.exit_code == EXIT_LINK:
            for hint in link_hints(str(exc), urls):
                sys.stderr.write(hint + "\n")
        return exc.exit_code
    except KeyboardInterrupt:
        sys.stderr.write(("\n" if sys.stderr.isatty() else "") + "error: interrupted (Ctrl-C)\n")  # "\n" ends a progress bar
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_BROKEN_PIPE
    if code == EXIT_LINK and urls:  # vehicles that never answered (the command printed their errors)
        for hint in link_hints("", urls):
            sys.stderr.write(hint + "\n")
    return code


EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report it
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE: the reader went away; nothing is printed


def _silence_stdout() -> None:
    """After a broken pipe: point stdout at /dev/null so the interpreter's final flush stays quiet."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # stdout is not a real file (tests): nothing to silence
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
