"""``paper-fig1 [--out FILE.png] [--json]``: the paper's Fig. 1 redrawn
(:mod:`harness.analysis.fig1`)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from harness.analysis.fig1 import CONFIGURATIONS, DEFAULT_OUT, FORCE_BOX, fig1_panels
from harness.cli.command_line import ArgumentParser


def main(argv: list[str] | None = None) -> int:
    """``paper-fig1 [--out FILE.png] [--json]``."""
    from harness.analysis.polytope_figures import Panel, polytope_grid_figure

    parser = ArgumentParser(
        prog="paper-fig1",
        description="Redraw the paper's Fig. 1 (deviation polytopes for a unit force cube, two "
        "configurations, three controllers) and print each panel's volume and largest deviation.",
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="PNG to write (default: %(default)s)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    args = parser.parse_args(argv)
    panels = fig1_panels()
    grid = [
        [
            Panel(p.polytope, 0, f"{p.controller}, configuration {row + 1}")
            for p in panels
            if p.configuration == row
        ]
        for row in range(len(CONFIGURATIONS))
    ]
    try:
        polytope_grid_figure(
            grid,
            args.out,
            suptitle="Deviation polytopes for |f_i| ≤ 1 N: "
            "K_Pq = diag(1..7), K_Px = diag(1, 2, 3), K_Px = I₃",
        )
    except OSError as exc:
        print(f"paper-fig1: error: cannot write {args.out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    rows = [p.figures() for p in panels]
    if args.json:
        print(json.dumps({"figure": str(args.out), "force_box_n": FORCE_BOX.hi.tolist(), "panels": rows}))
        return 0
    print("the paper's Fig. 1: deviation polytopes for forces |f_i| <= 1 N at the Panda's tool point")
    print(f"{'config':<8}{'controller':<20}{'volume [m³]':>14}{'max ‖ε̂‖ [m]':>15}  direction")
    for p in panels:
        norm = float(p.polytope.max_deviation()[0][0])
        direction = ", ".join(f"{v:+.3f}" for v in p.polytope.max_direction()[0])
        volume = p.polytope.volume[0]
        print(f"{p.configuration + 1:<8}{p.controller:<20}{volume:>14.4g}{norm:>15.4g}  [{direction}]")
    print(f"figure: {args.out}")
    return 0


def entry() -> None:
    """The ``paper-fig1`` console script."""
    sys.exit(main())
