"""Scripted time windows of the gnss unit's String parameters (outages, outlier windows).

``"t0-t1,t2-t3"`` in seconds since the scenario epoch.  Standard library only: the unit's
interface checks the syntax with the same parser the model uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["GnssConfigError", "Window", "parse_windows", "windows_problem"]


class GnssConfigError(ValueError):
    """A parameter of the gnss unit is invalid; the message names the parameter."""


@dataclass(frozen=True)
class Window:
    """A scripted time window ``[start_s, end_s)`` in seconds since the scenario epoch."""

    start_s: float
    end_s: float

    def contains(self, t_s: float) -> bool:
        """True when ``start_s <= t_s < end_s`` (closed at the start, open at the end)."""
        return self.start_s <= t_s < self.end_s


def parse_windows(text: str, name: str) -> tuple[Window, ...]:
    """Parse ``"t0-t1,t2-t3"`` (s since epoch) into windows; ``""`` gives none.

    Whitespace is ignored.  Each window needs finite ``t0 < t1``, ``t0 >= 0`` (times are
    seconds since the scenario epoch, never negative); overlapping windows are allowed.
    Raises :class:`GnssConfigError` naming the parameter ``name`` on any malformed entry.

    >>> parse_windows("100-200, 3600-3660.5", "isl_outages")
    (Window(start_s=100.0, end_s=200.0), Window(start_s=3600.0, end_s=3660.5))
    """
    if not isinstance(text, str):
        raise GnssConfigError(f"gnss: parameter {name!r} must be a string like 't0-t1,t2-t3', got {text!r}")
    windows = []
    stripped = "".join(text.split())
    if not stripped:
        return ()
    for item in stripped.split(","):
        parts = item.split("-")
        if len(parts) != 2 or not parts[0] or not parts[1]:
            raise GnssConfigError(
                f"gnss: parameter {name!r}: window {item!r} is not 't0-t1' "
                f"(seconds since epoch, non-negative, e.g. '3600-3900')")
        try:
            start_s, end_s = float(parts[0]), float(parts[1])
        except ValueError:
            raise GnssConfigError(
                f"gnss: parameter {name!r}: window {item!r} has a non-numeric bound") from None
        if not (math.isfinite(start_s) and math.isfinite(end_s)):
            raise GnssConfigError(f"gnss: parameter {name!r}: window {item!r} has a non-finite bound")
        if not start_s < end_s:
            raise GnssConfigError(f"gnss: parameter {name!r}: window {item!r} needs t0 < t1")
        windows.append(Window(start_s, end_s))
    return tuple(windows)


def windows_problem(text: str, name: str = "windows") -> str | None:
    """Why ``text`` is not a windows string (the message of :func:`parse_windows`), or None."""
    try:
        parse_windows(text, name)
    except GnssConfigError as exc:
        return str(exc)
    return None
