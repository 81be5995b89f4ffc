"""campaign-report on a real tiny campaign: the page, its figures, its numbers, and bad input."""

from __future__ import annotations

import contextlib
import io
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import pandas as pd
import pytest
from PIL import Image

from harness.analysis import report
from harness.analysis.figures import si_length
from harness.campaign import store
from harness.campaign.runner import run_campaign
from harness.cli import report as report_cli
from harness.paper import PAPER_STATIC
from harness.scenario.loader import load_scenario
from tests.conftest import write_scenario

SECTIONS = (
    "scenario",
    "configurations",
    "exclusions",
    "robots",
    "profile",
    "static",
    "distribution",
    "deviation",
    "exact",
    "linearity",
)


class _Page(HTMLParser):
    """The section ids and image sources of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.sections: list[str] = []
        self.images: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        attributes = dict(attrs)
        if tag == "section" and attributes.get("id"):
            self.sections.append(str(attributes["id"]))
        if tag == "img" and attributes.get("src"):
            self.images.append(str(attributes["src"]))


@pytest.fixture(scope="module")
def campaign(tmp_path_factory) -> Path:
    """The tiny scenario run once, on one worker."""
    root = tmp_path_factory.mktemp("report")
    out = root / "out"
    run_campaign(load_scenario(write_scenario(root)), out, workers=1)
    return out


@pytest.fixture(scope="module")
def page(campaign: Path) -> tuple[Path, str, str]:
    """The report of the tiny campaign, rendered once by ``main``: the page's path, its text,
    and what ``main`` printed."""
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert report_cli.main([str(campaign)]) == 0
    index = campaign / report.REPORT_DIR / report.INDEX
    return index, index.read_text(encoding="utf-8"), printed.getvalue()


def test_page_has_every_section_and_every_figure_is_a_readable_image(page):
    """The page holds each section the issue lists, and every image it references exists next
    to it and decodes as a PNG of a legible size."""
    index, text, _ = page
    parsed = _Page()
    parsed.feed(text)
    assert parsed.sections == list(SECTIONS)
    assert len(parsed.images) >= 3
    for src in parsed.images:
        assert "/" not in src and not src.startswith(("http:", "https:"))
        path = index.parent / src
        with Image.open(path) as image:
            image.verify()
        with Image.open(path) as image:
            assert image.format == "PNG" and image.width >= 600 and image.height >= 300


def test_main_prints_the_page_path(campaign, page):
    """``campaign-report DIR`` prints the path of ``DIR/report/index.html`` and nothing else."""
    assert page[2].strip() == str(campaign / "report" / "index.html")


def test_page_shows_the_campaign_and_the_paper_figures(campaign, page):
    """The page names the scenario, its seed and digest, the kept count of each controller
    from ``configs.parquet``, the paper's 767 of 1000 and its static medians and IQRs."""
    _, text, _ = page
    manifest = store.read_json(campaign / store.MANIFEST)
    assert "tiny" in text and str(manifest["seed"]) in text and manifest["scenario_digest"][:16] in text
    configs = pd.read_parquet(campaign / store.CONFIGS)
    for controller in manifest["scenario"]["controllers"]:
        kept = int((configs[f"status_{controller}"] == "ok").sum())
        assert re.search(rf"<code>{controller}</code>.*?<b>{kept}</b>", text, re.S)
    assert "<b>767</b>" in text
    for axis in manifest["scenario"]["forces"]["axes"]:
        median, iqr = PAPER_STATIC[axis]
        assert f"{median:.2f} µm" in text and f"{iqr:.2f} µm" in text


def test_profile_pools_both_force_signs(campaign):
    """The report's Fig. 2 profile pools the two signs: at every time its episode count is the
    sum of the per-sign counts of ``profile.parquet``, and its median lies between the two
    signs' medians."""
    key = ["controller", "axis", "t"]
    pooled = report.load_campaign(campaign).profile.set_index(key).sort_index()
    per_sign = pd.read_parquet(campaign / store.PROFILE).groupby(key)
    pd.testing.assert_series_equal(pooled["n"], per_sign["n"].sum().sort_index(), check_names=False)
    lo, hi = per_sign["median"].min().sort_index(), per_sign["median"].max().sort_index()
    assert ((pooled["median"] >= lo - 1e-15) & (pooled["median"] <= hi + 1e-15)).all()


def test_lengths_read_with_an_si_prefix():
    """Lengths [m] read with the prefix that makes them 1 to 999, rounding carried over."""
    assert si_length(5.83e-4) == "583 µm"
    assert si_length(-6.3e-6, trailing_zeros=True) == "−6.30 µm"
    assert si_length(9.997e-4) == "1 mm"
    assert si_length(2.5e-13) == "250 fm"
    assert si_length(0.0) == "0" and si_length(float("nan")) == "—"


def _copy(campaign: Path, tmp_path: Path) -> Path:
    out = tmp_path / "copy"
    shutil.copytree(campaign, out, ignore=shutil.ignore_patterns(report.REPORT_DIR))
    return out


@pytest.mark.parametrize(
    ("action", "named"),
    [
        ("remove", store.SUMMARY),
        ("remove", store.MANIFEST),
        ("remove", store.CONFIGS),
        ("remove", store.TRACES),
        ("garble", store.MANIFEST),
        ("garble", store.SUMMARY),
        ("garble", store.EPISODES),
        ("no directory", ""),
    ],
)
def test_unusable_campaign_exits_2_naming_the_file(campaign, tmp_path, capsys, action, named):
    """A campaign directory that is missing, lacks one of its files or holds a garbled one
    exits 2 with one line on stderr naming that file, no traceback and no page."""
    out = tmp_path / "nowhere" if action == "no directory" else _copy(campaign, tmp_path)
    path = out / named
    if action == "remove":
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    elif action == "garble":
        victim = next(path.glob("*.parquet")) if path.is_dir() else path
        victim.write_bytes(b"not a campaign file")
    assert report_cli.main([str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert err.startswith("campaign-report: error: ") and str(path) in err
    assert not (out / report.REPORT_DIR / report.INDEX).exists()
