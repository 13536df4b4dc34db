"""Record what a real ArduCopter SITL sends while it flies a continuous uavplan mission.

Usage (from the project root, with the SITL builds named as for sitl_tests/):

    python tools/record_flight.py PLAN.json OUT.jsonl [--cycles 2]

Exports PLAN.json's UAV 1 as a continuous ArduPilot mission, starts one ArduCopter SITL at 10x,
uploads, arms in GUIDED, switches to AUTO, sends MISSION_START, and writes every message the
vehicle sends (type, time_boot_ms where it has one, the fields watch uses) as JSON lines until
the vehicle disarms after the last LAND. The flying mock (uavplan/link/flying.py) is held to
these recordings: which MISSION_ITEM_REACHED are sent, MISSION_CURRENT, modes, battery.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sitl_tests import harness  # noqa: E402
from sitl_tests.checks import Telemetry, command, m  # noqa: E402
from sitl_tests.conftest import uavplan  # noqa: E402

KEEP = {
    "HEARTBEAT": ("base_mode", "custom_mode", "system_status"),
    "MISSION_CURRENT": ("seq", "total", "mission_state", "mission_mode"),
    "MISSION_ITEM_REACHED": ("seq",),
    "GLOBAL_POSITION_INT": ("lat", "lon", "relative_alt", "vx", "vy"),
    "SYS_STATUS": ("voltage_battery", "current_battery", "battery_remaining"),
    "BATTERY_STATUS": ("battery_remaining", "current_consumed"),
    "EXTENDED_SYS_STATE": ("landed_state",),
    "STATUSTEXT": ("text",),
    "SYSTEM_TIME": ("time_boot_ms",),
}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("plan")
    ap.add_argument("out")
    ap.add_argument("--cycles", type=int, default=2)
    ap.add_argument("--wall-limit-s", type=float, default=400)
    a = ap.parse_args()
    d = Path(tempfile.mkdtemp(prefix="uavplan-rec-"))
    uavplan(
        "export",
        a.plan,
        "--firmware",
        "ardupilot",
        "--swap",
        "continuous",
        "--cycles",
        str(a.cycles),
        "-o",
        str(d),
        "-q",
        check=True,
    )
    v = harness.start_ardupilot(sysid=1)
    try:
        p = uavplan("upload", str(d), "--connect", v.url, "--firmware", "ardupilot", "--uav", "1", "--timeout", "30")
        if p.returncode:
            print(p.stdout, p.stderr)
            return 1
        counts: dict[str, int] = {}
        with harness.Gcs(v.url, 1) as g, open(a.out, "w") as out:
            tel = Telemetry(g)
            orig = tel.on
            t0 = time.monotonic()

            def on(msg):
                orig(msg)
                t = msg.get_type()
                counts[t] = counts.get(t, 0) + 1
                if t in KEEP:
                    rec = {"type": t, "wall": round(time.monotonic() - t0, 3), "boot_ms": tel.boot_ms}
                    rec.update({k: getattr(msg, k, None) for k in KEEP[t]})
                    out.write(json.dumps(rec) + "\n")

            tel.on = on
            tel.request_streams(10)
            tel.arm(lambda: g.c.set_mode("GUIDED"), 60, "ArduCopter")
            g.c.set_mode("AUTO")
            tel.pump(0.5)
            print("MISSION_START", command(g, m.MAV_CMD_MISSION_START, 0, 0))
            tel.follow(a.wall_limit_s)
            tel.pump(3.0)
        print(json.dumps(counts))
        print("reached", tel.reached)
    finally:
        v.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
