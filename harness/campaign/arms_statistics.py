"""The statistics of an N-arm campaign (``summary.json``): per plant, each variant's errors,
each arm's share of the load, the compensations against the reference tuple, the welds, and
the issue's targets with pass or fail.

Errors are the paper's ‖ε̂‖ − ‖ε_s‖ [m] (``err_6d``, ``err_eq22``...) and, for the target, the
vector error ‖ε̂ − ε_s‖ (``err_6d_vector``); eq. 22 is compared with the mean of the tool points'
displacements, as the paper compares it, over the gain tuples (its 0.12 ± 0.22 mm, mean ± std,
measured on two real Pandas). Every statistic pools the episodes that ended ``ok``.

The targets (issue 19, as for two arms), each over a plant's ``ok`` episodes:

- ``online_6d_median``: the median of ‖ε̂ − ε_s‖, the online 6-D prediction at the hook, below
  1 µm;
- ``adjoint_compensation``: the largest ‖ε_s − ε_s,ref‖ / ‖ε_s,ref‖ of the adjoint compensation
  with the stiffness split, evaluated where the arms carry the load (``loaded``; ``q_star``
  when the scenario has no loaded one), below 1 %; failed if one of its episodes is not ``ok``;
- ``weld_deflection``: the largest bound on what the welds' give moves the hook
  (``weld_hook_shift_m``) over the hook's deviation, below 1 %.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from harness.campaign import store
from harness.campaign.store import column_matrix
from harness.campaign.two_arm_statistics import described
from harness.paper import PAPER_EQ22_ERROR
from harness.scenario.arms import ArmsScenario
from harness.scenario.two_arms import NONE

ERRORS = ("err_6d", "err_6d_vector", "err_6d_first_order", "err_6d_apriori", "err_eq22", "err_eq22_apriori")
# The targets: name -> (limit, what it measures).
TARGETS = {
    "online_6d_median": (1e-6, "median ‖ε̂ − ε_s‖ of the online 6-D prediction [m]"),
    "adjoint_compensation": (0.01, "largest ‖ε_s − ε_s,ref‖ / ‖ε_s,ref‖ of the adjoint compensation"),
    "weld_deflection": (0.01, "largest weld hook shift / ‖ε_s‖"),
}


def _described(values: np.ndarray) -> dict[str, float | int]:
    """:func:`~harness.campaign.two_arm_statistics.described` (quantiles, mean, std) with the
    largest value (the targets bound it)."""
    values = np.asarray(values, dtype=float)
    out = described(values)
    finite = values[np.isfinite(values)]
    out["max"] = float(finite.max()) if len(finite) else float("nan")
    return out


def variants_as_controllers(episodes: pd.DataFrame) -> pd.DataFrame:
    """The episodes seen as a single-arm campaign's, each (plant, variant) a "controller" with
    one force "axis", for :func:`harness.campaign.statistics.error_profile`."""
    several = episodes["plant"].nunique() > 1
    controller = episodes["plant"] + ":" + episodes["variant"] if several else episodes["variant"]
    return pd.DataFrame(
        {
            "episode_id": episodes["episode_id"],
            "config_id": episodes["config_id"],
            "controller": controller,
            "axis": "hook",
            "force_n": 1.0,
            "status": episodes["status"],
        }
    )


def summarize(episodes: pd.DataFrame, scenario: ArmsScenario) -> dict[str, Any]:
    """The summary of an N-arm campaign (see the module's docstring)."""
    ok = episodes["status"] == "ok"
    summary: dict[str, Any] = {
        "kind": store.ARMS_KIND,
        "unit": "m",
        "scenario": scenario.name,
        "n_arms": scenario.n_arms,
        "configs": {
            "sampled": scenario.n_configs,
            "named": len(scenario.named),
            "random": scenario.n_configs - len(scenario.named),
            "random_tries": scenario.random_tries,
        },
        "episodes_by_status": {k: int(v) for k, v in episodes["status"].value_counts().sort_index().items()},
        "kept_episodes": int(ok.sum()),
        "paper_eq22_error_m": {"mean": PAPER_EQ22_ERROR[0], "std": PAPER_EQ22_ERROR[1]},
        "plants": {},
    }
    for plant in scenario.plants:
        summary["plants"][plant] = _plant(episodes[episodes["plant"] == plant], scenario)
    return summary


def _plant(episodes: pd.DataFrame, scenario: ArmsScenario) -> dict[str, Any]:
    """The figures of one plant's episodes."""
    r = scenario.n_arms
    kept = episodes[episodes["status"] == "ok"]
    tuples = kept[kept["compensation"] == NONE]
    out: dict[str, Any] = {
        "episodes": len(episodes),
        "ok": len(kept),
        "variants": {
            variant: _figures(rows[rows["status"] == "ok"], len(rows), r)
            for variant, rows in episodes.groupby("variant", sort=False)
        },
        "shares": _shares(tuples, r),
        "eq22_error_m": _described(tuples["err_eq22"].to_numpy()),
        "err_6d_m": _described(tuples["err_6d"].to_numpy()),
    }
    out["all"] = _figures(kept, len(episodes), r)
    if scenario.compensation is not None:
        out["compensation"] = _compensation(episodes, scenario)
    dev = _norm(kept, "dev_sim")
    shift = kept["weld_hook_shift_m"].to_numpy()
    out["weld"] = {
        "residual_m": _described(kept["weld_residual_m"].to_numpy()),
        "residual_rad": _described(kept["weld_residual_rad"].to_numpy()),
        "hook_shift_m": _described(shift),
        "hook_shift_over_deviation": _described(shift / np.where(dev > 0, dev, np.nan)),
    }
    out["targets"] = _targets(out, kept, scenario)
    return out


def _norm(frame: pd.DataFrame, column: str) -> np.ndarray:
    return np.linalg.norm(column_matrix(frame, column), axis=1) if len(frame) else np.zeros(0)


def _figures(kept: pd.DataFrame, n: int, r: int) -> dict[str, Any]:
    """The statistics of one group of episodes (its ``ok`` ones)."""
    out: dict[str, Any] = {"episodes": n, "ok": len(kept)}
    for column in ERRORS:
        out[column] = _described(kept[column].to_numpy())
    out["deviation_norm"] = _described(_norm(kept, "dev_sim"))
    if len(kept):
        weld = np.stack([column_matrix(kept, f"load_share_weld_{i + 1}") for i in range(r)])
        pred = np.stack([column_matrix(kept, f"load_share_pred_{i + 1}") for i in range(r)])
        torques = np.stack([column_matrix(kept, f"load_share_sim_{i + 1}") for i in range(r)])
        pred_minus_weld = np.abs(pred - weld).max(axis=(0, 2))
        torques_minus_weld = np.abs(torques - weld).max(axis=(0, 2))
    else:
        pred_minus_weld = torques_minus_weld = np.zeros(0)
    out["load_share_pred_minus_weld_n"] = _described(pred_minus_weld)
    out["load_share_torques_minus_weld_n"] = _described(torques_minus_weld)
    residual = kept["weld_residual_m"].to_numpy() if len(kept) else np.zeros(0)
    out["weld_residual_max_m"] = float(np.nanmax(residual)) if np.isfinite(residual).any() else None
    poles = kept["max_pole_real"].to_numpy() if len(kept) else np.zeros(0)
    out["max_pole_real"] = float(np.nanmax(poles)) if np.isfinite(poles).any() else None
    return out


def _shares(kept: pd.DataFrame, r: int) -> dict[str, Any]:
    """Each arm's vertical share of the load (a fraction of the load's vertical force) per
    configuration and gain tuple: from the weld's force (what the arm carries, friction
    included), from its joint torques (what a real robot measures) and predicted online."""
    out: dict[str, Any] = {}
    load_z = column_matrix(kept, "wrench")[:, 2] if len(kept) else np.zeros(0)
    load_z = np.where(load_z != 0, load_z, np.nan)
    for (name, variant), rows in kept.groupby(["config_name", "variant"], sort=False):
        z = load_z[kept.index.get_indexer(rows.index)]
        entry: dict[str, Any] = {}
        for source, column in (
            ("weld", "load_share_weld"),
            ("torques", "load_share_sim"),
            ("pred", "load_share_pred"),
        ):
            entry[source] = [
                float(np.mean(column_matrix(rows, f"{column}_{i + 1}")[:, 2] / z)) for i in range(r)
            ]
        out.setdefault(str(name), {})[str(variant)] = entry
    return out


def _compensation(episodes: pd.DataFrame, scenario: ArmsScenario) -> dict[str, Any]:
    """How far each compensation brings the deviation back to the reference tuple's."""
    assert scenario.compensation is not None
    variants = scenario.variants()
    reference = next(v.label for v in variants if v.kp == scenario.compensation.reference and v.at == "")
    lost = "/".join(
        f"{scenario.compensation.to if i == scenario.compensation.arm - 1 else k:g}"
        for i, k in enumerate(scenario.compensation.reference)
    )
    out: dict[str, Any] = {"reference": reference, "uncompensated": lost, "variants": {}}
    for label in [lost, *(v.label for v in variants if v.compensation != NONE)]:
        table = _against_reference(episodes, label, reference, scenario)
        if table is not None:
            out["variants"][label] = table
    return out


def _against_reference(
    episodes: pd.DataFrame, label: str, reference: str, scenario: ArmsScenario
) -> dict[str, Any] | None:
    """Variant ``label``'s deviation against the reference tuple's, configuration by
    configuration, both ``ok``; the gains the other arms took (the K_Px eigenvalues)."""
    rows = episodes[episodes["variant"] == label]
    if not len(rows):
        return None
    mine = rows[rows["status"] == "ok"].set_index("config_id")
    ref = episodes[(episodes["variant"] == reference) & (episodes["status"] == "ok")].set_index("config_id")
    common = mine.index.intersection(ref.index)
    dev = column_matrix(mine.loc[common], "dev_sim") if len(common) else np.zeros((0, 3))
    dev_ref = column_matrix(ref.loc[common], "dev_sim") if len(common) else np.zeros((0, 3))
    norm, norm_ref = np.linalg.norm(dev, axis=1), np.linalg.norm(dev_ref, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        relative = np.linalg.norm(dev - dev_ref, axis=1) / norm_ref
    losing = scenario.compensation.arm if scenario.compensation is not None else 1
    eig = []
    for i in range(scenario.n_arms):
        if i + 1 != losing and len(mine):
            K = column_matrix(mine, f"kp_matrix_{i + 1}").reshape(-1, 6, 6)
            if np.isfinite(K).all():
                eig.append(np.linalg.eigvals(K).real)  # K_Px need not be symmetric
    values = np.concatenate(eig).ravel() if eig else np.zeros(0)
    poles = mine.loc[common, "max_pole_real"].to_numpy() if len(common) else np.zeros(0)
    return {
        "episodes": len(rows),
        "ok": len(mine),
        "configs": len(common),
        "relative_change": _described(relative),
        "norm_difference_m": _described(norm - norm_ref),
        "others_kp_eigenvalues": [float(values.min()), float(values.max())] if values.size else None,
        "max_pole_real": float(np.nanmax(poles)) if np.isfinite(poles).any() else None,
        "by_config": {
            str(mine.loc[i, "config_name"]): {"relative_change": float(x), "norm_difference_m": float(d)}
            for i, x, d in zip(common, relative, norm - norm_ref, strict=True)
        },
    }


def _targets(plant: dict[str, Any], kept: pd.DataFrame, scenario: ArmsScenario) -> dict[str, Any]:
    """The issue's targets with their values and pass or fail (see the module's docstring)."""
    out: dict[str, Any] = {}

    def target(name: str, value: float | None, extra: bool = True, note: str = "") -> None:
        limit, what = TARGETS[name]
        passed = value is not None and bool(np.isfinite(value)) and value < limit and extra
        out[name] = {"value": value, "limit": limit, "what": what + note, "pass": bool(passed)}

    median = plant["all"]["err_6d_vector"]["median"]
    target("online_6d_median", None if not np.isfinite(median) else float(median))
    c = scenario.compensation
    if c is not None and "adjoint" in c.variants:
        at = "loaded" if "loaded" in c.at else "q_star"
        split = "stiffness" if "stiffness" in c.splits else c.splits[0]
        label = next(
            v.label
            for v in scenario.variants()
            if v.compensation == "adjoint" and v.at == at and v.split == split
        )
        entry = plant.get("compensation", {}).get("variants", {}).get(label)
        largest = entry["relative_change"]["max"] if entry else float("nan")
        all_ok = entry is not None and entry["ok"] == entry["episodes"] == entry["configs"]
        target(
            "adjoint_compensation",
            None if not np.isfinite(largest) else float(largest),
            all_ok,
            f" ({label})",
        )
    ratio = plant["weld"]["hook_shift_over_deviation"]["max"]
    target("weld_deflection", None if not np.isfinite(ratio) else float(ratio))
    return out
