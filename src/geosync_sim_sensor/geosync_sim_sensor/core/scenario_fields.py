"""Scenario validation helpers shared by the scenario sections: the error and field checks.

Every section of a scenario is a frozen dataclass; :func:`fields_of` checks a YAML mapping
against one (unknown keys refused, each value of its default's type, numbers finite) and
:class:`ScenarioError` names the dotted key (``objects[3].maneuvers[0].utc``) of the first
bad entry.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields
from typing import Any

from geosync_propagator.core.timescales import Epoch

__all__ = ["ScenarioError", "fields_of", "finite_number", "parse_epoch"]


class ScenarioError(ValueError):
    """A scenario key has a bad value; ``key`` is its dotted path, ``value`` the value."""

    def __init__(self, key: str, value: object, reason: str) -> None:
        super().__init__(f"scenario {key}: {reason} (got {value!r})")
        self.key = key
        self.value = value
        self.reason = reason


def finite_number(key: str, value: Any) -> float:
    """Return ``value`` as a finite float, or raise :class:`ScenarioError` naming ``key``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(key, value, "must be a number")
    if not math.isfinite(value):
        raise ScenarioError(key, value, "must be finite")
    return float(value)


def fields_of(cls: type, data: Any, key: str) -> dict[str, Any]:
    """Check the mapping ``data`` against the dataclass ``cls``; return its checked values.

    Booleans, integers, numbers (None allowed where the default is None, but for ``start``)
    and strings are checked against the type of each field's default; other fields (lists,
    nested sections) are returned as they are, for their own validator.

    Raises
    ------
    ScenarioError
        For a non-mapping, an unknown key or a value of the wrong type.

    """
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ScenarioError(key, data, "must be a mapping")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ScenarioError(f"{key}.{unknown[0]}", data[unknown[0]],
                            f"unknown key (known: {', '.join(sorted(known))})")
    result = {}
    for f in fields(cls):
        if f.name not in data:
            continue
        value = data[f.name]
        default = f.default
        name = f"{key}.{f.name}"
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise ScenarioError(name, value, "must be true or false")
        elif isinstance(default, int) and not isinstance(default, bool):
            if isinstance(value, bool) or not isinstance(value, int):
                raise ScenarioError(name, value, "must be an integer")
        elif isinstance(default, float) or (default is None and f.name != "start"):
            value = None if value is None else finite_number(name, value)
        elif isinstance(default, str) or f.name == "start":
            if value is not None and not isinstance(value, str):
                raise ScenarioError(name, value, "must be a string")
        result[f.name] = value
    return result


def parse_epoch(key: str, text: str) -> Epoch:
    """Return the epoch of the UTC ISO 8601 ``text``, or raise naming ``key``."""
    try:
        return Epoch.from_utc_iso(text)
    except ValueError as error:
        raise ScenarioError(key, text, f"not a UTC ISO 8601 time ({error})") from None
