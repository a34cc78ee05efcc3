"""A sweep's grid keys: one config field ("section.field"), or several joined by '+' whose values vary together."""

from __future__ import annotations

from typing import Any


def grid_fields(key: str) -> list[str]:
    """The config fields a grid key names: one "section.field", or several joined by '+' (zipped values)."""
    return [part.strip() for part in key.split("+")]


def axis_overrides(key: str, value: Any) -> dict[str, Any]:
    """The overrides of one grid axis's value: {field: value}, or a zipped key's fields with their values."""
    fields = grid_fields(key)
    return {fields[0]: value} if len(fields) == 1 else dict(zip(fields, value, strict=True))


def varying_fields(grid: dict[str, list]) -> set[str]:
    """The config fields whose value varies across the grid (a zipped key's fields with its axis)."""
    return {f for key, values in grid.items() if len(values) > 1 for f in grid_fields(key)}
