"""The experiment kinds, one line each, and the lookups every command dispatches through.

A kind is found from a scenario document (:func:`kind_of_document`), a loaded scenario
(:func:`kind_of`) or an output directory (:func:`kind_of_output`): the first kind of
:data:`KINDS` that claims it. The single-arm campaign comes last and claims what no other
kind does: a document with no kind's table, a manifest without a ``kind`` (every single-arm
campaign's, old ones and the committed baselines' included). A new kind is its own module and
one line here (or one :func:`register` call, as a test's or a plugin's kind).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from harness.errors import HarnessError
from harness.kinds import arms, recording, single_arm, sweep, two_arms
from harness.kinds.base import ExperimentKind, read_manifest
from harness.scenario.loader import read_toml

KINDS: list[ExperimentKind] = [
    two_arms.KIND,
    arms.KIND,
    sweep.KIND,
    recording.KIND,
    single_arm.KIND,  # last: claims what no kind above does
]


def register(kind: ExperimentKind) -> None:
    """Add a kind, asked before the built-in ones (so that it may claim what they would)."""
    KINDS.insert(0, kind)


def kind_named(name: str) -> ExperimentKind:
    """The kind of this name.

    Raises:
        HarnessError: no kind has it.
    """
    for kind in KINDS:
        if kind.name == name:
            return kind
    raise HarnessError(f"no experiment kind {name!r}; known: {', '.join(k.name for k in KINDS)}")


def kind_of_document(document: dict[str, Any]) -> ExperimentKind:
    """The kind of a scenario's TOML document (parsed)."""
    return next(kind for kind in KINDS if kind.matches_document(document))


def kind_of(scenario: Any) -> ExperimentKind:
    """The kind of a loaded scenario.

    Raises:
        HarnessError: no kind owns it.
    """
    for kind in KINDS:
        if kind.owns(scenario):
            return kind
    raise HarnessError(f"no experiment kind for a {type(scenario).__name__}")


def kind_of_output(out_dir: Path) -> ExperimentKind:
    """The kind of an output directory, from its ``manifest.json`` (the single-arm kind's
    reader names the file when there is none or it is unreadable)."""
    manifest = read_manifest(out_dir)
    return next(kind for kind in KINDS if kind.matches_output(out_dir, manifest))


def load_scenario(path: str | Path) -> tuple[ExperimentKind, Any]:
    """Read a scenario file of any kind; its kind and the validated scenario.

    Raises:
        ScenarioError: the file is unreadable, or a key is unknown, mistyped or out of range.
    """
    path = Path(path)
    document = read_toml(path)
    kind = kind_of_document(document)
    return kind, kind.load(path, document)


def load_campaign_scenario(path: str | Path) -> Any:
    """The validated scenario of a file of any kind (:func:`load_scenario` without the kind)."""
    return load_scenario(path)[1]


def run_campaign(scenario: Any, out_dir: Path, **options: Any) -> Any:
    """Run a loaded scenario of any kind (:meth:`ExperimentKind.run`, the options of
    :func:`harness.campaign.runner.run_campaign`)."""
    return kind_of(scenario).run(scenario, out_dir, **options)
