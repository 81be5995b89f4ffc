"""``check-regression DIR [--baseline FILE] [--update]``: a CI gate on the static errors.

A baseline (``results/baseline/<scenario name>.json``, committed) records, for one scenario
(its name and ``scenario_digest``), a set of *figures*, each a value with its tolerance:

- ``<controller>.kept_configs``: configurations kept [configurations];
- ``<controller>.<axis>.<online|apriori|exact>.<median|iqr>``: static error statistics [m]
  (``exact`` only for campaigns that have the exact prediction).

The campaign in DIR passes when every figure holds:

- an error figure holds when |current - baseline| <= tolerance, either way: an error that
  moves by more than its tolerance means the simulation or the predictions changed;
- a kept count holds unless it dropped by more than its tolerance; a count that rose is
  reported as ``changed`` and does not fail the check.

Tolerances are absolute numbers, so that a reviewer reads them as they are. ``--update``
creates the baseline from DIR when it is absent (tolerances from :func:`default_tolerance`),
or rewrites its values from DIR keeping the tolerance of every figure it already had.

Exit status: 0 every figure holds, 1 some regressed (listed), 2 unusable input.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa

from harness.campaign import dataset_schemas, store
from harness.errors import RegressionInputError

BASELINE_DIR = Path(__file__).resolve().parents[2] / "results" / "baseline"
BASELINE_FORMAT = 1

KEPT_TOLERANCE = 1  # [configurations]
ERROR_FLOOR_M = 1e-9  # [m]
ERROR_FRACTION = 0.2  # of the baseline value
TOLERANCE_RULE = (
    "Absolute tolerances, set when a figure first enters the baseline and kept by --update. "
    f"Errors (median and IQR of ||eps_hat|| - ||eps_s||, in m): max({ERROR_FLOOR_M:g} m, "
    f"{ERROR_FRACTION:g} x |baseline value|). The 1 nm floor covers the figures at round-off and "
    "settling level (cartesian_ct and jacobian_transpose online, every exact figure, ~1e-15 to "
    "1e-8 m), well above "
    "round-off yet a thousand times below the paper's micrometre figures; the 20 % covers the "
    "millimetre-level figures (joint_ct, a-priori errors), where round-off changes nothing "
    "visible and a real worsening moves the value by much more. A figure fails when "
    "|current - baseline| > tolerance. Kept configurations: "
    f"{KEPT_TOLERANCE} configuration; a drop by more fails, a rise is reported as 'changed' "
    "and passes."
)
_KEPT = "kept_configs"
_ERROR_STATS = ("median", "iqr")
_ERROR_KINDS = ("online", "apriori")
_OPTIONAL_ERROR_KINDS = ("exact",)  # absent from campaigns run before the exact prediction


@dataclass(frozen=True)
class Check:
    """One figure compared with its baseline.

    Attributes:
        name: the figure, e.g. ``cartesian_ct.x.online.median``.
        baseline: its baseline value [m or configurations], None where it has none.
        tolerance: its tolerance [same unit], None where it has none.
        current: its value in the campaign, None where the campaign lacks it.
        status: ``ok``, ``changed`` (a kept count rose, or a figure new to the baseline) or
            ``REGRESSED``.
    """

    name: str
    baseline: float | None
    tolerance: float | None
    current: float | None
    status: str

    @property
    def regressed(self) -> bool:
        """Whether this figure fails the check."""
        return self.status == "REGRESSED"


def is_count(name: str) -> bool:
    """Whether a figure is a count of configurations (else an error [m])."""
    return name.endswith(f".{_KEPT}")


def default_tolerance(name: str, value: float | None) -> float:
    """The tolerance of a figure new to the baseline (see :data:`TOLERANCE_RULE`).

    Returns:
        [configurations] for a kept count, [m] for an error.
    """
    if is_count(name):
        return KEPT_TOLERANCE
    magnitude = abs(value) if value is not None and math.isfinite(value) else 0.0
    return max(ERROR_FLOOR_M, ERROR_FRACTION * magnitude)


def _finite(value: Any) -> float | None:
    return float(value) if isinstance(value, int | float) and math.isfinite(value) else None


def _read_json(path: Path, what: str, hint: str = "") -> dict[str, Any]:
    return store.read_json_object(path, RegressionInputError, what, hint)


@dataclass(frozen=True)
class Campaign:
    """What the check reads from a campaign directory.

    Attributes:
        out_dir: the directory.
        manifest: ``manifest.json``.
        figures: the figures of ``summary.json`` [m or configurations], None where NaN.
    """

    out_dir: Path
    manifest: dict[str, Any]
    figures: dict[str, float | None]

    @property
    def scenario(self) -> str:
        """The scenario's name."""
        return self.manifest["scenario"]["name"]

    @property
    def digest(self) -> str:
        """The resolved scenario's SHA-256 digest."""
        return self.manifest["scenario_digest"]


