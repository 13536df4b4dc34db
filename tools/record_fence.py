"""Record what real autopilots keep of a geofence and rally points, and what they do with them (issue 25).

Starts each SITL build named by the environment (``UAVPLAN_SITL_ARDUPILOT``, ``UAVPLAN_SITL_PX4``;
docs/LINK.md, "SITL tests") and, with plain pymavlink (not uavplan's client):

- uploads the fence and rally points of missions/field-zones.toml as uavplan writes them
  (``uavplan.missions.fence``), then probes with every parameter slot, the altitude and the frame
  varied, and reads each list back (MISSION_TYPE_FENCE / MISSION_TYPE_RALLY);
- uploads one rally point in each global frame (0, 3, 5, 6), each after a few seconds without any, and keeps
  what the vehicle says about it (STATUSTEXT; its console too, which PX4 writes late) for four seconds (PX4
  warns "RTL: unsupported MAV_FRAME" for some);
- reads the fence parameters and their types (ArduPilot FENCE_*, PX4 GF_*) and SYS_STATUS's geofence
  bits, then enables the fence as ``uavplan upload --enable-fence`` does and reads them again;
- uploads the field's areas in three orders (as the scenario lists them, a circle first, circles last as uavplan
  writes them) with a mission whose waypoint is inside the keep-out zone, and records what the vehicle says
  of each fence and whether it then lets that mission arm (PX4 1.16 misreads a polygon after a circle);
- with that fence on board, uploads a mission with a waypoint inside the keep-out zone "substation"
  and one whose straight leg crosses it (waypoints outside), and records the upload's MISSION_ACK, what
  the vehicle says, and whether it then arms (PX4 in Mission mode; disarmed again at once).

Writes ``tests/data/autopilots/FIRMWARE-fence.json``; tests/link/test_recordings.py holds
``uavplan.link.storage`` and the mock autopilot to it. Re-record after a firmware update:

    UAVPLAN_SITL_ARDUPILOT=…/arducopter UAVPLAN_SITL_PX4=…/px4-folder \\
        .venv/bin/python tools/record_fence.py [--firmware ardupilot|px4|both]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import struct
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

os.environ.setdefault("MAVLINK20", "1")

from sitl_tests import harness  # noqa: E402
from sitl_tests.checks import Telemetry, command  # noqa: E402
from sitl_tests.harness import HOME, Gcs, m  # noqa: E402
from uavplan.missions.fence import fence_items, rally_items  # noqa: E402
from uavplan.model.geo import LocalPlane  # noqa: E402
from uavplan.model.scenario import load_scenario  # noqa: E402

OUT = ROOT / "tests" / "data" / "autopilots"
SCENARIO = ROOT / "missions" / "field-zones.toml"
FENCE, RALLY, MISSION = m.MAV_MISSION_TYPE_FENCE, m.MAV_MISSION_TYPE_RALLY, m.MAV_MISSION_TYPE_MISSION
PV_IN, PV_OUT = m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
C_IN, C_OUT, RP = m.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, m.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, m.MAV_CMD_NAV_RALLY_POINT
PARAMS = {
    "ardupilot": ["FENCE_ENABLE", "FENCE_TYPE", "FENCE_ACTION", "FENCE_RADIUS", "FENCE_ALT_MAX", "FENCE_MARGIN", "RALLY_TOTAL"],
    "px4": ["GF_ACTION", "GF_SOURCE", "GF_PREDICT", "GF_MAX_HOR_DIST", "GF_MAX_VER_DIST"],
}
INT_TYPES = {m.MAV_PARAM_TYPE_UINT8, m.MAV_PARAM_TYPE_INT8, m.MAV_PARAM_TYPE_UINT16, m.MAV_PARAM_TYPE_INT16}
INT_TYPES |= {m.MAV_PARAM_TYPE_UINT32, m.MAV_PARAM_TYPE_INT32}


def encode(v):
    """JSON has no NaN: write it as the string "NaN" (recursively)."""
    if isinstance(v, float) and math.isnan(v):
        return "NaN"
    if isinstance(v, dict):
        return {k: encode(x) for k, x in v.items()}
    if isinstance(v, list):
        return [encode(x) for x in v]
    return v


def as_dict(it) -> dict:
    return dict(
        seq=it.seq,
        frame=it.frame,
        command=it.command,
        current=0,
        autocontinue=it.autocontinue,
        param1=it.param1,
        param2=it.param2,
        param3=it.param3,
        param4=it.param4,
        x=it.x_int,
        y=it.y_int,
        z=it.z_m,
    )


def renumber(rows: list[dict]) -> list[dict]:
    return [dict(r, seq=i) for i, r in enumerate(rows)]


def probe_fence(base: list[dict]) -> list[dict]:
    """The field's fence again with every slot, the altitude and the frame varied (a triangle of the first three
    vertices of the first polygon, both circles kinds, a keep-in triangle)."""
    pv = [r for r in base if r["command"] == PV_OUT][:3]
    circle = next(r for r in base if r["command"] == C_OUT)
    keep_in = [r for r in base if r["command"] == PV_IN][:3]
    rows = [
        dict(pv[0], frame=0, param1=3.0, param2=2.5, param3=3.5, param4=4.5, z=12.25),
        dict(pv[1], frame=5, param1=3.0, z=-7.5),
        dict(pv[2], frame=3, param1=3.0, z=99.75),
        dict(circle, frame=0, param1=30.75, param2=1.5, param3=2.5, param4=3.5, z=5.5),
        dict(circle, frame=6, param1=1000.6),
        dict(circle, command=C_IN, frame=5, param1=2000.25, z=40.0),
        dict(keep_in[0], frame=3, param1=3.0, param2=7.0),
        dict(keep_in[1], frame=0, param1=3.0, param3=-1.0),
        dict(keep_in[2], frame=0, param1=3.0, param4=9.0, autocontinue=0),
    ]
    return renumber(rows)


def probe_rally(base: list[dict]) -> list[dict]:
    r = base[0]
    rows = [
        dict(r, frame=3, param1=1.5, param2=2.5, param3=3.5, param4=4.5, z=30.25),
        dict(r, frame=6, z=45.6),
        dict(r, frame=0, z=600.4),
        dict(r, frame=5, z=12.0),
        dict(r, frame=3, z=-7.5, autocontinue=0),
        dict(r, frame=3, x=r["x"] + 1234, y=r["y"] - 4321, z=120.9),
    ]
    return renumber(rows)


def upload(g: Gcs, rows: list[dict], mission_type: int) -> int:
    ack = None
    for _ in range(20):  # ArduPilot answers NO_SPACE until it is ready after boot
        ack = g.upload(rows, mission_type)
        if ack != m.MAV_MISSION_NO_SPACE:
            break
        time.sleep(0.5)
    return ack


def param(g: Gcs, name: str, bytewise: bool) -> dict | None:
    """{value, type} of a parameter (PX4's integers decoded from their bytes), None when the vehicle has none."""
    for _ in range(5):
        g.c.mav.param_request_read_send(*g.target, name.encode(), -1)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            msg = g.c.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.1)
            if msg is None or harness._pid(msg.param_id) != name:
                continue
            v = float(msg.param_value)
            if bytewise and msg.param_type in INT_TYPES:
                v = float(struct.unpack("<i", struct.pack("<f", msg.param_value))[0])
            return {"value": v, "type": int(msg.param_type)}
    return None


