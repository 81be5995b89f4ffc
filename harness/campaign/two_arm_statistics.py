"""The statistics of a two-arm campaign (``summary.json``), beside the paper's section VI-B.

Errors are the paper's ‖ε̂‖ − ‖ε_s‖, predicted minus simulated norm [m]: the 6-D predictions
against the hook's deviation, eq. 22 against the mean of the two tool points' (as the paper
compares it). Every statistic pools the episodes that ended ``ok``; each is given as quantiles
(:func:`harness.campaign.statistics.describe`) and as mean ± standard deviation, the paper's
form (0.12 ± 0.22 mm for eq. 22 over its configurations and gain pairs; a compensated deviation
within 0.34 ± 0.03 mm of the original).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from harness.campaign import store
from harness.campaign.statistics import describe
from harness.campaign.store import column_matrix
from harness.paper import PAPER_COMPENSATION, PAPER_EQ22_ERROR
from harness.scenario.two_arms import NONE, TwoArmScenario

ERRORS = ("err_6d", "err_6d_vector", "err_6d_first_order", "err_6d_apriori", "err_eq22", "err_eq22_apriori")


def described(values: np.ndarray) -> dict[str, float | int]:
    """:func:`describe`, with the mean and the standard deviation (the paper's form)."""
    out = describe(np.asarray(values, dtype=float))
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    out["mean"] = float(finite.mean()) if len(finite) else float("nan")
    out["std"] = float(finite.std()) if len(finite) else float("nan")
    return out


def variants_as_controllers(episodes: pd.DataFrame) -> pd.DataFrame:
    """The episodes seen as a single-arm campaign's, each gain variant a "controller" with one
    force "axis", so that :func:`harness.campaign.statistics.error_profile` groups them."""
    return pd.DataFrame(
        {
            "episode_id": episodes["episode_id"],
            "config_id": episodes["config_id"],
            "controller": episodes["variant"],
            "axis": "hook",
            "force_n": 1.0,
            "status": episodes["status"],
        }
    )


def summarize(episodes: pd.DataFrame, scenario: TwoArmScenario) -> dict[str, Any]:
    """The summary of a two-arm campaign (see the module's docstring)."""
    ok = episodes["status"] == "ok"
    summary: dict[str, Any] = {
        "kind": store.TWO_ARM_KIND,
        "unit": "m",
        "scenario": scenario.name,
        "configs": {
            "sampled": scenario.n_configs,
            "named": len(scenario.named),
            "random": scenario.n_configs - len(scenario.named),
            "random_tries": scenario.random_tries,
        },
        "episodes_by_status": {k: int(v) for k, v in episodes["status"].value_counts().sort_index().items()},
        "kept_episodes": int(ok.sum()),
        "variants": {},
        "configurations": {},
    }
    for variant, rows in episodes.groupby("variant", sort=False):
        kept = rows[rows["status"] == "ok"]
        summary["variants"][variant] = _figures(kept, len(rows))
    for name, rows in episodes.groupby("config_name", sort=False):
        summary["configurations"][name] = {
            variant: _figures(part[part["status"] == "ok"], len(part))
            for variant, part in rows.groupby("variant", sort=False)
        }
    pairs = episodes[ok & (episodes["compensation"] == NONE)]
    summary["paper_comparison"] = {
        "eq22_error_m": described(pairs["err_eq22"].to_numpy()),
        "err_6d_m": described(pairs["err_6d"].to_numpy()),
        "paper_eq22_error_m": {"mean": PAPER_EQ22_ERROR[0], "std": PAPER_EQ22_ERROR[1]},
    }
    if scenario.compensation is not None:
        summary["compensation"] = _compensation(episodes, scenario)
    weld = episodes[ok]
    deviation = np.linalg.norm(column_matrix(weld, "dev_pred_6d"), axis=1) if len(weld) else np.zeros(0)
    summary["weld"] = {
        "residual_m": described(weld["weld_residual_m"].to_numpy()),
        "residual_rad": described(weld["weld_residual_rad"].to_numpy()),
        "residual_hold_m": described(weld["weld_residual_hold_m"].to_numpy()),
        "hook_shift_m": described(weld["weld_hook_shift_m"].to_numpy()),
        "hook_shift_over_deviation": described(
            weld["weld_hook_shift_m"].to_numpy() / np.where(deviation > 0, deviation, np.nan)
        ),
    }
    return summary


def _figures(kept: pd.DataFrame, n: int) -> dict[str, Any]:
    """The statistics of one group of episodes (its ``ok`` ones)."""
    out: dict[str, Any] = {"episodes": n, "ok": len(kept)}
    for column in ERRORS:
        out[column] = described(kept[column].to_numpy())
    if len(kept):
        dev = np.linalg.norm(column_matrix(kept, "dev_sim"), axis=1)
        share_sim, share_pred = (
            column_matrix(kept, "load_share_sim_1"),
            column_matrix(kept, "load_share_pred_1"),
        )
        share_error = np.linalg.norm(share_sim - share_pred, axis=1)
        load = np.linalg.norm(column_matrix(kept, "wrench")[:, :3], axis=1)
        load_z = column_matrix(kept, "wrench")[:, 2]
        share_fraction = share_pred[:, 2] / np.where(load_z != 0, load_z, np.nan)
    else:
        dev = share_error = load = share_fraction = np.zeros(0)
    out["deviation_norm"] = described(dev)
    out["load_share_error_n"] = described(share_error)
    out["load_share_error_over_load"] = described(share_error / np.where(load > 0, load, np.nan))
    out["load_share_1_vertical_fraction"] = described(share_fraction)
    residual = kept["weld_residual_m"].to_numpy() if len(kept) else np.zeros(0)
    out["weld_residual_max_m"] = float(np.nanmax(residual)) if np.isfinite(residual).any() else None
    poles = kept["max_pole_real"].to_numpy() if len(kept) else np.zeros(0)
    out["max_pole_real"] = float(np.nanmax(poles)) if np.isfinite(poles).any() else None
    return out


def _compensation(episodes: pd.DataFrame, scenario: TwoArmScenario) -> dict[str, Any]:
    """How far each compensation brings the deviation back to the reference pair's."""
    assert scenario.compensation is not None
    c = scenario.compensation
    reference = f"{c.reference[0]:g}/{c.reference[1]:g}"
    lost = f"{c.arm_1_to:g}/{c.reference[1]:g}"
    out: dict[str, Any] = {"reference": reference, "uncompensated": lost, "variants": {}}
    compensated = [v.label for v in scenario.variants() if v.compensation != NONE]
    for label in [lost, *compensated]:
        table = _against_reference(episodes, label, reference)
        if table is None:
            continue
        out["variants"][label] = table
    return out


def _against_reference(episodes: pd.DataFrame, label: str, reference: str) -> dict[str, Any] | None:
    """The deviation of variant ``label`` against the reference pair's, configuration by
    configuration, both ``ok``."""
    mine = episodes[(episodes["variant"] == label) & (episodes["status"] == "ok")].set_index("config_id")
    ref = episodes[(episodes["variant"] == reference) & (episodes["status"] == "ok")].set_index("config_id")
    common = mine.index.intersection(ref.index)
    if not len(mine) and not len(ref):
        return None
    dev = column_matrix(mine.loc[common], "dev_sim") if len(common) else np.zeros((0, 3))
    dev_ref = column_matrix(ref.loc[common], "dev_sim") if len(common) else np.zeros((0, 3))
    norm, norm_ref = np.linalg.norm(dev, axis=1), np.linalg.norm(dev_ref, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        relative = np.linalg.norm(dev - dev_ref, axis=1) / norm_ref
    poles = mine.loc[common, "max_pole_real"].to_numpy() if len(common) else np.zeros(0)
    return {
        "configs": len(common),
        "relative_change": described(relative),
        "norm_difference_m": described(norm - norm_ref),
        "paper_norm_difference_m": {"mean": PAPER_COMPENSATION[0], "std": PAPER_COMPENSATION[1]},
        "max_pole_real": float(np.nanmax(poles)) if np.isfinite(poles).any() else None,
        "by_config": {
            str(mine.loc[i, "config_name"]): {
                "relative_change": float(r),
                "norm_difference_m": float(d),
                "deviation_norm_m": float(a),
                "reference_norm_m": float(b),
            }
            for i, r, d, a, b in zip(common, relative, norm - norm_ref, norm, norm_ref, strict=True)
        },
    }