# The figures of a summary read from a path: :func:`summary_figures`, or a kind's own.
Figures = Callable[[dict[str, Any], Path], dict[str, float | None]]
# The declared schemas of a campaign's datasets, from its directory and manifest.
Datasets = Callable[[Path, dict[str, Any]], Mapping[str, pa.Schema]]


def read_campaign(
    out_dir: Path, figures: Figures | None = None, datasets: Datasets | None = None
) -> Campaign:
    """The manifest and the figures of a finished campaign, once its datasets match their
    declared schemas (footers only).

    Args:
        out_dir: the campaign's output directory.
        figures: the figures of the output's experiment kind (its
            :meth:`~harness.kinds.base.ExperimentKind.regression_figures`, which may refuse the
            kind in one line); a single-arm campaign's (:func:`summary_figures`) by default.
        datasets: the kind's declared schemas
            (:meth:`~harness.kinds.base.ExperimentKind.dataset_schemas`); a single-arm
            campaign's by default.

    Raises:
        RegressionInputError: DIR, its manifest or its summary is missing, unreadable,
            incomplete or malformed.
        DatasetSchemaError: a dataset lacks a declared column or holds it with another type.
    """
    if not out_dir.is_dir():
        raise RegressionInputError(f"{out_dir}: no such campaign directory")
    manifest_path, summary_path = out_dir / store.MANIFEST, out_dir / store.SUMMARY
    manifest = _read_json(manifest_path, "the campaign's manifest")
    scenario = manifest.get("scenario")
    if not isinstance(scenario, dict) or "name" not in scenario or "scenario_digest" not in manifest:
        raise RegressionInputError(f"{manifest_path}: lacks 'scenario.name' or 'scenario_digest'")
    if manifest.get("complete") is not True:
        raise RegressionInputError(f"{manifest_path}: the campaign is not complete; rerun it to the end")
    summary = _read_json(summary_path, "the campaign's summary")
    dataset_schemas.check(out_dir, (datasets or dataset_schemas.single_arm)(out_dir, manifest))
    return Campaign(out_dir, manifest, (figures or summary_figures)(summary, summary_path))


def summary_figures(summary: dict[str, Any], path: Path) -> dict[str, float | None]:
    """The figures of a campaign's ``summary.json`` [m or configurations], None where NaN.

    Raises:
        RegressionInputError: the summary lacks a key the figures need.
    """
    figures: dict[str, float | None] = {}
    try:
        for controller, entry in summary["controllers"].items():
            figures[f"{controller}.{_KEPT}"] = _finite(entry[_KEPT])
            for axis, stats in entry["axes"].items():
                kinds = _ERROR_KINDS + tuple(k for k in _OPTIONAL_ERROR_KINDS if k in stats)
                for kind in kinds:
                    for stat in _ERROR_STATS:
                        figures[f"{controller}.{axis}.{kind}.{stat}"] = _finite(stats[kind][stat])
    except (KeyError, TypeError, AttributeError) as exc:
        raise RegressionInputError(f"{path}: not a campaign summary (missing {exc})") from None
    return figures


