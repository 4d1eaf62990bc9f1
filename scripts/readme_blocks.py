"""What the results scripts share: a figure's range over runs, and a generated block of the README.

A generated block sits between a script's pair of HTML-comment markers; the scripts
(``robots.py``, ``course_mc.py``, ``estop_table.py``) replace what is between them and nothing else.
"""

from __future__ import annotations

__all__ = ["between_markers", "span"]


def span(values, scale: float = 1.0, fmt: str = ".3g") -> str:
    """``lo–hi`` of the values (None left out) times ``scale``; one figure if both print alike; "—": none."""
    v = [x * scale for x in values if x is not None]
    if not v:
        return "—"
    lo, hi = f"{min(v):{fmt}}", f"{max(v):{fmt}}"
    return lo if lo == hi else f"{lo}–{hi}"


def between_markers(body: str, markers: tuple[str, str], text: str) -> str | None:
    """``body`` with ``text`` between its ``markers`` (start, end), or None if it lacks either."""
    start, end = markers
    if start not in body or end not in body:
        return None
    head, rest = body.split(start, 1)
    _, tail = rest.split(end, 1)
    return f"{head}{start}\n{text}\n{end}{tail}"