def set_param(g: Gcs, name: str, value: float, ptype: int, bytewise: bool) -> None:
    raw = struct.unpack("<f", struct.pack("<i", int(value)))[0] if bytewise and ptype in INT_TYPES else float(value)
    g.c.mav.param_set_send(*g.target, name.encode(), raw, ptype)
    time.sleep(0.3)


def geofence_bits(g: Gcs) -> dict | None:
    """SYS_STATUS's MAV_SYS_STATUS_GEOFENCE bit: present, enabled, healthy."""
    bit = m.MAV_SYS_STATUS_GEOFENCE
    end = time.monotonic() + 5.0
    while time.monotonic() < end:
        msg = g.c.recv_match(type="SYS_STATUS", blocking=True, timeout=0.2)
        if msg is not None and msg.get_srcSystem() == g.target[0]:
            return {
                "present": bool(msg.onboard_control_sensors_present & bit),
                "enabled": bool(msg.onboard_control_sensors_enabled & bit),
                "health": bool(msg.onboard_control_sensors_health & bit),
            }
    return None


def said(tel: Telemetry, v, since: int, seconds: float) -> tuple[list[str], list[str], int]:
    """STATUSTEXT and the console lines of the next ``seconds`` (vehicle console from offset ``since``)."""
    tel.statustext.clear()
    tel.pump(seconds)
    text = v.console.read_text(errors="replace")
    lines = [ln.strip() for ln in text[since:].splitlines() if ln.strip()]
    return [s.strip() for s in tel.statustext], lines[-20:], len(text)


