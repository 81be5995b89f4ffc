"""The interface every experiment kind implements (:class:`ExperimentKind`), and the helpers
its adapters share.

An experiment kind is one way of running and reading an experiment: the single-arm force-step
campaign, the two-arm one, the N-arm one, a measured recording, a sweep. Each is recognised
from a scenario document (the parsed TOML) and from a finished output directory (its
``manifest.json``); the commands (``run-campaign``, ``campaign-report``, ``check-regression``,
``render-episode``) ask the registry (:mod:`harness.kinds.registry`) which kind it is and call
that kind's methods, never a test of their own.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import pyarrow as pa

from harness.campaign import store
from harness.campaign.runner import run_campaign

if TYPE_CHECKING:
    from harness.campaign.shard import AnyTask
    from harness.render.kinds import Replayer


class ExperimentKind(Protocol):
    """One experiment kind.

    Attributes:
        name: the kind's name, as the manifest records it (``scenario.kind``, or the top-level
            ``kind`` of a recording's output); ``single_arm`` for manifests that record none.
        shard_configs_help: how the kind chooses its shard size, for ``run-campaign --help``.
        replay: how ``render-episode`` and the report's robot pictures replay an episode of
            this kind (:mod:`harness.render`), or None when it has no replay.
    """

    @property
    def name(self) -> str: ...

    @property
    def shard_configs_help(self) -> str: ...

    @property
    def replay(self) -> Replayer | None: ...

    def matches_document(self, document: dict[str, Any]) -> bool:
        """Whether a scenario's TOML document (parsed) is of this kind."""
        ...

    def matches_output(self, out_dir: Path, manifest: dict[str, Any] | None) -> bool:
        """Whether an output directory is of this kind, from its manifest (None when it has
        none or it cannot be read: the kind that reads it then says why)."""
        ...

    def owns(self, scenario: Any) -> bool:
        """Whether a loaded scenario is of this kind."""
        ...

    def load(self, path: Path, document: dict[str, Any]) -> Any:
        """Validate the document read from ``path``; the scenario.

        Raises:
            ScenarioError: a key is unknown, mistyped or out of range.
        """
        ...

    def describe(self, scenario: Any, out_dir: Path, executor: str) -> str:
        """``run-campaign``'s first line: what runs, into which directory, on which executor."""
        ...

    def default_shard_configs(self, scenario: Any, workers: int) -> int:
        """Configurations per shard of a new campaign on ``workers`` workers."""
        ...

    def plan(self, scenario: Any, shard_configs: int) -> Any:
        """What the shards and the finaliser share (the sampled configurations...)."""
        ...

    def shard_tasks(self, scenario: Any, plan: Any) -> list[AnyTask]:
        """The shards' worker tasks (picklable; run in spawned and Dask workers)."""
        ...

    def finalize(self, scenario: Any, plan: Any, out_dir: Path) -> dict[str, Any]:
        """Write the kind's datasets and ``summary.json`` from the shards; the summary."""
        ...

    def run(self, scenario: Any, out_dir: Path, **options: Any) -> Any:
        """Run the experiment into ``out_dir`` (``run-campaign``'s options); what
        :meth:`console_table` prints."""
        ...

    def console_table(self, result: Any) -> str:
        """``run-campaign``'s end-of-run table of :meth:`run`'s result."""
        ...

    def render_report(
        self, out_dir: Path, report_dir: Path, *, videos: bool = False, scenario_path: Path | None = None
    ) -> Path:
        """Write the report page into ``report_dir``; the path of its ``index.html``."""
        ...

    def dataset_schemas(self, out_dir: Path, manifest: dict[str, Any]) -> Mapping[str, pa.Schema]:
        """The declared schema (:mod:`harness.campaign.schemas`) of each dataset of a finished
        output directory (file or folder name relative to it), from its manifest; the readers
        refuse a dataset that does not match (:func:`harness.campaign.dataset_schemas.check`)."""
        ...

    def regression_figures(self, summary: dict[str, Any], path: Path) -> dict[str, float | None]:
        """The figures ``check-regression`` compares, from the summary read from ``path``.

        Raises:
            RegressionInputError: the kind has no regression figures (one line saying so), or
                the summary lacks a key they need.
        """
        ...


# The figures of a summary read from a path.
Figures = Callable[[dict[str, Any], Path], dict[str, float | None]]


class CampaignRun:
    """:meth:`ExperimentKind.run` for a kind that runs as one campaign: the runner
    (:func:`harness.campaign.runner.run_campaign`) with this kind; the result is the summary."""

    def run(self, scenario: Any, out_dir: Path, **options: Any) -> Any:
        return run_campaign(scenario, out_dir, kind=self, **options)  # type: ignore[arg-type]


def manifest_scenario_kind(manifest: dict[str, Any] | None) -> str | None:
    """The manifest's ``scenario.kind`` (a campaign's kind; absent for one arm), None when it
    records none."""
    scenario = manifest.get("scenario") if isinstance(manifest, dict) else None
    kind = scenario.get("kind") if isinstance(scenario, dict) else None
    return kind if isinstance(kind, str) else None


def read_manifest(out_dir: Path) -> dict[str, Any] | None:
    """``out_dir``'s ``manifest.json``, None when there is none or it cannot be read."""
    try:
        manifest = store.read_json(out_dir / store.MANIFEST)
    except (OSError, ValueError):
        return None
    return manifest if isinstance(manifest, dict) else None
