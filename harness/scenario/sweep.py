"""A scenario's ``[sweep]``: the points it declares, each the scenario's own ``[plant]`` with one
key (or a few keys together) changed, checked when the scenario is read
(:func:`parse_sweep`); :mod:`harness.campaign.sweep` runs them."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from harness.scenario.plant import PLANT_KEYS, Plant, parse_plant

_PREFIX = "plant."
_UNSAFE = re.compile(r"[^A-Za-z0-9_.+-]")


@dataclass(frozen=True)
class SweepPoint:
    """One point of a sweep.

    Attributes:
        name: its folder's name, ``<key>-<value>`` (keys joined by ``+``).
        entry: the sweep key it belongs to (as written, e.g. ``plant.friction_scale``).
        keys: the plant keys it sets.
        values: their values (as in the TOML).
        plant: the point's plant.
    """

    name: str
    entry: str
    keys: tuple[str, ...]
    values: tuple[Any, ...]
    plant: Plant

    @property
    def label(self) -> str:
        """The values, for a figure's axis."""
        return ", ".join(_label(v) for v in self.values)


@dataclass(frozen=True)
class Sweep:
    """The points of a scenario's ``[sweep]``, in the file's order."""

    points: tuple[SweepPoint, ...]

    def resolved(self) -> dict[str, Any]:
        """JSON-ready: each sweep key with its values."""
        out: dict[str, list[Any]] = {}
        for point in self.points:
            value = point.values[0] if len(point.values) == 1 else list(point.values)
            out.setdefault(point.entry, []).append(value)
        return out

    @property
    def entries(self) -> list[str]:
        """The sweep keys, in order."""
        return list(dict.fromkeys(p.entry for p in self.points))


def _label(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float | int):
        return f"{value:g}"
    if isinstance(value, list):
        return "[" + ", ".join(_label(v) for v in value) + "]"
    return str(value)


def parse_sweep(
    data: Any, plant_table: dict[str, Any], nv: int, robot: str, error: Callable[[str, str], Exception]
) -> Sweep:
    """The :class:`Sweep` of a scenario's ``[sweep]`` table.

    Args:
        data: the table.
        plant_table: the scenario's own ``[plant]`` table, the base of every point.
        nv: the robot's joints.
        robot: its name.
        error: makes the exception for a key and a problem.

    Raises:
        Whatever ``error`` makes: not a table, an empty table or list, a key that is not a
            plant key, a value the plant refuses (named ``sweep."<key>"[i]``), two points alike.
    """
    if not isinstance(data, dict) or not data:
        raise error(
            "sweep",
            'must be a table of dotted plant keys and value lists, e.g. "plant.friction_scale" = [0, 1]',
        )
    points: list[SweepPoint] = []
    items: list[str] = []  # each point's key, sweep."<entry>"[i]
    for entry, values in data.items():
        full = f'sweep."{entry}"'
        keys = tuple(k.strip() for k in entry.split(","))
        for key in keys:
            if not key.startswith(_PREFIX) or key[len(_PREFIX) :] not in PLANT_KEYS:
                raise error(
                    full,
                    f"unknown sweep key {key!r}; sweepable: " + ", ".join(_PREFIX + k for k in PLANT_KEYS),
                )
        if len(set(keys)) != len(keys):
            raise error(full, "names a key twice")
        if not isinstance(values, list) or not values:
            raise error(full, "must be a non-empty list of values")
        for i, value in enumerate(values):
            item = f"{full}[{i}]"
            if len(keys) > 1 and (not isinstance(value, list) or len(value) != len(keys)):
                raise error(item, f"must be a list of {len(keys)} values, one per key")
            point_values = tuple(value) if len(keys) > 1 else (value,)
            table = dict(plant_table)
            for key, v in zip(keys, point_values, strict=True):
                table[key[len(_PREFIX) :]] = v

            def named(key: str, problem: str, item: str = item) -> Exception:
                return error(item, f"{key}: {problem}")

            plant = parse_plant(table, nv, robot, named)
            name = "+".join(
                f"{key[len(_PREFIX) :]}-{_point_value(v, i)}"
                for key, v in zip(keys, point_values, strict=True)
            )
            points.append(SweepPoint(name=name, entry=entry, keys=keys, values=point_values, plant=plant))
            items.append(item)
    # Two points whose plants resolve alike are one campaign twice (0 delay and 0 bias are both
    # the ideal plant); two whose folders would be one overwrite each other.
    seen: dict[str, int] = {}
    folders: dict[str, int] = {}
    for i, point in enumerate(points):
        resolved = json.dumps(point.plant.resolved(), sort_keys=True)
        if resolved in seen:
            raise error(
                items[i],
                f"resolves to the same plant as {items[seen[resolved]]} "
                f"({point.plant.resolved() or 'the ideal plant'}): the two points are one campaign",
            )
        if point.name in folders:
            raise error(items[i], f"would share the folder {point.name!r} with {items[folders[point.name]]}")
        seen[resolved], folders[point.name] = i, i
    return Sweep(points=tuple(points))


def _point_value(value: Any, index: int) -> str:
    """A value in a folder name: a scalar as written, a list by its index in the sweep."""
    if isinstance(value, list):
        return f"{index}"
    return _UNSAFE.sub("_", _label(value))
