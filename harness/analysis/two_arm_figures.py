"""The figures of a two-arm campaign's report, in the style of :mod:`harness.analysis.figures`.

- :func:`fig5_figure`: the paper's Fig. 5 analogue, one panel per gain variant of one
  configuration: the hook's deviation norm over time, simulated (solid) and predicted online
  (dashed), the load's onset and release marked.
- :func:`error_figure`: the static errors of each prediction per gain variant, on a log axis.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from harness.analysis.figures import (
    APRIORI_COLOR,
    MEDIAN_COLOR,
    ONSET_COLOR,
    RELEASE_COLOR,
    length_unit,
    log_length_axis,
    save_figure,
    styled,
)

SIMULATED_COLOR = "#1f77b4"  # the paper's Fig. 5: measured in blue...
PREDICTED_COLOR = "#ff7f0e"  # ...predicted in orange


def fig5_figure(traces: dict[str, pd.DataFrame], force_s: float, title: str, path: Path) -> None:
    """The deviation norm of the hook over time, one panel per variant.

    Args:
        traces: per variant label, its episode's samples: ``t`` [s from the onset],
            ``dev_sim_{x,y,z}`` and ``dev_pred_{x,y,z}`` [m].
        force_s: the load step's duration on the trace's timeline [s].
        title: the figure's title (the configuration).
        path: the PNG to write.
    """
    labels = list(traces)
    columns = min(3, max(1, len(labels)))
    rows = math.ceil(len(labels) / columns)
    peak = max(
        (
            float(np.nanmax(np.linalg.norm(frame[[f"dev_sim_{a}" for a in "xyz"]].to_numpy(), axis=1)))
            for frame in traces.values()
            if len(frame)
        ),
        default=1e-3,
    )
    scale, unit = length_unit(peak)
    with styled():
        fig, axes = plt.subplots(
            rows, columns, figsize=(4.6 * columns, 3.2 * rows), squeeze=False, sharey=True
        )
        for ax, label in zip(axes.flat, labels, strict=False):
            frame = traces[label]
            t = frame["t"].to_numpy()
            sim = np.linalg.norm(frame[[f"dev_sim_{a}" for a in "xyz"]].to_numpy(), axis=1)
            pred = np.linalg.norm(frame[[f"dev_pred_{a}" for a in "xyz"]].to_numpy(), axis=1)
            ax.plot(t, sim / scale, color=SIMULATED_COLOR, lw=1.6, label="simulated")
            ax.plot(t, pred / scale, color=PREDICTED_COLOR, lw=1.4, ls="--", label="predicted (online, 6-D)")
            ax.axvline(0.0, color=ONSET_COLOR, ls="--", lw=1.0)
            ax.axvline(force_s, color=RELEASE_COLOR, ls=":", lw=1.0)
            ax.set_title(label)
            ax.set_xlabel("t from the load's onset [s]")
        for ax in axes[:, 0]:
            ax.set_ylabel(f"‖deviation‖ of the hook [{unit}]")
        for ax in list(axes.flat)[len(labels) :]:
            ax.set_axis_off()
        axes.flat[0].legend(loc="upper right")
        fig.suptitle(title)
        fig.tight_layout()
        save_figure(fig, path)


def error_figure(episodes: pd.DataFrame, variants: list[str], path: Path) -> None:
    """|static error| of each prediction, one row of points per variant, log axis.

    Args:
        episodes: the ``ok`` episodes, with ``variant`` and the ``err_*`` columns [m].
        variants: the variants, top to bottom.
        path: the PNG to write.
    """
    kinds = (
        ("err_6d", "6-D online", MEDIAN_COLOR, "o"),
        ("err_6d_first_order", "6-D online, first order", "#2ca02c", "s"),
        ("err_6d_apriori", "6-D a priori", APRIORI_COLOR, "^"),
        ("err_eq22", "eq. 22 online", "#c0392b", "D"),
    )
    values = [np.abs(episodes[c].to_numpy(dtype=float)) for c, *_ in kinds]
    finite = np.concatenate([v[np.isfinite(v) & (v > 0)] for v in values]) if values else np.zeros(0)
    lo, hi = (finite.min() / 2, finite.max() * 2) if len(finite) else (1e-9, 1e-3)
    with styled():
        fig, ax = plt.subplots(figsize=(9.0, 0.45 * len(variants) + 1.6))
        for k, (column, name, color, marker) in enumerate(kinds):
            for i, variant in enumerate(variants):
                rows = episodes[episodes["variant"] == variant]
                v = np.abs(rows[column].to_numpy(dtype=float))
                y = np.full(len(v), len(variants) - 1 - i) + (k - 1.5) * 0.16
                ax.scatter(
                    np.where(v > 0, v, lo),
                    y,
                    s=22,
                    color=color,
                    marker=marker,
                    label=name if i == 0 else None,
                )
        ax.set_xscale("log")
        ax.set_xlim(lo, hi)
        log_length_axis(ax.xaxis, lo, hi)
        ax.set_yticks(range(len(variants)), list(reversed(variants)))
        ax.set_xlabel("|‖ε̂‖ − ‖ε_s‖| at the static state")
        ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=4, frameon=False)
        fig.tight_layout()
        save_figure(fig, path)
