"""A campaign's datasets read by pandas, DuckDB and polars, which must agree.

Reads the ``episodes`` and ``traces`` folders of a finished campaign with each library (the
whole folder of Parquet files, as a user would), and computes with each the same figures: the
rows of both tables (the traces' with a value: NaN samples follow a failure), the episodes per
controller and status, and the median ``err`` of the traces per controller (joined on
``episode_id``). Prints one JSON object: per library, those figures and the seconds it took;
``agree``, whether all three gave the same. DuckDB and polars come with the ``bench`` extra
(``pip install -e ".[bench]"``).

    python3 benchmarks/read_datasets.py OUT_DIR
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import pandas as pd


def with_pandas(out: Path) -> dict[str, Any]:
    episodes = pd.read_parquet(out / "episodes", columns=["episode_id", "controller", "status"])
    traces = pd.read_parquet(out / "traces", columns=["episode_id", "err"]).dropna()
    counts = episodes.groupby(["controller", "status"]).size()
    joined = traces.merge(episodes[["episode_id", "controller"]], on="episode_id")
    medians = joined.groupby("controller")["err"].median()
    return _figures(len(episodes), len(traces), counts.items(), medians.items())


def with_duckdb(out: Path) -> dict[str, Any]:
    import duckdb

    con = duckdb.connect()
    episodes, traces = (
        f"read_parquet('{out / 'episodes'}/*.parquet')",
        f"read_parquet('{out / 'traces'}/*.parquet')",
    )
    n_episodes = con.execute(f"select count(*) from {episodes}").fetchone()[0]  # type: ignore[index]
    n_traces = con.execute(f"select count(*) from {traces} where not isnan(err)").fetchone()[0]  # type: ignore[index]
    counts = con.execute(f"select controller, status, count(*) from {episodes} group by all").fetchall()
    joined = f"{traces} t join {episodes} e using (episode_id) where not isnan(t.err)"
    medians = con.execute(f"select e.controller, median(t.err) from {joined} group by all").fetchall()
    return _figures(n_episodes, n_traces, (((c, s), n) for c, s, n in counts), medians)


def with_polars(out: Path) -> dict[str, Any]:
    import polars as pl

    episodes = pl.scan_parquet(out / "episodes" / "*.parquet").select("episode_id", "controller", "status")
    traces = pl.scan_parquet(out / "traces" / "*.parquet").select("episode_id", "err")
    n_episodes = episodes.select(pl.len()).collect().item()
    n_traces = traces.filter(pl.col("err").is_not_nan()).select(pl.len()).collect().item()
    traces = traces.filter(pl.col("err").is_not_nan())
    counts = episodes.group_by("controller", "status").len().collect().rows()
    medians = (
        traces.join(episodes.select("episode_id", "controller"), on="episode_id")
        .group_by("controller")
        .agg(pl.col("err").median())
        .collect()
        .rows()
    )
    return _figures(n_episodes, n_traces, (((c, s), n) for c, s, n in counts), medians)


def _figures(n_episodes, n_traces, counts, medians) -> dict[str, Any]:
    """The figures every library gives, in one canonical form (float32 medians, as stored)."""
    return {
        "episodes": int(n_episodes),
        "traces": int(n_traces),
        "by_status": {f"{c}/{s}": int(n) for (c, s), n in sorted(counts)},
        "median_err": {c: float(f"{float(m):.6e}") for c, m in sorted(medians)},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", type=Path, help="a finished campaign's output directory")
    args = parser.parse_args(argv)
    result: dict[str, Any] = {}
    for name, read in (("pandas", with_pandas), ("duckdb", with_duckdb), ("polars", with_polars)):
        start = time.perf_counter()
        figures = read(args.out)
        result[name] = figures | {"seconds": round(time.perf_counter() - start, 3)}
    strip = [{k: v for k, v in result[name].items() if k != "seconds"} for name in result]
    result["agree"] = all(s == strip[0] for s in strip)
    json.dump(result, sys.stdout, indent=2)
    print()
    return 0 if result["agree"] else 1


if __name__ == "__main__":
    sys.exit(main())
