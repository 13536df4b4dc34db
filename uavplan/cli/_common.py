"""Small helpers the command modules share: JSON output, progress bars, warnings."""

from __future__ import annotations

import json
import math
import sys
import warnings
from contextlib import contextmanager
from typing import Any, Callable, Iterator


def add_quiet(parser) -> None:
    parser.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors and the result")


def add_json(parser) -> None:
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")


def to_jsonable(obj: Any) -> Any:
    """Turn numpy scalars/arrays and non-finite floats into plain JSON (inf/nan become null)."""
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        np = None
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if np is not None and isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if np is not None and isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def print_json(obj: Any) -> None:
    sys.stdout.write(json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")


def print_warnings(caught: list[warnings.WarningMessage], quiet: bool = False) -> None:
    if quiet:
        return
    for w in caught:
        sys.stderr.write(f"warning: {w.message}\n")


@contextmanager
def collect_warnings() -> Iterator[list[warnings.WarningMessage]]:
    """Collect the library's UserWarnings so the CLI can print them as ``warning: …`` lines."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield caught


def progress_callback(total: int, desc: str, quiet: bool = False) -> tuple[Callable[[int], None] | None, Callable[[], None]]:
    """A ``(update, close)`` pair drawing a bar on stderr when it is a terminal, else ``(None, noop)``.

    ``update(n)`` sets the completed count to ``n``.
    """
    if quiet or not sys.stderr.isatty():
        return None, lambda: None
    state = {"last": -1}
    width = 30

    def update(n: int) -> None:
        n = min(max(n, 0), total)
        frac = n / total if total else 1.0
        filled = int(frac * width)
        if filled == state["last"] and n != total:
            return
        state["last"] = filled
        sys.stderr.write(f"\r{desc} [{'#' * filled}{'.' * (width - filled)}] {n}/{total}")
        sys.stderr.flush()

    def close() -> None:
        if state["last"] >= 0:
            sys.stderr.write("\n")
            sys.stderr.flush()

    return update, close
