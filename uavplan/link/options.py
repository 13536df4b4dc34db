"""What a caller tunes about a link: protocol timeouts and retries, how links are opened, how messages name options."""

from __future__ import annotations

from dataclasses import dataclass, replace

from uavplan.errors import UavplanError
from uavplan.link import _mav
from uavplan.options import OptionNames as OptionNames  # defined with the library's other names; importable from here too


@dataclass(frozen=True)
class Timeouts:
    """Protocol timeouts (s) and retry limits; the defaults are the MAVLink mission-protocol ones.

    ``retries``: resends of one message (count, item, request) before a transfer attempt gives up.
    ``attempts``: whole transfers tried (after a cancel, a bad sequence or exhausted retries).
    ``no_space_wait_s``: how long NO_SPACE to a count is taken for "still booting" and retried.
    """

    count_s: float = _mav.COUNT_TIMEOUT_S
    item_s: float = _mav.ITEM_TIMEOUT_S
    ack_s: float = _mav.ACK_TIMEOUT_S
    retries: int = _mav.RETRIES
    attempts: int = 3
    no_space_wait_s: float = 10.0
    no_space_backoff_s: float = 0.5
    param_s: float = 1.0
    heartbeat_s: float = 5.0

    def __post_init__(self) -> None:
        for name in ("count_s", "item_s", "ack_s", "param_s", "heartbeat_s", "no_space_backoff_s"):
            if getattr(self, name) <= 0:
                raise UavplanError(f"timeouts: {name} must be > 0, got {getattr(self, name)}")
        if self.retries < 0 or self.attempts < 1 or self.no_space_wait_s < 0:
            raise UavplanError(
                f"timeouts: need retries >= 0, attempts >= 1, no_space_wait_s >= 0; got {self.retries}, {self.attempts}, {self.no_space_wait_s}"
            )

    def scaled(self, factor: float) -> "Timeouts":
        """Every timeout multiplied by ``factor`` (slow radio links, or fast tests)."""
        return replace(
            self,
            count_s=self.count_s * factor,
            item_s=self.item_s * factor,
            ack_s=self.ack_s * factor,
            param_s=self.param_s * factor,
            no_space_backoff_s=self.no_space_backoff_s * factor,
        )


DEFAULT_TIMEOUTS = Timeouts()


@dataclass(frozen=True)
class LinkOptions:
    """How links to vehicles are opened: our own MAVLink system id, the signing key, the heartbeat wait (s)."""

    source_system: int = 255
    signing_key: bytes | None = None
    heartbeat_s: float = 10.0

    def __post_init__(self) -> None:
        if not 1 <= self.source_system <= 255:
            raise UavplanError(f"source_system must be 1..255, got {self.source_system}")
        if not self.heartbeat_s > 0:
            raise UavplanError(f"heartbeat_s must be > 0, got {self.heartbeat_s}")
