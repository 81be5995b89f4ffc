"""``check-regression DIR [--baseline FILE] [--update]``: a campaign's figures against its
committed baseline (:mod:`harness.analysis.regression`)."""

from __future__ import annotations

import sys
from pathlib import Path

from harness.analysis.regression import BASELINE_DIR, check_baseline, read_campaign, update_baseline
from harness.cli.command_line import ArgumentParser
from harness.errors import HarnessError
from harness.kinds.registry import kind_of_output


def main(argv: list[str] | None = None) -> int:
    """``check-regression DIR [--baseline FILE] [--update]``.

    Returns:
        0 every figure holds (or the baseline was written), 1 some regressed, 2 unusable input.
    """
    parser = ArgumentParser(
        prog="check-regression",
        description="Compare a campaign's static error statistics and kept counts with a committed "
        "baseline; exit 0 when all hold, 1 when some regressed, 2 on unusable input.",
    )
    parser.add_argument("dir", type=Path, help="a finished campaign's output directory")
    parser.add_argument(
        "--baseline",
        type=Path,
        default=None,
        help=f"baseline JSON (default: {BASELINE_DIR}/<scenario name>.json)",
    )
    parser.add_argument(
        "--update",
        action="store_true",
        help="write the baseline from DIR (create it if absent), keeping the tolerances it has",
    )
    args = parser.parse_args(argv)
    try:
        kind = kind_of_output(args.dir)
        campaign = read_campaign(args.dir, kind.regression_figures, kind.dataset_schemas)
        path = args.baseline if args.baseline is not None else BASELINE_DIR / f"{campaign.scenario}.json"
        return update_baseline(campaign, path) if args.update else check_baseline(campaign, path)
    except HarnessError as exc:
        print(f"check-regression: error: {exc}", file=sys.stderr)
        return 2


def entry() -> None:
    """The ``check-regression`` console script."""
    sys.exit(main())
