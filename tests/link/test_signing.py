"""MAVLink 2 signing: signed uploads succeed; unsigned and wrong-key uploads are ignored by the vehicle."""

from __future__ import annotations


import pytest

from uavplan.errors import LinkError, UavplanError, UploadError
from uavplan.link import Timeouts, connect, load_signing_key, mission_differences, parse_signing_key, upload_and_verify
from uavplan.link._mav import mavlink
from uavplan.link.mock import MockAutopilot
from uavplan.missions.items import Mission, MissionItem

KEY = bytes(range(32))
OTHER = bytes(reversed(range(32)))
FAST = Timeouts(count_s=0.1, item_s=0.05, ack_s=0.1, retries=3, attempts=2, param_s=0.15, heartbeat_s=1.0)
REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def mission(firmware="px4"):
    items = tuple(
        MissionItem(seq=i, command=mavlink.MAV_CMD_NAV_WAYPOINT, frame=REL, x_lat=47 + i * 1e-4, y_lon=8.0, z_m=20)
        for i in range(6)
    )
    return Mission(uav_id=1, firmware=firmware, home=(47.0, 8.0, 400.0), items=items)


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_signed_upload_succeeds(firmware):
    """Client and vehicle share the key: the upload verifies and every message the vehicle took was signed."""
    with MockAutopilot(firmware=firmware, signing_key=KEY) as mock, connect(mock.url, signing_key=KEY) as link:
        rep = upload_and_verify(link, mission(firmware), timeouts=FAST)
        assert rep.verified
        assert mission_differences(mission(firmware).wire_items(), mock.mission, firmware) == []
        assert mock.rejected == 0


def test_unsigned_upload_is_ignored():
    """Without a key the client hears the vehicle, but the vehicle ignores its unsigned mission: failure, store untouched."""
    with MockAutopilot(firmware="px4", signing_key=KEY) as mock, connect(mock.url) as link:
        with pytest.raises(UploadError):
            upload_and_verify(link, mission(), timeouts=FAST)
        assert mock.transfers == 0 and mock.mission == []
        assert mock.rejected > 0
        assert mock.count("MISSION_COUNT") == 0


def test_wrong_key_upload_fails():
    """With the wrong key neither side accepts the other: a LinkError mentioning signing, nothing stored."""
    with MockAutopilot(firmware="px4", signing_key=KEY) as mock, connect(mock.url, signing_key=OTHER) as link:
        with pytest.raises(LinkError, match="signing") as exc:
            upload_and_verify(link, mission(), timeouts=FAST)
        assert exc.value.exit_code == 3
        assert mock.transfers == 0 and mock.mission == []
        assert mock.rejected > 0


def test_key_file_formats(tmp_path):
    """A key file holds 32 raw bytes or 64 hex characters (newline allowed); anything else is refused."""
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    hexf = tmp_path / "hex.key"
    hexf.write_text(KEY.hex().upper() + "\n")
    assert load_signing_key(raw) == KEY
    assert load_signing_key(hexf) == KEY
    bad = tmp_path / "bad.key"
    bad.write_text("secret\n")
    with pytest.raises(UavplanError, match="32 raw bytes or 64 hex"):
        load_signing_key(bad)
    with pytest.raises(UavplanError, match="cannot read"):
        load_signing_key(tmp_path / "missing.key")
    with pytest.raises(UavplanError):
        parse_signing_key(KEY[:31])