def read_baseline(path: Path) -> dict[str, Any]:
    """A baseline file, checked for the keys the comparison needs.

    Raises:
        RegressionInputError: it is missing, unreadable or malformed.
    """
    baseline = _read_json(path, "the regression baseline", "; create it with --update")
    figures = baseline.get("figures")
    if not isinstance(baseline.get("scenario"), str) or not isinstance(baseline.get("scenario_digest"), str):
        raise RegressionInputError(f"{path}: not a baseline: lacks 'scenario' or 'scenario_digest'")
    if not isinstance(figures, dict) or not figures:
        raise RegressionInputError(f"{path}: not a baseline: lacks 'figures'")
    for name, figure in figures.items():
        tolerance = _finite(figure.get("tolerance")) if isinstance(figure, dict) else None
        if not isinstance(figure, dict) or "value" not in figure or tolerance is None or tolerance < 0:
            raise RegressionInputError(
                f"{path}: figure '{name}' needs a 'value' and a finite 'tolerance' >= 0, got {figure!r}"
            )
    return baseline


def check_same_scenario(baseline: dict[str, Any], path: Path, campaign: Campaign) -> None:
    """Refuse a baseline of another scenario than the campaign's.

    Raises:
        RegressionInputError: the scenario names or digests differ.
    """
    if baseline["scenario"] != campaign.scenario:
        raise RegressionInputError(
            f"{path}: baseline of scenario '{baseline['scenario']}', but {campaign.out_dir} ran "
            f"'{campaign.scenario}'; pass --baseline results/baseline/{campaign.scenario}.json"
        )
    if baseline["scenario_digest"] != campaign.digest:
        raise RegressionInputError(
            f"{path}: baseline of scenario digest {baseline['scenario_digest'][:12]}…, but "
            f"{campaign.out_dir / store.MANIFEST} has {campaign.digest[:12]}…: the scenario's resolved "
            "settings (gains, timings, criteria) differ; rerun the baseline's scenario, or accept the new "
            "one with --update"
        )


def compare(baseline_figures: dict[str, Any], current: dict[str, float | None]) -> list[Check]:
    """Every figure of the baseline checked against the campaign's, then those new to it."""
    checks = []
    for name, figure in baseline_figures.items():
        base, tol, value = _finite(figure["value"]), float(figure["tolerance"]), current.get(name)
        if base is None and value is None:
            status = "ok"
        elif base is None or value is None:
            status = "REGRESSED"
        elif is_count(name):
            status = "REGRESSED" if value < base - tol else "changed" if value > base else "ok"
        else:
            status = "REGRESSED" if abs(value - base) > tol else "ok"
        checks.append(Check(name, base, tol, value, status))
    for name in current.keys() - baseline_figures.keys():
        checks.append(Check(name, None, None, current[name], "changed"))
    return checks


def _number(name: str, value: float | None) -> str:
    if value is None:
        return "—"
    return f"{value:.0f}" if is_count(name) else f"{value:.3e}"


def format_table(checks: list[Check]) -> str:
    """The comparison, a line per figure: baseline, tolerance, current, difference, status."""
    width = max(len(c.name) for c in checks) + 2
    header = f"{'figure':<{width}}{'baseline':>12}{'tolerance':>12}{'current':>12}{'difference':>12}  status"
    lines = ["errors in m (‖ε̂‖ − ‖ε_s‖ at the end of the force phase), kept counts in configurations"]
    lines += [header, "-" * len(header)]
    for c in checks:
        diff = c.current - c.baseline if c.current is not None and c.baseline is not None else None
        diff_text = "—" if diff is None else f"{diff:+.0f}" if is_count(c.name) else f"{diff:+.2e}"
        note = ""
        if c.status == "changed":
            note = " (not in the baseline)" if c.baseline is None else " (more kept: not a regression)"
        elif c.regressed and c.current is None:
            note = " (missing from the campaign)"
        lines.append(
            f"{c.name:<{width}}{_number(c.name, c.baseline):>12}{_number(c.name, c.tolerance):>12}"
            f"{_number(c.name, c.current):>12}{diff_text:>12}  {c.status}{note}"
        )
    return "\n".join(lines)


