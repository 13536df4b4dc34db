"""Key-by-key checks of the JSON files uavplan reads back (plan.json, export manifests).

A hand-edited or damaged file gets one message naming the file and the key's path
(``uavs[1].route``), never a traceback from the code that later uses the value.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence


def is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def show(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


class Schema:
    """Checks one JSON document key by key; each failure names the file and the key's path."""

    def __init__(self, path: Path, error: type[Exception]) -> None:
        self.path, self.error = path, error

    def fail(self, key: str, want: str, got: Any) -> None:
        raise self.error(f"{self.path}: key {key!r}: expected {want}, got {show(got)} (was the file edited? write it again)")

    def keys(self, obj: Any, key: str, allowed: set[str], required: Sequence[str]) -> dict:
        if not isinstance(obj, dict):
            self.fail(key, "an object", obj)
        unknown = sorted(set(obj) - allowed)
        if unknown:
            where = f"{key}.{unknown[0]}" if key else unknown[0]
            raise self.error(f"{self.path}: unknown key {where!r} (known: {', '.join(sorted(allowed))})")
        for k in required:
            if k not in obj:
                where = f"{key}.{k}" if key else k
                raise self.error(f"{self.path}: missing key {where!r}")
        return obj

    def int_(self, obj: dict, k: str, key: str, lo: int | None = None) -> None:
        if k in obj and not (is_int(obj[k]) and (lo is None or obj[k] >= lo)):
            self.fail(key, "a whole number" + (f" >= {lo}" if lo is not None else ""), obj[k])

    def num(self, obj: dict, k: str, key: str, null: bool = False, lo: float | None = None) -> None:
        if k not in obj or (null and obj[k] is None):
            return
        if not (is_num(obj[k]) and (lo is None or obj[k] >= lo)):
            self.fail(key, "a finite number" + (f" >= {lo:g}" if lo is not None else "") + (" or null" if null else ""), obj[k])

    def type_(self, obj: dict, k: str, key: str, kind: type, want: str) -> None:
        if k in obj and not isinstance(obj[k], kind):
            self.fail(key, want, obj[k])

    def ids(self, obj: dict, k: str, key: str, nonempty: bool = True) -> None:
        v = obj.get(k)
        if not isinstance(v, list) or (nonempty and not v) or not all(is_int(x) and x > 0 for x in v):
            self.fail(key, "a non-empty list of positive node ids", v)

    def num_map(self, obj: dict, k: str, key: str) -> None:
        v = obj.get(k)
        if k in obj and not (isinstance(v, dict) and all(is_num(x) for x in v.values())):
            self.fail(key, "an object of node id -> number", v)
