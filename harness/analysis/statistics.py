"""Error-profile statistics of a campaign, as in the paper's section IV-B and Fig. 2.

The error is the paper's ‖ε̂‖ - ‖ε_s‖: predicted minus simulated deviation norm [m]. The
statistics pool the episodes of the configurations a controller *kept*: those whose every
episode for that controller ended ``ok`` (the paper kept 767 of 1000 configurations).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
import pandas as pd

QUANTILES = {"p05": 5, "q25": 25, "median": 50, "q75": 75, "p95": 95}


def kept_episodes(episodes: pd.DataFrame) -> pd.Series:
    """Whether each episode counts: it is ``ok`` and so are its configuration's others."""
    ok = episodes["status"] == "ok"
    config_ok = ok.groupby([episodes["controller"], episodes["config_id"]]).transform("all")
    return ok & config_ok


def describe(values: np.ndarray) -> dict[str, float | int]:
    """n, quantiles and IQR of a sample [same unit as values]; NaN statistics when empty."""
    values = values[np.isfinite(values)]
    out: dict[str, float | int] = {"n": len(values)}
    q = np.percentile(values, list(QUANTILES.values())) if len(values) else [np.nan] * len(QUANTILES)
    out.update({name: float(v) for name, v in zip(QUANTILES, q, strict=True)})
    out["iqr"] = out["q75"] - out["q25"]
    return out


def summarize(episodes: pd.DataFrame, n_configs: int) -> dict[str, Any]:
    """Static-phase statistics per controller x axis, online and a priori, and the counts."""
    kept = kept_episodes(episodes)
    configs = episodes.groupby("config_id")["status"].agg(lambda s: (s == "self_collision").all())
    summary: dict[str, Any] = {
        "unit": "m",
        "configs": {"sampled": n_configs, "self_collision": int(configs.sum())},
        "controllers": {},
    }
    for controller, group in episodes.groupby("controller", sort=False):
        group_kept = kept[group.index]
        per_config = group_kept.groupby(group["config_id"]).all()
        entry: dict[str, Any] = {
            "kept_configs": int(per_config.sum()),
            "episodes_by_status": {k: int(v) for k, v in group["status"].value_counts().sort_index().items()},
            "axes": {},
        }
        for axis, rows in group[group_kept].groupby("axis", sort=False):
            dev = np.linalg.norm(np.stack(rows["dev_sim"].to_numpy()), axis=1)
            entry["axes"][axis] = {
                "online": describe(rows["err_online"].to_numpy()),
                "apriori": describe(rows["err_apriori"].to_numpy()),
                "deviation_norm": describe(dev),
            }
        summary["controllers"][controller] = entry
    return summary


def error_profile(episodes: pd.DataFrame, blocks: Iterable[tuple[np.ndarray, np.ndarray]]) -> pd.DataFrame:
    """Quantiles of the error over kept episodes at each sample time.

    Args:
        episodes: the episodes table.
        blocks: (times (k,) [s], err (n_kept, k) [m]) blocks of the kept episodes' traces,
            rows in ``profile_episode_ids(episodes)`` order (see
            :func:`harness.campaign.store.trace_error_blocks`).

    Returns:
        One row per controller x axis x force sign x time: ``n`` and the quantiles of
        ``QUANTILES`` [m].
    """
    meta = episodes.loc[kept_episodes(episodes), ["episode_id", "controller", "axis", "force_n"]]
    meta = meta.sort_values("episode_id").assign(sign=np.sign(meta["force_n"]).astype(int))
    groups = [
        (key, rows.to_numpy())
        for key, rows in meta.reset_index(drop=True)
        .groupby(["controller", "axis", "sign"], sort=False)
        .groups.items()
    ]
    frames = []
    for times, err in blocks:
        for (controller, axis, sign), rows in groups:
            block = err[rows].astype(np.float64)
            with np.errstate(all="ignore"):
                q = np.nanpercentile(block, list(QUANTILES.values()), axis=0)
            frame = pd.DataFrame({"controller": controller, "axis": axis, "sign": sign, "t": times})
            frame["n"] = np.isfinite(block).sum(axis=0)
            for i, name in enumerate(QUANTILES):
                frame[name] = q[i]
            frames.append(frame)
    columns = ["controller", "axis", "sign", "t", "n", *QUANTILES]
    if not frames:
        return pd.DataFrame(columns=columns)
    profile = pd.concat(frames, ignore_index=True)
    return profile.sort_values(["controller", "axis", "sign", "t"], kind="stable", ignore_index=True)[columns]


def profile_episode_ids(episodes: pd.DataFrame) -> np.ndarray:
    """The sorted ids of the episodes the profile pools (the kept ones)."""
    return np.sort(episodes.loc[kept_episodes(episodes), "episode_id"].to_numpy())