def updated_baseline(old: dict[str, Any] | None, campaign: Campaign) -> dict[str, Any]:
    """The baseline of ``campaign``: its figures, with the tolerances ``old`` had for them.

    Figures new to the baseline take :func:`default_tolerance`; figures the campaign lacks are
    dropped.
    """
    old_figures = old["figures"] if old is not None else {}
    figures = {}
    for name, value in campaign.figures.items():
        kept = old_figures.get(name)
        tolerance = kept["tolerance"] if kept is not None else default_tolerance(name, value)
        written = int(value) if is_count(name) and value is not None else value
        figures[name] = {"value": written, "tolerance": tolerance}
    m = campaign.manifest
    return {
        "format": BASELINE_FORMAT,
        "description": "Regression baseline of check-regression: static error statistics and kept "
        "configurations of one scenario's campaign, each with its absolute tolerance.",
        "scenario": campaign.scenario,
        "scenario_digest": campaign.digest,
        "source": {
            "git_commit": m.get("git_commit"),
            "versions": m.get("versions"),
            "campaign_started": m.get("started"),
            "updated": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        },
        "units": {"errors": "m", _KEPT: "configurations"},
        "tolerance_rule": TOLERANCE_RULE,
        "figures": figures,
    }


def update_baseline(campaign: Campaign, path: Path) -> int:
    """Write the baseline at ``path`` from ``campaign`` (created, or updated keeping its
    tolerances) and print what changed; returns 0.

    Raises:
        RegressionInputError: the baseline at ``path`` belongs to another scenario, or cannot
            be written.
    """
    old = None
    if path.exists():
        old = read_baseline(path)
        if old["scenario"] != campaign.scenario:
            raise RegressionInputError(
                f"{path}: baseline of scenario '{old['scenario']}', not '{campaign.scenario}'; refusing to "
                "overwrite it: pass --baseline with another file"
            )
        print(format_table(compare(old["figures"], campaign.figures)))
        if old["scenario_digest"] != campaign.digest:
            print(f"scenario digest changed: {old['scenario_digest'][:12]}… -> {campaign.digest[:12]}…")
    baseline = updated_baseline(old, campaign)
    try:
        store.write_json(baseline, path)
    except OSError as exc:
        raise RegressionInputError(f"{path}: cannot be written ({exc.strerror or exc})") from None
    kept = sum(name in (old["figures"] if old else {}) for name in baseline["figures"])
    verb = "updated" if old is not None else "created"
    print(
        f"baseline {path} {verb} from {campaign.out_dir}: {len(baseline['figures'])} figures, "
        f"{kept} tolerances kept, {len(baseline['figures']) - kept} from the rule"
    )
    return 0


def check_baseline(campaign: Campaign, path: Path) -> int:
    """Compare ``campaign`` with the baseline at ``path`` and print the table; 0 when every
    figure holds, 1 when some regressed.

    Raises:
        RegressionInputError: the baseline is unusable or of another scenario.
    """
    baseline = read_baseline(path)
    check_same_scenario(baseline, path, campaign)
    checks = compare(baseline["figures"], campaign.figures)
    print(format_table(checks))
    regressed = [c.name for c in checks if c.regressed]
    changed = [c.name for c in checks if c.status == "changed"]
    if regressed:
        print(
            f"REGRESSED: {len(regressed)} of {len(checks)} figures beyond tolerance: {', '.join(regressed)}"
        )
        return 1
    tail = f"; changed, not regressions: {', '.join(changed)}" if changed else ""
    print(f"ok: {len(checks)} figures within tolerance of {path}{tail}")
    return 0
