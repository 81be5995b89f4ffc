"""check-regression on a real tiny campaign: a campaign equal to its baseline passes, worse
errors fail with the figure named, kept counts may rise but not drop, bad input exits 2."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from harness.analysis import regression
from harness.campaign import statistics, store
from harness.campaign.runner import run_campaign
from harness.cli import regression as regression_cli
from harness.cli.campaign import SCENARIOS_DIR
from harness.scenario.loader import load_scenario
from tests.conftest import write_scenario


@pytest.fixture(scope="module")
def campaign(tmp_path_factory) -> Path:
    """The tiny scenario run once, on one worker."""
    root = tmp_path_factory.mktemp("regression")
    out = root / "out"
    run_campaign(load_scenario(write_scenario(root)), out, workers=1)
    return out


@pytest.fixture
def baseline(campaign: Path, tmp_path: Path) -> Path:
    """A baseline created from the tiny campaign by ``--update``."""
    path = tmp_path / "baseline" / "tiny.json"
    assert regression_cli.main([str(campaign), "--baseline", str(path), "--update"]) == 0
    return path


def _copy(campaign: Path, tmp_path: Path) -> Path:
    """The campaign's manifest and summary in a new directory, what the check reads."""
    out = tmp_path / "copy"
    out.mkdir()
    for name in (store.MANIFEST, store.SUMMARY):
        shutil.copy(campaign / name, out / name)
    return out


def _edit_json(path: Path, edit: Callable[[dict], None]) -> None:
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))


def _line(output: str, figure: str) -> str:
    return next(line for line in output.splitlines() if line.startswith(figure + " "))


def _inflated(campaign: Path, tmp_path: Path, shift_m: float) -> Path:
    """The campaign with every cartesian_ct x online error raised by ``shift_m`` [m], its
    summary recomputed from the episodes."""
    out = _copy(campaign, tmp_path)
    episodes = store.read_episodes(campaign)
    rows = (episodes["controller"] == "cartesian_ct") & (episodes["axis"] == "x")
    episodes.loc[rows, "err_online"] += shift_m
    n_configs = store.read_json(campaign / store.MANIFEST)["scenario"]["sampling"]["n_configs"]
    store.write_json(statistics.summarize(episodes, n_configs), out / store.SUMMARY)
    return out


def test_update_creates_a_baseline_the_campaign_then_passes(campaign, baseline, capsys):
    """``--update`` on an absent file creates a baseline of the campaign's scenario, with a
    figure per controller x axis x statistic and the kept counts, each with a tolerance and the
    rule written in the file; the same campaign then passes, every figure ``ok``."""
    doc = json.loads(baseline.read_text())
    manifest = store.read_json(campaign / store.MANIFEST)
    assert doc["scenario"] == "tiny" and doc["scenario_digest"] == manifest["scenario_digest"]
    assert "tolerance_rule" in doc
    # The rule the file states, written out here: an error's tolerance is the larger of 1 nm
    # and 20 % of its value, a kept count's one configuration.
    for name, figure in doc["figures"].items():
        expected_tolerance = (
            1 if name.endswith(".kept_configs") else max(1e-9, 0.2 * abs(figure["value"] or 0.0))
        )
        assert figure["tolerance"] == pytest.approx(expected_tolerance, rel=1e-15), name
    assert "max(1e-09 m, 0.2 x |baseline value|)" in doc["tolerance_rule"]
    summary = store.read_json(campaign / store.SUMMARY)
    expected = {f"{c}.kept_configs" for c in summary["controllers"]} | {
        f"{c}.{axis}.{kind}.{stat}"
        for c, entry in summary["controllers"].items()
        for axis in entry["axes"]
        for kind in ("online", "apriori", "exact")
        for stat in ("median", "iqr")
    }
    assert set(doc["figures"]) == expected
    capsys.readouterr()
    assert regression_cli.main([str(campaign), "--baseline", str(baseline)]) == 0
    out = capsys.readouterr().out
    assert all(_line(out, name).endswith(" ok") for name in expected)


def _tolerance(baseline: Path, name: str) -> float:
    return json.loads(baseline.read_text())["figures"][name]["tolerance"]


def test_errors_inflated_beyond_tolerance_fail_naming_the_figure(campaign, baseline, tmp_path, capsys):
    """Raising the cartesian_ct x online errors by 5 times their median's tolerance moves that
    median out of tolerance: exit 1, that figure REGRESSED and listed, the IQR (unmoved by a
    shift) and the other axis still ok."""
    shift = 5 * _tolerance(baseline, "cartesian_ct.x.online.median")
    tampered = _inflated(campaign, tmp_path, shift)
    assert regression_cli.main([str(tampered), "--baseline", str(baseline)]) == 1
    out = capsys.readouterr().out
    assert _line(out, "cartesian_ct.x.online.median").endswith("REGRESSED")
    assert _line(out, "cartesian_ct.x.online.iqr").endswith(" ok")
    assert _line(out, "cartesian_ct.z.online.median").endswith(" ok")
    assert "REGRESSED: 1 of" in out and out.rstrip().endswith("cartesian_ct.x.online.median")


def test_a_change_within_tolerance_passes(campaign, baseline, tmp_path):
    """A shift of the same errors by a tenth of the tolerance passes."""
    shift = 0.1 * _tolerance(baseline, "cartesian_ct.x.online.median")
    assert regression_cli.main([str(_inflated(campaign, tmp_path, shift)), "--baseline", str(baseline)]) == 0


