"""How long things take: the timing models every duration in uavplan comes from.

A ``TimingModel`` is bound to one UAV's geometry (``bind``) and then answers two questions the
evaluator asks (SPEC §2–3):

* ``step_times(paths)``: the duration of every step of every path, shape (P, K-1), for paths
  of shape (P, K) holding local indices (0 = base, 1..m = the UAV's nodes);
* ``base_to_node_s()``: ``t_is0`` of the waiting factor, the model's shortest time from the
  base to each node, shape (m,).

``PaperTiming`` is the paper's model (distance / speed) with SPEC §2's optional realism terms
(dwell at each visit, take-off and landing at the base), all 0 by default.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np

from uavplan.errors import ScenarioError


class BoundTiming(Protocol):
    def step_times(self, paths: np.ndarray) -> np.ndarray: ...

    def base_to_node_s(self) -> np.ndarray: ...


class TimingModel(Protocol):
    name: str

    def bind(self, pos_xy: np.ndarray, speed_mps: float, altitude_m: float) -> BoundTiming: ...

    def describe(self) -> dict[str, Any]: ...


def distance_matrix(pos_xy: np.ndarray) -> np.ndarray:
    """Euclidean distances between all rows of ``pos_xy`` (n, 2) on the local plane."""
    diff = pos_xy[:, None, :] - pos_xy[None, :, :]
    return np.sqrt((diff**2).sum(axis=-1))


@dataclass(frozen=True)
class PaperTiming:
    """The paper's model: a leg lasts distance / speed (SPEC §2), plus optional fixed terms.

    ``dwell_s`` is spent at each node visit (after the arrival, so it delays the next leg);
    ``takeoff_s`` is added to the first leg and ``landing_s`` to the last; ``t_is0`` is the
    straight flight from the base plus ``takeoff_s``.
    """

    dwell_s: float = 0.0
    takeoff_s: float = 0.0
    landing_s: float = 0.0
    name: str = "paper"

    def __post_init__(self) -> None:
        for f in ("dwell_s", "takeoff_s", "landing_s"):
            v = getattr(self, f)
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"timing: {f} must be a finite number >= 0, got {v}")

    def bind(self, pos_xy: np.ndarray, speed_mps: float, altitude_m: float = 0.0) -> "_BoundPaper":
        return _BoundPaper(self, np.asarray(pos_xy, dtype=float), float(speed_mps))

    def describe(self) -> dict[str, Any]:
        d = asdict(self)
        d["model"] = d.pop("name")
        return d


class _BoundPaper:
    def __init__(self, model: PaperTiming, pos_xy: np.ndarray, speed_mps: float) -> None:
        self.model = model
        self.leg_s = distance_matrix(pos_xy) / speed_mps
        # Departing a node costs the dwell there; departing the base costs nothing extra.
        self._depart_extra = np.full(len(pos_xy), model.dwell_s)
        self._depart_extra[0] = 0.0

    def step_times(self, paths: np.ndarray) -> np.ndarray:
        a = paths[:, :-1]
        b = paths[:, 1:]
        dt = self.leg_s[a, b]
        m = self.model
        if m.dwell_s:
            dt = dt + self._depart_extra[a]
        if m.takeoff_s:
            dt[:, 0] += m.takeoff_s
        if m.landing_s:
            dt[:, -1] += m.landing_s
        return dt

    def base_to_node_s(self) -> np.ndarray:
        return self.leg_s[0, 1:] + self.model.takeoff_s


# Scenarios that do not say which model they use get this one.
DEFAULT_TIMING = "paper"
TIMING_KINDS = ("paper",)


def timing_from_config(kind: str | None, table: dict[str, Any] | None, where: str) -> TimingModel:
    """Build the model named by ``[fleet] timing`` with the optional ``[timing]`` table.

    ``where`` names the file for error messages.
    """
    kind = DEFAULT_TIMING if kind is None else kind
    table = dict(table or {})
    if kind == "paper":
        allowed = {"dwell_s", "takeoff_s", "landing_s"}
        unknown = sorted(set(table) - allowed)
        if unknown:
            raise ScenarioError(
                f"{where}: [timing] unknown key(s) {', '.join(unknown)} for timing = \"paper\" "
                f"(allowed: {', '.join(sorted(allowed))})"
            )
        for k, v in table.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ScenarioError(f"{where}: [timing] {k} must be a number, got {v!r}")
        try:
            return PaperTiming(**{k: float(v) for k, v in table.items()})
        except ValueError as exc:
            raise ScenarioError(f"{where}: {exc}") from None
    raise ScenarioError(
        f"{where}: [fleet] timing must be one of {', '.join(repr(k) for k in TIMING_KINDS)}, got {kind!r}"
    )