def around_and_through(scen, plane: LocalPlane) -> dict[str, list[tuple[float, float]]]:
    """Waypoints (east, north metres from the base) near the keep-out zone "substation": ``inside`` has one at its
    centre, ``crossing`` flies straight across it (from 60 m south of it to 60 m north, both outside), ``around``
    passes it on the east, 50 m clear, and comes back on the west."""
    z = next(z for z in scen.airspace.zones if z.name == "substation")
    xy = [tuple(float(v) for v in plane.to_local(a, b)) for a, b in z.polygon]
    xs, ys = [p[0] for p in xy], [p[1] for p in xy]
    cx, cy = sum(xs) / len(xs), sum(ys) / len(ys)
    south, north = (cx, min(ys) - 60), (cx, max(ys) + 60)
    east, west = max(xs) + 50, min(xs) - 50
    return {
        "inside": [south, (cx, cy), north],
        "crossing": [south, north],
        "around": [south, (east, min(ys) - 20), (east, max(ys) + 20), north, (west, max(ys) + 20), (west, min(ys) - 20)],
    }


def checks_missions(scen, plane: LocalPlane, firmware: str) -> dict[str, list[dict]]:
    """A mission with a waypoint inside the keep-out zone "substation", and one whose straight leg crosses it with
    every waypoint outside (``around_and_through``)."""

    def wp(seq, cmd, e, n, z=30.0):
        lat, lon = plane.to_geo(e, n)
        return dict(
            seq=seq,
            frame=3,
            command=cmd,
            current=0,
            autocontinue=1,
            param1=0.0,
            param2=0.0,
            param3=0.0,
            param4=math.nan if firmware == "px4" else 0.0,
            x=int(round(float(lat) * 1e7)),
            y=int(round(float(lon) * 1e7)),
            z=z,
        )

    def mission(pts):
        out = []
        if firmware == "ardupilot":
            out.append(dict(wp(0, m.MAV_CMD_NAV_WAYPOINT, 0, 0, HOME[2]), frame=0))
        out.append(wp(len(out), m.MAV_CMD_NAV_TAKEOFF, 0, 0))
        for e, n in pts:
            out.append(wp(len(out), m.MAV_CMD_NAV_WAYPOINT, e, n))
        out.append(wp(len(out), m.MAV_CMD_NAV_LAND, 0, 0, 0.0))
        return out

    pts = around_and_through(scen, plane)
    return {"inside": mission(pts["inside"]), "crossing": mission(pts["crossing"])}


