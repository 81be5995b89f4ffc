"""``campaign-report DIR``: write ``DIR/report/index.html`` (the page of a campaign, a two-arm
campaign, a recording's output or a sweep) and print its path."""

from __future__ import annotations

import sys
from pathlib import Path

from harness.analysis.report import REPORT_DIR
from harness.cli.command_line import ArgumentParser
from harness.errors import HarnessError
from harness.kinds.registry import kind_of_output


def main(argv: list[str] | None = None) -> int:
    """``campaign-report DIR``: write ``DIR/report/index.html`` and print its path.

    Returns:
        0 once written, 2 on unusable input (one line on stderr naming the file).
    """
    parser = ArgumentParser(
        prog="campaign-report",
        description="Write DIR/report/index.html: the campaign's scenario, exclusions, the paper's Fig. 2, "
        "static statistics beside the paper's and the static error distributions.",
    )
    parser.add_argument("dir", type=Path, help="a campaign's output directory (run-campaign --out)")
    parser.add_argument("--videos", action="store_true", help="also a video of each robot picture's episode")
    parser.add_argument(
        "--scenario",
        type=Path,
        help="the scenario file the campaign ran, to replay its robots' episodes "
        "(default: the manifest's scenario_file, else a shipped one; checked by digest)",
    )
    args = parser.parse_args(argv)
    try:
        index = kind_of_output(args.dir).render_report(
            args.dir, args.dir / REPORT_DIR, videos=args.videos, scenario_path=args.scenario
        )
    except HarnessError as exc:
        print(f"campaign-report: error: {exc}", file=sys.stderr)
        return 2
    print(index)
    return 0


def entry() -> None:
    """The ``campaign-report`` console script."""
    sys.exit(main())
