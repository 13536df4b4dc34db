"""What would fit when a replan cannot meet every period: changes tried with the same settings and seed.

After ``allocate.replan`` leaves the survivors late, ``replan_alternatives`` tries the two
changes an operator can make without editing the scenario, and says what each gives:

- more steps per cycle, as many more as the worst UAV has late sites (one more visit each);
- with several UAVs lost, keeping the last of them flying.

Pure: it plans, reads no file and prints nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from uavplan.errors import UavplanError
from uavplan.options import NAMES, OptionNames
from uavplan.plan import Plan
from uavplan.scenario import Scenario


@dataclass(frozen=True)
class Alternative:
    """One change tried after a replan missed periods, and what it gave.

    ``kind`` is ``"more_steps"`` (``steps`` per cycle; ``uav`` has the most late sites,
    ``late_sites`` of them) or ``"keep_flying"`` (only ``lost`` are lost, ``kept`` flies on).
    ``outcome`` says it in words: "would meet every period", "would still miss …", "would not fit (…)".
    """

    kind: str
    lost: tuple[int, ...]
    steps: int | None
    feasible: bool
    outcome: str
    uav: int | None = None
    late_sites: int = 0
    kept: int | None = None


def replan_alternatives(
    old: Plan,
    scenario: Scenario,
    lost: Sequence[int],
    new: Plan,
    seed: int | None = None,
    allocator: str = "balanced",
    names: OptionNames = NAMES,
) -> list[Alternative]:
    """The alternatives to ``new`` (the replan of ``old`` without ``lost``), each planned with ``seed`` and ``allocator``
    (an outcome that does not fit quotes ``replan``'s message, its choices named as ``names`` says)."""
    from uavplan.allocate import replan

    def attempt(lost_: Sequence[int], steps: int | None) -> tuple[bool, str]:
        try:
            p = replan(old, scenario, list(lost_), seed=seed, steps=steps, allocator=allocator, names=names)
        except UavplanError as exc:
            return False, f"would not fit ({exc})"
        if p.feasible:
            return True, "would meet every period"
        return False, f"would still miss {len(p.failures)} period(s) or the endurance"

    late: dict[int, int] = {}
    for f in new.failures:
        if f.node is not None:
            late[f.uav] = late.get(f.uav, 0) + 1
    out: list[Alternative] = []
    if late:
        uid, count = max(late.items(), key=lambda kv: kv[1])
        more = new.steps + count
        ok, outcome = attempt(lost, more)
        out.append(Alternative("more_steps", tuple(lost), more, ok, outcome, uav=uid, late_sites=count))
    if len(lost) > 1:
        ok, outcome = attempt(lost[:-1], None)
        out.append(Alternative("keep_flying", tuple(lost[:-1]), None, ok, outcome, kept=lost[-1]))
    return out