def record(firmware: str) -> dict:
    scen = load_scenario(SCENARIO)
    plane = LocalPlane(scen.base.lat, scen.base.lon)
    fence = [as_dict(it) for it in fence_items(scen.airspace)]
    rally = [as_dict(it) for it in rally_items(scen.airspace)]
    bytewise = firmware == "px4"
    if firmware == "ardupilot":
        v = harness.start_ardupilot(sysid=1)
        version = "ArduCopter 4.5.6 SITL (quad, copter.parm defaults)"
    else:
        v = harness.start_px4()
        version = "PX4 v1.16.0 SITL (SIH quadrotor)"
    cases, frames, checks, orders = [], [], [], []
    try:
        time.sleep(2.0)
        with Gcs(v.url, v.sysid) as g:
            tel = Telemetry(g)
            tel.request_streams(4)
            boot = {"fence": g.download(FENCE), "rally": g.download(RALLY)}
            params_before = {n: param(g, n, bytewise) for n in PARAMS[firmware]}
            bits_before = geofence_bits(g)
            for name, rows, mt in (
                ("field-zones-fence", fence, FENCE),
                ("field-zones-rally", rally, RALLY),
                ("probe-fence", probe_fence(fence), FENCE),
                ("probe-rally", probe_rally(rally), RALLY),
                ("cleared-fence", [], FENCE),
                ("cleared-rally", [], RALLY),
            ):
                ack = upload(g, rows, mt)
                got = g.download(mt)
                cases.append(dict(name=name, mission_type=mt, ack=ack, sent=rows, received=got))
                print(f"{firmware} {name}: ack {ack}, sent {len(rows)}, received {len(got)}")
            pos = len(v.console.read_text(errors="replace"))
            for fr in (3, 6, 0, 5):
                row = dict(rally[0], frame=fr)
                upload(g, [], RALLY)  # none stored for a while: what the vehicle says next is of this frame only
                text, console, pos = said(tel, v, pos, 3.0)
                ack = upload(g, [row], RALLY)
                text, console, pos = said(tel, v, pos, 4.0)
                got = g.download(RALLY)
                frames.append(dict(frame=fr, ack=ack, sent=[row], received=got, statustext=text, console=console))
                print(f"{firmware} rally frame {fr}: ack {ack}, said {sorted(set(text))}")
            # The order of the areas: the zones as the scenario lists them (the circle between two polygons), a
            # circle first, and uavplan's order (circles last); each with a mission whose waypoint is in the substation.
            orders = []
            assert [r["command"] for r in fence] == [PV_OUT] * 5 + [PV_IN] * 4 + [C_OUT], "the field's fence changed"
            subst, club, mast = fence[0:5], fence[5:9], fence[9:10]  # uavplan's order: polygons, then circles
            inside = checks_missions(scen, plane, firmware)["inside"]
            for name, rows in (
                ("zone-order", subst + mast + club),
                ("circle-first", mast + subst),
                ("circles-last", subst + club + mast),
            ):
                upload(g, [], MISSION)  # no mission: the fence's own messages first
                upload(g, rally, RALLY)  # in frame 3 (the frame cases leave one PX4 complains about)
                tel.pump(2.0)
                tel.statustext.clear()
                ack = upload(g, renumber(rows), FENCE)
                tel.pump(4.0)
                fence_said = [s.strip() for s in tel.statustext]
                upload(g, inside, MISSION)
                text, _, pos = said(tel, v, pos, 3.0)
                arm = None
                if firmware == "px4":
                    command(g, m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4)
                    arm = command(g, m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                    if arm == m.MAV_RESULT_ACCEPTED:
                        command(g, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
                    tel.pump(2.0)
                orders.append(
                    dict(
                        name=name,
                        ack=ack,
                        commands=[r["command"] for r in rows],
                        fence_said=fence_said,
                        inside_said=text,
                        inside_arm_result=arm,
                    )
                )
                print(f"{firmware} fence order {name}: said {fence_said}; inside mission: {text}, arm {arm}")
            # The field's fence and rally point on board, then the fence enabled as upload --enable-fence does.
            upload(g, fence, FENCE)
            upload(g, rally, RALLY)
            if firmware == "ardupilot":
                t = params_before["FENCE_TYPE"]
                set_param(g, "FENCE_TYPE", int(t["value"]) | 4, t["type"], False)
                e = params_before["FENCE_ENABLE"]
                set_param(g, "FENCE_ENABLE", 1, e["type"], False)
            else:
                a = params_before["GF_ACTION"]
                if a["value"] not in (2, 3, 4, 5):
                    set_param(g, "GF_ACTION", 2, a["type"], True)
            time.sleep(1.0)
            params_after = {n: param(g, n, bytewise) for n in PARAMS[firmware]}
            bits_after = geofence_bits(g)
            for name, rows in checks_missions(scen, plane, firmware).items():
                upload(g, [], MISSION)
                tel.pump(1.0)
                ack = upload(g, rows, MISSION)
                text, console, pos = said(tel, v, pos, 3.0)
                arm = None
                if firmware == "px4":
                    command(g, m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 4)
                    arm = command(g, m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                    more, console2, pos = said(tel, v, pos, 2.0)
                    text += more
                    console += console2
                    if arm == m.MAV_RESULT_ACCEPTED:
                        command(g, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)  # force: on the ground, at once
                        tel.pump(2.0)
                checks.append(dict(name=name, ack=ack, sent=rows, statustext=text, console=console, arm_result=arm))
                print(f"{firmware} mission {name}: ack {ack}, arm {arm}, said {text}")
    finally:
        v.stop()
    return dict(
        format="uavplan-autopilot-fence-recording",
        version=1,
        autopilot=version,
        firmware=firmware,
        recorded_with="tools/record_fence.py (plain pymavlink: MISSION_ITEM_INT up, MISSION_REQUEST_INT down)",
        scenario="missions/field-zones.toml",
        home=list(HOME),
        boot=boot,
        cases=cases,
        rally_frames=frames,
        params_before=params_before,
        geofence_status_before=bits_before,
        params_enabled=params_after,
        geofence_status_enabled=bits_after,
        mission_checks=checks,
        fence_orders=orders,
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--firmware", choices=["ardupilot", "px4", "both"], default="both")
    args = ap.parse_args(argv)
    todo = ["ardupilot", "px4"] if args.firmware == "both" else [args.firmware]
    OUT.mkdir(parents=True, exist_ok=True)
    for fw in todo:
        reason = harness.ardupilot_skip_reason() if fw == "ardupilot" else harness.px4_skip_reason()
        if reason:
            print(f"{fw}: {reason}", file=sys.stderr)
            return 2
        rec = record(fw)
        text = json.dumps(encode(rec), indent=1, allow_nan=False)
        path = OUT / f"{fw}-fence.json"
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(text + "\n")
        tmp.replace(path)
        print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
