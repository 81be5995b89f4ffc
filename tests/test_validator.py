"""The declarative validator of the scenario tables (harness.scenario.validator): each kind of
key accepts what it declares and refuses the rest in one message naming the key."""

from __future__ import annotations

import math
from typing import Any

import pytest

from harness.errors import ScenarioError
from harness.scenario import validator
from harness.scenario.plant import PLANT_KEYS
from harness.scenario.validator import Key


def error(key: str, problem: str) -> ScenarioError:
    return ScenarioError("s.toml", key, problem)


SPEC = {
    "dt": Key("number", 0.001, minimum=0.0, strict=True, unit="s"),
    "n": Key("integer", minimum=1, maximum=10, why_maximum="ten at most", required=True),
    "flag": Key("bool", False),
    "label": Key("string", ""),
    "mode": Key("choice", "a", choices=("a", "b")),
    "modes": Key("subset", ("a",), choices=("a", "b")),
    "bias": Key("joint", 0.0, minimum=0.0, unit="N·m"),
    "size": Key("vector", (1.0, 1.0), length=2, minimum=0.0, strict=True, wrong="must be 2 sizes > 0"),
    "hook": Key("vector", (0.0, 0.0, 0.0), length=3, unit="m"),
}


def test_a_table_is_read_as_declared_and_absent_keys_are_left_to_the_defaults() -> None:
    """Given keys come back checked and typed (numbers as float, lists as tuples); absent ones
    are left out, so that the dataclass's defaults apply."""
    got = validator.read(
        {"dt": 1, "n": 3, "bias": [0, 1, 2], "size": [1, 2], "hook": [0, 0, -1], "modes": ["b", "a"]},
        "t",
        SPEC,
        error,
        nv=3,
    )
    assert got == {
        "dt": 1.0,
        "n": 3,
        "bias": (0.0, 1.0, 2.0),
        "size": (1.0, 2.0),
        "hook": (0.0, 0.0, -1.0),
        "modes": ("b", "a"),
    }
    assert all(isinstance(v, float) for v in (got["dt"], *got["bias"], *got["size"]))
    assert validator.read({"n": 1, "bias": 2}, "t", SPEC, error, nv=3) == {"n": 1, "bias": 2.0}


@pytest.mark.parametrize(
    ("data", "key", "problem"),
    [
        (
            {"n": 1, "colour": 1},
            "t.colour",
            "unknown key; allowed here: dt, n, flag, label, mode, modes, bias, size, hook",
        ),
        ({}, "t.n", "is required"),
        ({"n": 1, "dt": "fast"}, "t.dt", "must be a number [s], got 'fast'"),
        ({"n": 1, "dt": True}, "t.dt", "must be a number [s], got True"),
        ({"n": 1, "dt": math.inf}, "t.dt", "must be a number [s], got inf"),
        ({"n": 1, "dt": 0.0}, "t.dt", "must be > 0 [s], got 0.0"),
        ({"n": 0}, "t.n", "must be >= 1, got 0"),
        ({"n": 11}, "t.n", "must be <= 10 (ten at most), got 11"),
        ({"n": 1.0}, "t.n", "must be an integer, got 1.0"),
        ({"n": 1, "flag": 1}, "t.flag", "must be true or false, got 1"),
        ({"n": 1, "label": 3}, "t.label", "must be a string, got 3"),
        ({"n": 1, "mode": "c"}, "t.mode", "unknown value 'c'; allowed: a, b"),
        (
            {"n": 1, "modes": []},
            "t.modes",
            "must be a non-empty list among ['a', 'b'] without repeats, got []",
        ),
        ({"n": 1, "modes": ["a", "a"]}, "t.modes", "without repeats, got ['a', 'a']"),
        ({"n": 1, "modes": ["c"]}, "t.modes", "among ['a', 'b']"),
        ({"n": 1, "modes": [["a"]]}, "t.modes", "among ['a', 'b']"),
        (
            {"n": 1, "bias": [1, 2]},
            "t.bias",
            "must be a number or a list of 3 numbers (one per joint: toy has 3)",
        ),
        ({"n": 1, "bias": [1, -2, 3]}, "t.bias", "must be >= 0 [N·m], got -2"),
        ({"n": 1, "size": [1]}, "t.size", "must be 2 sizes > 0"),
        ({"n": 1, "size": [1, 0]}, "t.size", "must be 2 sizes > 0"),
        ({"n": 1, "hook": [0, 0]}, "t.hook", "must be a list of 3 numbers, got [0, 0]"),
        ({"n": 1, "hook": [0, "up", 0]}, "t.hook", "must be a list of 3 numbers, got [0, 'up', 0]"),
    ],
)
def test_every_bad_value_is_one_message_naming_its_key(data: dict[str, Any], key: str, problem: str) -> None:
    """Unknown and missing keys, wrong types (a bool is no number, inf is not finite), values
    out of range and lists of the wrong length are each refused in one line naming the key."""
    with pytest.raises(ScenarioError) as info:
        validator.read(data, "t", SPEC, error, nv=3, robot="toy")
    message = str(info.value)
    assert f"'{key}'" in message and problem in message and "\n" not in message, message


def test_a_table_that_is_not_one_is_refused() -> None:
    """``[t]`` given as a value, not a table, names the table."""
    with pytest.raises(ScenarioError, match=r"'t'.*must be a table, got int"):
        validator.section({"t": 3}, "t", SPEC, error)


def test_an_unknown_kind_cannot_be_declared() -> None:
    """A spec with a kind the validator does not walk fails when it is written, not when a
    user's file is read."""
    with pytest.raises(ValueError, match="unknown kind 'colour'"):
        Key("colour")


def test_the_plant_keys_are_declared_with_their_defaults_in_range() -> None:
    """Every [plant] key's default is a value its own Key accepts: the ideal plant is valid."""
    for name, key in PLANT_KEYS.items():
        if key.default is not None:
            raw = list(key.default) if isinstance(key.default, tuple) else key.default
            got = validator.value(raw, f"plant.{name}", key, error, nv=7)
            assert got == key.default, name
