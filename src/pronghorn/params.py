"""Parameters addressed by dotted keys (``controller.mu``), typed by their defaults."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

__all__ = ["BadParameter", "Params"]


class BadParameter(ValueError):
    """A --set key or value that the scenario does not accept."""


class Params:
    """Nested parameters addressed by dotted keys (``circle.radius``), typed by their defaults."""

    def __init__(self, defaults: dict[str, dict[str, Any]]):
        self._d = copy.deepcopy(defaults)

    def keys(self) -> list[str]:
        """All valid dotted keys."""
        return sorted(f"{g}.{k}" for g, sub in self._d.items() for k in sub)

    def __getitem__(self, key: str) -> Any:
        group, name = key.split(".", 1)
        return self._d[group][name]

    def set(self, key: str, raw: str) -> None:
        """Set ``key`` from its string form; raises BadParameter with the valid keys on error."""
        if "." not in key or key not in self.keys():
            raise BadParameter(f"unknown parameter '{key}' (valid: {', '.join(self.keys())})")
        group, name = key.split(".", 1)
        old = self._d[group][name]
        try:
            if isinstance(old, bool):
                if raw.lower() not in ("true", "false", "1", "0"):
                    raise ValueError
                value: Any = raw.lower() in ("true", "1")
            elif isinstance(old, int):
                value = int(raw)
            elif isinstance(old, float):
                value = float(raw)
                if not np.isfinite(value):
                    raise ValueError
            else:
                value = raw
        except ValueError:
            raise BadParameter(f"bad value '{raw}' for {key} (expected {type(old).__name__})") from None
        self._d[group][name] = value

    def as_dict(self) -> dict[str, Any]:
        """Flat copy {dotted key: value}."""
        return {k: self[k] for k in self.keys()}
