"""`uavplan mock-autopilot`: its help examples run as written, --seconds / --until-verified, --listen and busy ports."""

from __future__ import annotations

import re
import shlex
import socket
import threading

import pytest

from uavplan.cli import main
from uavplan.errors import LinkError, UavplanError
from uavplan.link.mock import MockAutopilot

from tests.helpers import export_paper15

FAST = ["--timeout", "3", "--timeout-scale", "0.3"]


def _free_consecutive_ports(n: int) -> int:
    """A base port with n consecutive free UDP ports on loopback."""
    for _ in range(50):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        base = s.getsockname()[1]
        s.close()
        if base + n > 65535:
            continue
        socks = []
        try:
            for i in range(n):
                t = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(t)
                t.bind(("127.0.0.1", base + i))
            return base
        except OSError:
            continue
        finally:
            for t in socks:
                t.close()
    raise RuntimeError("no free consecutive ports")


def _example_pairs() -> list[tuple[list[str], list[str]]]:
    """The (mock-autopilot, upload) command pairs in mock-autopilot's help text."""
    from uavplan.cli import cmd_mock_autopilot

    lines = [ln.strip() for ln in cmd_mock_autopilot.DESCRIPTION.split("examples")[1].splitlines()]
    cmds = [shlex.split(ln)[1:] for ln in lines if ln.startswith("uavplan ")]
    pairs = []
    for a, b in zip(cmds, cmds[1:]):
        if a[0] == "mock-autopilot" and b[0] == "upload":
            pairs.append((a, b))
    return pairs


def test_mock_autopilot_help_has_example_pairs():
    """Every mock-autopilot example in the help text is followed by the upload that goes with it."""
    from uavplan.cli import cmd_mock_autopilot

    text = cmd_mock_autopilot.DESCRIPTION.split("examples")[1]
    assert len(_example_pairs()) == text.count("uavplan mock-autopilot ") >= 2


@pytest.mark.parametrize("index", range(len(_example_pairs())))
def test_mock_autopilot_help_examples_work(tmp_path, capsys, index):
    """Each mock-autopilot example pair of the help text, run as written (ports moved), uploads a 3-UAV plan: exit 0."""
    pairs = _example_pairs()
    if index >= len(pairs):
        pytest.skip("fewer example pairs")
    mock_argv, upload_argv = pairs[index]
    if "--listen" not in mock_argv:  # the default, written out so that its port can be moved
        mock_argv = mock_argv + ["--listen", "udpin:127.0.0.1:14555"]
    out = export_paper15(tmp_path, "both", uavs=3)
    text = " ".join(mock_argv + upload_argv)
    ports = sorted({int(p) for p in re.findall(r"127\.0\.0\.1:(\d+)", text)})
    base = _free_consecutive_ports(len(ports))
    new = {p: base + i for i, p in enumerate(ports)}

    def fix(argv):
        argv = [re.sub(r"127\.0\.0\.1:(\d+)", lambda mo: f"127.0.0.1:{new[int(mo.group(1))]}", a) for a in argv]
        return [str(out) + a[3:] if a.startswith("out/") else a for a in argv]

    faulty = "--fail" in mock_argv  # the mock withholds an ack: give the uploader's retries time
    rc_mock: list[int] = []
    # The mock stops as soon as every vehicle's mission is read back; --seconds only bounds a failure.
    limit = ["--until-verified", "--seconds", "8" if faulty else "3"]
    th = threading.Thread(target=lambda: rc_mock.append(main(fix(mock_argv) + limit)))
    th.start()
    try:
        rc = main(fix(upload_argv) + ["--timeout", "2"] + (["--timeout-scale", "0.5"] if faulty else []))
    finally:
        th.join()
    text = capsys.readouterr().out
    assert rc == 0 and rc_mock == [0], text
    n = 1 if "uav1-" in " ".join(upload_argv) else 3
    assert f"all {n} mission(s) verified on board" in text


def test_mock_listen_port_out_of_range_is_bad_input(capsys):
    """`mock-autopilot --listen udpin:127.0.0.1:99999` is bad input (exit 2, an error line, no traceback)."""
    assert main(["mock-autopilot", "--listen", "udpin:127.0.0.1:99999", "--seconds", "0"]) == 2
    assert "port must be" in capsys.readouterr().err
    with pytest.raises(UavplanError):
        MockAutopilot(listen="udpout:127.0.0.1:0")


def test_mock_busy_port_cannot_bind(capsys):
    """A second mock on a port a first mock holds fails with "cannot bind" (exit 3), instead of sharing it."""
    with MockAutopilot(firmware="px4") as first:
        with pytest.raises(LinkError, match="cannot bind"):
            MockAutopilot(firmware="px4", listen=f"udpin:127.0.0.1:{first.port}")
        assert main(["mock-autopilot", "--listen", f"udpin:127.0.0.1:{first.port}", "--seconds", "0"]) == 3
    assert "cannot bind" in capsys.readouterr().err


def test_mock_autopilot_command_runs_and_stops(capsys):
    """`uavplan mock-autopilot --seconds` starts the vehicles, prints how to connect, stops, exit 0."""
    rc = main(
        [
            "mock-autopilot",
            "--listen",
            "udpin:127.0.0.1:0",
            "--firmware",
            "ardupilot",
            "--vehicles",
            "2",
            "--seconds",
            "0.2",
            "--fail",
            "no-final-ack:1",
            "--loss",
            "5",
        ]
    )
    text = capsys.readouterr().out
    assert rc == 0
    assert "sysid 1" in text and "sysid 2" in text and "--connect udpout:127.0.0.1:" in text
    assert main(["mock-autopilot", "--fail", "nonsense", "--seconds", "0.1"]) == 2


def test_until_verified_gives_up_after_seconds_with_what_it_holds(capsys):
    """--until-verified with nobody uploading still stops at --seconds, exit 0, saying it accepted nothing."""
    rc = main(["mock-autopilot", "--listen", "udpin:127.0.0.1:0", "--until-verified", "--seconds", "0.2"])
    assert rc == 0 and "sysid 1: 0 upload(s) accepted" in capsys.readouterr().out


def test_reboot_on_swap_options(capsys):
    """--reboot-on-swap [--reboot-s S] runs with --fly (exit 0); without --fly, --reboot-s without it, or a
    negative --reboot-s are bad input (exit 2) naming the option; the factory passes them to each vehicle."""
    from types import SimpleNamespace

    from uavplan.cli.cmd_mock_autopilot import _flying_factory

    base = ["mock-autopilot", "--listen", "udpin:127.0.0.1:0", "--seconds", "0.1"]
    assert main(base + ["--fly", "--reboot-on-swap", "--reboot-s", "5"]) == 0
    capsys.readouterr()
    assert main(base + ["--reboot-on-swap"]) == 2
    assert "--reboot-on-swap need --fly" in capsys.readouterr().err
    assert main(base + ["--fly", "--reboot-s", "5"]) == 2
    assert "--reboot-s needs --reboot-on-swap" in capsys.readouterr().err
    assert main(base + ["--fly", "--reboot-on-swap", "--reboot-s", "-1"]) == 2
    assert "--reboot-s must be >= 0" in capsys.readouterr().err
    for given, want in ((None, 20.0), (7.5, 7.5)):
        args = SimpleNamespace(speed=50.0, autostart=False, reboot_on_swap=True, reboot_s=given)
        fm = _flying_factory(args, None, {}, {}, {})(sysid=1, firmware="px4", listen="udpin:127.0.0.1:0", seed=0)
        try:
            assert fm.reboot_on_swap and fm.reboot_s == want
        finally:
            fm.stop()
