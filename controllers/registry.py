"""Where controllers come from: registered names and import paths.

A scenario names a controller by a registered name (``cartesian_ct``) or by an import path
(``"package.module:Class"``). Names are registered through the entry-point group
:data:`ENTRY_POINT_GROUP` of installed distributions; this project registers its built-ins the
same way, in its ``pyproject.toml``. A controller travels to a worker (a spawned process, a
Dask worker) as its import path, which the worker imports again: a class registered at run
time from a script is not something a worker can find, an installed or importable one is.

Every problem is a :class:`~harness.errors.ControllerClassError` whose one-line message says
what was looked for and what was found (a module that does not import, a missing attribute, an
object that is not a :class:`~controllers.base.Controller` subclass, or an abstract one).
"""

from __future__ import annotations

import functools
import importlib
import inspect
from collections.abc import Iterator, Mapping
from importlib import metadata

from controllers.base import Controller
from harness.errors import ControllerClassError

ENTRY_POINT_GROUP = "force_deviation.controllers"
# This project's distribution: its entry points are the built-in controllers.
HARNESS_DISTRIBUTION = "force-deviation-harness"


@functools.cache
def _entry_points() -> dict[str, tuple[str, str]]:
    """Registered name -> (import path, distribution), from the installed entry points."""
    found: dict[str, tuple[str, str]] = {}
    clashes: dict[str, set[str]] = {}
    for point in metadata.entry_points(group=ENTRY_POINT_GROUP):
        dist = point.dist.name if point.dist is not None else "?"
        if point.name in found and found[point.name][0] != point.value:
            clashes.setdefault(point.name, {found[point.name][0]}).add(point.value)
        found.setdefault(point.name, (point.value, dist))
    for name, paths in clashes.items():  # two different classes under one name: neither wins
        found[name] = ("", f"registered twice: {', '.join(sorted(paths))}")
    return found


def registered() -> dict[str, str]:
    """Every registered controller: name -> import path ``"package.module:Class"``; the
    built-ins first, in this project's order, then the others by name."""
    entries = _entry_points()
    others = sorted(name for name in entries if name not in builtin_names())
    return {name: entries[name][0] for name in (*builtin_names(), *others)}


def builtin_names() -> tuple[str, ...]:
    """The names this project registers itself, in its ``pyproject.toml``'s order."""
    return tuple(name for name, (_, dist) in _entry_points().items() if dist == HARNESS_DISTRIBUTION)


def is_import_path(text: str) -> bool:
    """Whether ``text`` has the form ``"package.module:Class"`` (rather than a registered name)."""
    return ":" in text


def import_path(cls: type) -> str:
    """The import path ``"package.module:Class"`` of a class."""
    return f"{cls.__module__}:{cls.__qualname__}"


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def load_class(path: str) -> type[Controller]:
    """The controller class at ``path`` (``"package.module:Class"``).

    Raises:
        ControllerClassError: not of that form, a module that does not import, no such
            attribute, or not a concrete :class:`~controllers.base.Controller` subclass.
    """
    module_name, _, attribute = path.partition(":")
    if not module_name or not attribute or ":" in attribute:
        raise ControllerClassError(f"{path!r} is not an import path of the form 'package.module:Class'")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        missing = exc.name or module_name
        raise ControllerClassError(
            f"cannot import module {module_name!r} of {path!r}: no module named {missing!r} "
            "(is its package installed, or on the Python path?)"
        ) from None
    except Exception as exc:  # the module's own code failed: say how, in one line
        raise ControllerClassError(
            f"importing module {module_name!r} of {path!r} failed: {type(exc).__name__}: {_one_line(exc)}"
        ) from None
    target: object = module
    for part in attribute.split("."):
        if not hasattr(target, part):
            available = sorted(
                name
                for name, value in vars(module).items()
                if inspect.isclass(value) and issubclass(value, Controller) and value is not Controller
            )
            listed = (
                f"; its controller classes: {', '.join(available)}"
                if available
                else "; it has no controller class"
            )
            raise ControllerClassError(f"module {module_name!r} has no attribute {attribute!r}{listed}")
        target = getattr(target, part)
    if not inspect.isclass(target):
        raise ControllerClassError(
            f"{path!r} is a {type(target).__name__}, not a class: "
            "it must be a subclass of controllers.Controller"
        )
    if not issubclass(target, Controller):
        raise ControllerClassError(f"{path!r} is not a subclass of controllers.Controller")
    if inspect.isabstract(target):
        missing = ", ".join(sorted(getattr(target, "__abstractmethods__", ())))
        raise ControllerClassError(f"{path!r} is abstract: it does not define {missing}")
    return target


def resolve(name: str) -> tuple[str, type[Controller]]:
    """A controller's import path and class, from a registered name or an import path.

    Raises:
        ControllerClassError: an unknown name, or a path that does not give a controller class.
    """
    if is_import_path(name):
        return name, load_class(name)
    entries = _entry_points()
    if name not in entries:
        hint = ""
        if not builtin_names():
            hint = (
                f"; no built-in controller is registered either: reinstall the harness "
                f"(pip install -e .) so that its entry points ({ENTRY_POINT_GROUP}) exist"
            )
        raise ControllerClassError(
            f"unknown controller {name!r}; registered: {', '.join(registered()) or 'none'}{hint}, "
            "or an import path 'package.module:Class'"
        )
    path, dist = entries[name]
    if not path:
        raise ControllerClassError(f"controller {name!r} is {dist}")
    try:
        return path, load_class(path)
    except ControllerClassError as exc:
        raise ControllerClassError(f"controller {name!r} (registered by {dist}): {exc}") from None


class Registry(Mapping[str, type[Controller]]):
    """The registered controllers as a read-only mapping, name -> class; a class is imported
    when first looked up."""

    def __getitem__(self, name: str) -> type[Controller]:
        if name not in _entry_points():
            raise KeyError(name)
        return resolve(name)[1]

    def __iter__(self) -> Iterator[str]:
        return iter(registered())

    def __len__(self) -> int:
        return len(_entry_points())