@pytest.mark.parametrize(
    ("delta", "status", "code"), [(-2, "REGRESSED", 1), (-1, "ok", 0), (1, "changed", 0)]
)
def test_kept_counts_may_rise_but_not_drop_beyond_tolerance(
    campaign, baseline, tmp_path, capsys, delta, status, code
):
    """A kept count two below the baseline's (tolerance 1) regresses, one below holds, one
    above is reported as ``changed`` and passes."""
    out_dir = _copy(campaign, tmp_path)

    def shift(summary: dict) -> None:
        summary["controllers"]["cartesian_ct"]["kept_configs"] += delta

    _edit_json(out_dir / store.SUMMARY, shift)
    assert regression_cli.main([str(out_dir), "--baseline", str(baseline)]) == code
    assert status in _line(capsys.readouterr().out, "cartesian_ct.kept_configs")


# Each situation returns (campaign directory, baseline, the file the message names, a word of it).
Situation = tuple[Path, Path, Path, str]


def _missing_baseline(campaign: Path, tmp_path: Path, baseline: Path) -> Situation:
    return campaign, tmp_path / "absent.json", tmp_path / "absent.json", "--update"


def _unreadable_baseline(campaign: Path, tmp_path: Path, baseline: Path) -> Situation:
    baseline.write_text("{not json")
    return campaign, baseline, baseline, "JSON"


def _foreign_scenario(campaign: Path, tmp_path: Path, baseline: Path) -> Situation:
    _edit_json(baseline, lambda doc: doc.update(scenario="paper-random"))
    return campaign, baseline, baseline, "paper-random"


def _foreign_digest(campaign: Path, tmp_path: Path, baseline: Path) -> Situation:
    _edit_json(baseline, lambda doc: doc.update(scenario_digest="0" * 64))
    return campaign, baseline, baseline, "digest"


def _malformed_baseline(campaign: Path, tmp_path: Path, baseline: Path) -> Situation:
    _edit_json(baseline, lambda doc: doc["figures"]["cartesian_ct.kept_configs"].pop("tolerance"))
    return campaign, baseline, baseline, "cartesian_ct.kept_configs"


def _missing_dir(campaign: Path, tmp_path: Path, baseline: Path) -> Situation:
    return tmp_path / "nowhere", baseline, tmp_path / "nowhere", "no such campaign directory"


def _missing_summary(campaign: Path, tmp_path: Path, baseline: Path) -> Situation:
    out = _copy(campaign, tmp_path)
    (out / store.SUMMARY).unlink()
    return out, baseline, out / store.SUMMARY, "no such file"


def _incomplete_campaign(campaign: Path, tmp_path: Path, baseline: Path) -> Situation:
    out = _copy(campaign, tmp_path)
    _edit_json(out / store.MANIFEST, lambda doc: doc.update(complete=False))
    return out, baseline, out / store.MANIFEST, "not complete"


@pytest.mark.parametrize(
    "situation",
    [
        _missing_baseline,
        _unreadable_baseline,
        _foreign_scenario,
        _foreign_digest,
        _malformed_baseline,
        _missing_dir,
        _missing_summary,
        _incomplete_campaign,
    ],
)
def test_unusable_input_exits_2_with_one_line_naming_the_file(
    campaign, baseline, tmp_path, capsys, situation
):
    """A missing, unreadable, malformed or foreign baseline, and a missing, incomplete or
    summary-less campaign, each exit 2 with one line on stderr naming the file and the
    problem, no traceback."""
    out_dir, path, named, problem = situation(campaign, tmp_path, baseline)
    capsys.readouterr()
    assert regression_cli.main([str(out_dir), "--baseline", str(path)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert err.startswith("check-regression: error: ")
    assert str(named) in err and problem in err


def test_update_keeps_tolerances_and_refreshes_values(campaign, baseline):
    """``--update`` over an existing baseline writes the campaign's values and keeps each
    figure's tolerance, even one set by hand."""

    def edit(doc: dict) -> None:
        doc["figures"]["cartesian_ct.x.apriori.iqr"] = {"value": 1.0, "tolerance": 0.123}

    _edit_json(baseline, edit)
    assert regression_cli.main([str(campaign), "--baseline", str(baseline), "--update"]) == 0
    figure = json.loads(baseline.read_text())["figures"]["cartesian_ct.x.apriori.iqr"]
    summary = store.read_json(campaign / store.SUMMARY)
    assert figure["tolerance"] == 0.123
    assert figure["value"] == summary["controllers"]["cartesian_ct"]["axes"]["x"]["apriori"]["iqr"]


def test_update_refuses_to_overwrite_another_scenarios_baseline(campaign, baseline, capsys):
    """``--update`` with a baseline of another scenario exits 2 and leaves the file as it was."""
    _edit_json(baseline, lambda doc: doc.update(scenario="smoke"))
    before = baseline.read_text()
    assert regression_cli.main([str(campaign), "--baseline", str(baseline), "--update"]) == 2
    assert "smoke" in capsys.readouterr().err and baseline.read_text() == before


def test_committed_smoke_baseline_describes_the_smoke_scenario():
    """The committed baseline is a valid baseline of ``scenarios/smoke.toml`` as it resolves
    now (same digest), with the tolerance rule and a positive tolerance on every figure."""
    path = regression.BASELINE_DIR / "smoke.json"
    baseline = regression.read_baseline(path)
    scenario = load_scenario(SCENARIOS_DIR / "smoke.toml")
    assert baseline["scenario"] == scenario.name and baseline["scenario_digest"] == scenario.digest()
    assert baseline["tolerance_rule"]
    assert {f"{c.name}.kept_configs" for c in scenario.controllers} <= set(baseline["figures"])
    assert all(figure["tolerance"] > 0 for figure in baseline["figures"].values())
