"""The summary's statistics on the edge cases a real campaign can reach."""

from __future__ import annotations

import numpy as np
import pandas as pd

from harness.campaign.statistics import against_reduction


def _episodes(n: int) -> pd.DataFrame:
    """``n`` kept episodes of each of cartesian_ct and cartesian_qp, the same (configuration,
    force) pairs, no joint at a limit."""
    rows = [
        {
            "config_id": i,
            "axis": "x",
            "force_n": 20.0,
            "controller": controller,
            "limit_any": False,  # with_measures's: no joint at a limit
            "err_apriori": 1e-3 + (2e-12 if controller == "cartesian_qp" else 0.0),
            "q_final": np.zeros(7),
        }
        for controller in ("cartesian_ct", "cartesian_qp")
        for i in range(n)
    ]
    columns = ["config_id", "axis", "force_n", "controller", "limit_any", "err_apriori", "q_final"]
    # The column types of a campaign's episodes table, which an empty table keeps too.
    types = {"config_id": int, "force_n": float, "err_apriori": float, "limit_any": bool}
    return pd.DataFrame(rows, columns=columns).astype(types)


def test_qp_comparison_of_a_campaign_that_kept_nothing_is_empty_not_a_crash():
    """With no kept episode (a campaign whose every episode was excluded) there is nothing to
    compare: zero episodes and no statistics, where an empty list used as a row mask selected
    no columns and raised a KeyError."""
    empty = against_reduction(_episodes(0), "cartesian_qp", "cartesian_ct")
    assert empty == {"episodes": 0, "median_abs": None, "p99_abs": None, "max_abs": None, "other_rest": 0}


def test_qp_comparison_pairs_the_same_configuration_and_force():
    """The QP's regularisation bias is the difference of the two a-priori errors on the same
    episode: here 2 pm on each of three pairs."""
    stats = against_reduction(_episodes(3), "cartesian_qp", "cartesian_ct")
    assert stats["episodes"] == 3 and stats["other_rest"] == 0
    assert abs(stats["max_abs"] - 2e-12) < 1e-18 and abs(stats["median_abs"] - 2e-12) < 1e-18
