"""Is the mission a vehicle holds the one that was sent? Compared as the vehicle keeps it (``storage``)."""

from __future__ import annotations

import math
from typing import Sequence

from uavplan.errors import VerifyError
from uavplan.link._mav import command_name, f32, normalize_frame
from uavplan.link.storage import LOCATED_COMMANDS, has_home_slot, stored_item
from uavplan.missions.items import POSITIONAL_COMMANDS, MissionItem


def values_close(a: float, b: float, tol: float) -> bool:
    """``|a - b| <= tol``, with NaN equal only to NaN (an unused parameter slot)."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= tol


def mission_differences(
    sent: Sequence[MissionItem], received: Sequence[MissionItem], firmware: str, limit: int = 10
) -> list[str]:
    """Human-readable differences between two wire lists (empty when they match).

    Each sent item is compared **as the vehicle keeps it** (``storage.stored_item``: the fields
    ArduCopter 4.5.6 and PX4 1.16 drop, round or rewrite, recorded on the real autopilots; see
    docs/LINK.md, "What the autopilots keep"): command, position (1e-7°), altitude (1 cm), the
    four parameters (float32 precision) and autocontinue. Frames are compared for items with a
    position, modulo the INT/non-INT numbering (6 ≡ 3, 5 ≡ 0); for a command without a position
    the frame carries no meaning and ArduPilot reads back 0 whatever was sent. ArduPilot's home
    slot (seq 0 of a mission) is skipped: the vehicle replaces it with its own home.

    Fence and rally lists (``mission_type`` FENCE / RALLY, issue 25) are compared the same way, as
    each firmware keeps them (recorded: tests/data/autopilots/*-fence.json); they have no home slot,
    and their frame is compared (it says whether a rally point's altitude is above home or sea level).
    """
    diffs: list[str] = []
    what = {1: "fence item", 2: "rally point"}.get(sent[0].mission_type if sent else 0, "item")
    if len(sent) != len(received):
        diffs.append(f"{what} count: sent {len(sent)}, vehicle holds {len(received)}")
        return diffs
    first = 1 if has_home_slot(sent, firmware) else 0
    for i in range(first, len(sent)):
        kept = stored_item(sent[i], firmware)
        fields = _item_differences(sent[i], kept, received[i])
        if fields:
            diffs.append(f"{what} {i} ({command_name(kept.command)}): " + "; ".join(fields))
            if len(diffs) >= limit:
                diffs.append("…")
                break
    return diffs


def _item_differences(sent: MissionItem, a: MissionItem, b: MissionItem) -> list[str]:
    """What differs between ``a`` (``sent`` as the vehicle keeps it) and the item ``b`` it returned."""
    fields: list[str] = []
    if a.command != b.command:
        fields.append(f"command {command_name(a.command)} != {command_name(b.command)}")
    elif (a.command in POSITIONAL_COMMANDS or a.command in LOCATED_COMMANDS) and normalize_frame(a.frame) != normalize_frame(
        b.frame
    ):
        fields.append(f"frame {sent.frame} != {b.frame}")
    for name in ("param1", "param2", "param3", "param4"):
        va, vb = f32(getattr(a, name)), f32(getattr(b, name))
        if not values_close(va, vb, 1e-6 * max(1.0, abs(va))):
            orig = getattr(sent, name)
            kept = "" if values_close(va, f32(orig), 0.0) else f" (kept as {va!r})"
            fields.append(f"{name} {orig!r}{kept} != {vb!r}")
    if abs(a.x_int - b.x_int) > 1:
        fields.append(f"x/lat {a.x_lat:.7f} != {b.x_lat:.7f}")
    if abs(a.y_int - b.y_int) > 1:
        fields.append(f"y/lon {a.y_lon:.7f} != {b.y_lon:.7f}")
    if not values_close(f32(a.z_m), f32(b.z_m), 0.01 + 1e-6 * abs(a.z_m)):
        fields.append(f"z {a.z_m!r} != {b.z_m!r}")
    if int(a.autocontinue) != int(b.autocontinue):
        fields.append(f"autocontinue {a.autocontinue} != {b.autocontinue}")
    return fields


def verify_mission(sent: Sequence[MissionItem], received: Sequence[MissionItem], firmware: str, who: str = "vehicle") -> None:
    """Raise ``VerifyError`` listing the differences when the vehicle's mission is not what was sent."""
    diffs = mission_differences(sent, received, firmware)
    if diffs:
        what = {1: "fence", 2: "rally point list"}.get(sent[0].mission_type if sent else 0, "mission")
        raise VerifyError(f"{who}: the {what} read back differs from the one sent: " + " | ".join(diffs))
