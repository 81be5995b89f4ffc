"""The report's figures, drawn with matplotlib's Agg backend in one style.

Every length is stored in metres and shown with an SI prefix chosen for its size (pm, nm,
µm, mm), so that a picometre plateau and a millimetre transient each read at a glance.

Figures:

- :func:`profile_figure`: the paper's Fig. 2 for one controller, one panel per force axis:
  the error ‖ε̂(t)‖ - ‖ε_s(t)‖ over time, median as a line, interquartile range and 5-95 %
  as bands, the force onset marked, and an inset zoomed on the static phase.
- :func:`static_distribution_figure`: histograms of the static |error|, online and a priori,
  on a log axis, one panel per controller.
- :func:`error_vs_deviation_figure`: the static |error| against the size of the simulated
  deviation ‖ε_s‖, one panel per controller.
- :func:`exclusion_figure`: each controller's kept and excluded configurations against how
  close q* is to a singularity and to the joint limits.
- :func:`linearity_figure`: the relative error of the paper's linear a-priori prediction
  against the exact one, as a function of the force, one line per controller (log-log).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.ticker import FuncFormatter, MaxNLocator, NullFormatter
from matplotlib.transforms import blended_transform_factory

from harness.analysis.figure_style import APRIORI_COLOR as APRIORI_COLOR
from harness.analysis.figure_style import INSET_FIT as INSET_FIT
from harness.analysis.figure_style import INSET_PLACE as INSET_PLACE
from harness.analysis.figure_style import INSET_WINDOW as INSET_WINDOW
from harness.analysis.figure_style import IQR_COLOR as IQR_COLOR
from harness.analysis.figure_style import MEDIAN_COLOR as MEDIAN_COLOR
from harness.analysis.figure_style import ONLINE_COLOR as ONLINE_COLOR
from harness.analysis.figure_style import ONSET_COLOR as ONSET_COLOR
from harness.analysis.figure_style import P90_COLOR as P90_COLOR
from harness.analysis.figure_style import RELEASE_COLOR as RELEASE_COLOR
from harness.analysis.figure_style import STYLE as STYLE
from harness.analysis.figure_style import length_unit as length_unit
from harness.analysis.figure_style import log_length_axis as log_length_axis
from harness.analysis.figure_style import save_figure as save_figure
from harness.analysis.figure_style import si_length as si_length
from harness.analysis.figure_style import styled as styled


def _empty(ax: Axes, title: str) -> None:
    """A panel without data: its title and a word saying so."""
    ax.set_axis_off()
    ax.set_title(title)
    ax.text(0.5, 0.5, "no kept episode", ha="center", va="center", transform=ax.transAxes, color="0.4")


def _unit_formatter(scale: float) -> FuncFormatter:
    return FuncFormatter(lambda v, _: f"{v / scale:g}".replace("-", "−"))


def _bands(ax: Axes, frame: pd.DataFrame) -> None:
    t = frame["t"].to_numpy()
    ax.fill_between(t, frame["p05"], frame["p95"], color=P90_COLOR, hatch="..", edgecolor="#a9c4e6", lw=0)
    ax.fill_between(t, frame["q25"], frame["q75"], color=IQR_COLOR, lw=0)
    ax.plot(t, frame["median"], color=MEDIAN_COLOR, lw=1.6)


def _zoom_limits(frame: pd.DataFrame, force_s: float) -> tuple[float, float]:
    """Heights [m] of the inset: the 5-95 % band over the settled part of the force phase."""
    fit = frame[(frame["t"] >= INSET_FIT[0] * force_s) & (frame["t"] < INSET_FIT[1] * force_s)]
    lo, hi = float(fit["p05"].min()), float(fit["p95"].max())
    span = hi - lo
    if not span > 0:
        span = max(abs(hi), 1e-12)
    return lo - 0.25 * span, hi + 0.25 * span


def _profile_panel(ax: Axes, frame: pd.DataFrame, force_s: float) -> None:
    t = frame["t"].to_numpy()
    _bands(ax, frame)
    ax.axvline(0.0, color=ONSET_COLOR, ls="--", lw=1.4)
    ax.axvline(force_s, color=RELEASE_COLOR, ls=":", lw=1.4)
    lo, hi = float(frame["p05"].min()), float(frame["p95"].max())
    extent = max(abs(lo), abs(hi), 1e-12)
    ax.set_ylim(-1.1 * extent, 1.1 * extent)
    ax.set_xlim(t[0], t[-1])
    scale, unit = length_unit(extent)
    ax.yaxis.set_major_formatter(_unit_formatter(scale))
    ax.set_ylabel(f"‖ε̂‖ − ‖ε_s‖ [{unit}]")
    ax.set_xlabel("time from the force onset [s]")

    window = frame[(frame["t"] >= INSET_WINDOW[0] * force_s) & (frame["t"] < INSET_WINDOW[1] * force_s)]
    if window.empty:
        return
    zoom_lo, zoom_hi = _zoom_limits(frame, force_s)
    # The inset sits above the static phase, its right edge at the release; x in data units,
    # y in axes fractions.
    x0, x1 = INSET_PLACE[0] * force_s, INSET_PLACE[1] * force_s
    inset = ax.inset_axes(
        (x0, 0.56, x1 - x0, 0.32), transform=blended_transform_factory(ax.transData, ax.transAxes)
    )
    _bands(inset, window)
    inset.set_xlim(float(window["t"].iloc[0]), float(window["t"].iloc[-1]))
    inset.set_ylim(zoom_lo, zoom_hi)
    zoom_scale, zoom_unit = length_unit(max(abs(zoom_lo), abs(zoom_hi)))
    inset.yaxis.set_major_formatter(_unit_formatter(zoom_scale))
    inset.yaxis.set_major_locator(MaxNLocator(4))
    inset.xaxis.set_major_locator(MaxNLocator(3))
    inset.tick_params(labelsize=8.5)
    inset.set_facecolor("white")
    inset.grid(True, color="0.92")
    ratio = (2.2 * extent) / (zoom_hi - zoom_lo)
    inset.set_title(f"static phase [{zoom_unit}], zoom ×{_ratio_text(ratio)}", fontsize=9, pad=3)
    ax.indicate_inset_zoom(inset, edgecolor="0.35", alpha=0.8)


def _ratio_text(ratio: float) -> str:
    """A zoom ratio to two significant digits: ``29``, ``1.6·10⁵``."""
    if ratio < 1000:
        return f"{ratio:.2g}"
    mantissa, exponent = f"{ratio:.1e}".split("e")
    superscript = str(int(exponent)).translate(str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹"))
    return f"{mantissa}·10{superscript}"


def profile_figure(
    profile: pd.DataFrame, controller: str, axes: list[str], force_s: float, forces_n: list[float], path: Path
) -> None:
    """The paper's Fig. 2 for one controller, a panel per force axis, both signs pooled.

    Args:
        profile: ``axis``, ``t`` [s from the onset], ``n`` and the quantiles ``p05``, ``q25``,
            ``median``, ``q75``, ``p95`` [m] of the error, for this controller.
        controller: its name, for the title.
        axes: the force axes, one panel each, in order.
        force_s: duration of the force phase [s].
        forces_n: the signed force magnitudes pooled in each panel [N].
        path: where to write the PNG.
    """
    magnitudes = ", ".join(f"{f:+g}".replace("-", "−") for f in forces_n)
    with styled():
        fig, panels = plt.subplots(1, len(axes), figsize=(4.7 * len(axes), 4.3), squeeze=False)
        for ax, axis in zip(panels[0], axes, strict=True):
            frame = profile[profile["axis"] == axis].sort_values("t")
            if frame.empty:
                _empty(ax, f"force along {axis}")
                continue
            _profile_panel(ax, frame, force_s)
            along = (
                f"box {axis} forces"
                if axis in ("vertex", "interior")
                else f"force along {axis} ({magnitudes} N)"
            )
            ax.set_title(f"{along}, n = {int(frame['n'].max())} episodes")
        handles = [
            plt.Line2D([], [], color=MEDIAN_COLOR, lw=1.6, label="median"),
            plt.Rectangle((0, 0), 1, 1, color=IQR_COLOR, label="interquartile range"),
            plt.Rectangle((0, 0), 1, 1, fc=P90_COLOR, ec="#a9c4e6", hatch="..", label="5 % – 95 %"),
            plt.Line2D([], [], color=ONSET_COLOR, ls="--", lw=1.4, label="force onset"),
            plt.Line2D([], [], color=RELEASE_COLOR, ls=":", lw=1.4, label="force release"),
        ]
        fig.suptitle(f"{controller}: error profile ‖ε̂(t)‖ − ‖ε_s(t)‖, online prediction", y=1.0)
        fig.legend(handles=handles, loc="upper center", ncol=5, bbox_to_anchor=(0.5, 0.955), frameon=False)
        fig.tight_layout(rect=(0, 0, 1, 0.9))
        save_figure(fig, path)


def _positive_range(values: list[np.ndarray]) -> tuple[float, float]:
    positive = np.concatenate([v[v > 0] for v in values]) if values else np.zeros(0)
    if positive.size == 0:
        return 1e-15, 1e-12
    return float(positive.min()), float(positive.max())


def static_distribution_figure(static: pd.DataFrame, controllers: list[str], path: Path) -> None:
    """Histograms of the static |error| [m], online and a priori, a panel per controller.

    Args:
        static: one row per kept episode: ``controller``, ``err_online``, ``err_apriori`` [m].
        controllers: the panels, in order.
        path: where to write the PNG.
    """
    magnitudes = [np.abs(static[c].to_numpy()) for c in ("err_online", "err_apriori")]
    lo, hi = _positive_range(magnitudes)
    bins = np.geomspace(lo / 1.2, hi * 1.2, 61)
    with styled():
        fig, panels = plt.subplots(1, len(controllers), figsize=(4.7 * len(controllers), 3.8), squeeze=False)
        for ax, controller in zip(panels[0], controllers, strict=True):
            rows = static[static["controller"] == controller]
            if rows.empty:
                _empty(ax, controller)
                continue
            for column, color, ls, label in (
                ("err_online", ONLINE_COLOR, "-", "online (H at q_final)"),
                ("err_apriori", APRIORI_COLOR, "--", "a priori (H at q*)"),
            ):
                values = np.abs(rows[column].to_numpy())
                zeros = int((values == 0).sum())
                median = float(np.median(values)) if len(values) else math.nan
                extra = f", {zeros} exactly 0" if zeros else ""
                ax.hist(
                    values[values > 0],
                    bins=bins,
                    histtype="step",
                    color=color,
                    ls=ls,
                    lw=1.6,
                    label=f"{label}: median {si_length(median)}{extra}",
                )
                if math.isfinite(median) and median > 0:
                    ax.axvline(median, color=color, ls=ls, lw=0.9, alpha=0.7)
            ax.set_xscale("log")
            ax.set_xlim(bins[0], bins[-1])
            log_length_axis(ax.xaxis, bins[0], bins[-1])
            ax.set_xlabel("|‖ε̂‖ − ‖ε_s‖| at the end of the force phase (log scale)")
            ax.set_ylabel("episodes per bin")
            ax.set_title(f"{controller} (n = {len(rows)})")
            ax.legend(loc="upper left", frameon=False)
            ax.set_ylim(0, ax.get_ylim()[1] * 1.3)
        fig.tight_layout()
        save_figure(fig, path)


def error_vs_deviation_figure(static: pd.DataFrame, controllers: list[str], path: Path) -> None:
    """The static |error| [m] against the simulated deviation's norm [m], a panel per controller.

    Both axes are logarithmic: each panel shows every kept episode, online and a priori, their
    medians in bins of the deviation, and the lines where the error is 10 % and 1 % of the
    deviation. An error that grows with the deviation (slope 2 for a second-order term) and
    climbs towards those lines is where the linear prediction ε̂ = H f stops describing the
    robot.

    Args:
        static: one row per kept episode: ``controller``, ``deviation`` (‖ε_s‖ [m]),
            ``err_online``, ``err_apriori`` [m].
        controllers: the panels, in order.
        path: where to write the PNG.
    """
    magnitudes = [np.abs(static[c].to_numpy()) for c in ("err_online", "err_apriori")]
    lo, hi = _positive_range([*magnitudes, 0.1 * static["deviation"].to_numpy()])
    ylim = (lo / 3, hi * 3)
    with styled():
        fig, panels = plt.subplots(
            1, len(controllers), figsize=(4.7 * len(controllers), 4.0), squeeze=False, sharey=True
        )
        for ax, controller in zip(panels[0], controllers, strict=True):
            rows = static[static["controller"] == controller]
            if rows.empty:
                _empty(ax, controller)
                continue
            dev = rows["deviation"].to_numpy()
            dev_lo, dev_hi = _positive_range([dev])
            # At least a factor of 4 across, in 11 bins (odd: a constant deviation falls in the middle one).
            widen = max(1.25, 2.0 / math.sqrt(dev_hi / dev_lo))
            edges = np.geomspace(dev_lo / widen, dev_hi * widen, 12)
            for column, color, marker in (
                ("err_online", ONLINE_COLOR, "o"),
                ("err_apriori", APRIORI_COLOR, "^"),
            ):
                err = np.abs(rows[column].to_numpy())
                ax.scatter(dev, err, s=6, marker=marker, color=color, alpha=0.25, lw=0, rasterized=True)
                which = np.digitize(dev, edges)
                centres, medians = [], []
                for b in range(1, len(edges)):
                    in_bin = err[which == b]
                    if len(in_bin) >= 3:
                        centres.append(np.sqrt(edges[b - 1] * edges[b]))
                        medians.append(np.median(in_bin))
                ax.plot(centres, medians, color=color, lw=2, marker=marker, ms=4)
            for fraction, text in ((1e-1, "10 %"), (1e-2, "1 %")):
                ax.plot(edges[[0, -1]], fraction * edges[[0, -1]], color="0.5", ls=":", lw=1)
                ax.annotate(
                    f"{text} of ‖ε_s‖",
                    (edges[0], fraction * edges[0]),
                    xytext=(3, 3),
                    textcoords="offset points",
                    fontsize=8.5,
                    color="0.4",
                )
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_ylim(*ylim)
            ax.set_xlim(edges[0], edges[-1])
            log_length_axis(ax.yaxis, *ylim)
            ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v * 1e3:g}"))
            ax.xaxis.set_minor_formatter(
                FuncFormatter(lambda v, _: f"{v * 1e3:g}" if _leading(v) in (2, 5) else "")
            )
            ax.set_xlabel("simulated deviation ‖ε_s‖ [mm] (log scale)")
            ax.set_title(f"{controller} (n = {len(rows)})")
        panels[0][0].set_ylabel("|‖ε̂‖ − ‖ε_s‖| at the end of the force phase")
        handles = [
            plt.Line2D(
                [], [], color=color, lw=2, marker=marker, ms=4, label=f"{label}: episodes and binned median"
            )
            for color, marker, label in ((ONLINE_COLOR, "o", "online"), (APRIORI_COLOR, "^", "a priori"))
        ]
        fig.legend(handles=handles, loc="upper center", ncol=2, bbox_to_anchor=(0.5, 1.0), frameon=False)
        fig.tight_layout(rect=(0, 0, 1, 0.93))
        save_figure(fig, path)


def _leading(value: float) -> int:
    """The leading digit of a positive number."""
    return int(f"{value:e}"[0])


# The statuses of a configuration, in the order they are drawn, and their colours.
STATUS_COLORS = {
    "ok": "#4c956c",
    "not_settled": "#e09f3e",
    "unstable": "#c0392b",
    "joint_limit": "#5d6d7e",
    "qp_failed": "#8e44ad",
}
# What configs.parquet measures at q*: (column, axis label, logarithmic).
CONDITIONING = (
    ("jacobian_sigma_min", "smallest singular value of J_p at q* [m/rad]", True),
    ("jacobian_sigma_min_6d", "smallest singular value of J (6-D) at q*", True),
    ("lambda_condition", "condition number of Λ at q*", True),
    ("limit_distance", "distance to the nearest joint limit at q* [rad]", False),
)


def exclusion_figure(configs: pd.DataFrame, controllers: list[str], path: Path) -> None:
    """Where each controller fails: its configurations' outcomes against how close q* is to a
    singularity (smallest singular values of the position and of the whole Jacobian, condition
    number of the apparent mass) and to the joint limits, a row per controller.

    Each panel stacks, in bins of the measure, the configurations kept (``ok``) and those
    excluded by reason; self-colliding configurations, never simulated, are left out.

    Args:
        configs: ``configs.parquet``: ``status_<controller>`` and the columns of
            :data:`CONDITIONING`.
        controllers: the rows, in order.
        path: where to write the PNG.
    """
    simulated = configs[configs["exclusion"].isna()]
    with styled():
        fig, panels = plt.subplots(
            len(controllers), len(CONDITIONING), figsize=(4.6 * len(CONDITIONING), 2.9 * len(controllers)),
            squeeze=False, sharex="col",
        )  # fmt: skip
        for row, controller in enumerate(controllers):
            status = simulated[f"status_{controller}"]
            for col, (column, label, log) in enumerate(CONDITIONING):
                ax = panels[row][col]
                values = simulated[column].to_numpy(dtype=float)
                finite = np.isfinite(values) & ((values > 0) if log else True)
                if not finite.any():
                    _empty(ax, controller)
                    continue
                lo, hi = values[finite].min(), values[finite].max()
                edges = (
                    np.geomspace(lo, hi * 1.0001, 21) if log and hi > lo else np.linspace(lo, hi + 1e-12, 21)
                )
                stacks = [values[finite & (status == name).to_numpy()] for name in STATUS_COLORS]
                ax.hist(
                    stacks,
                    bins=edges,
                    stacked=True,
                    histtype="stepfilled",  # one patch per status, not one per bar
                    color=list(STATUS_COLORS.values()),
                    label=list(STATUS_COLORS),
                )
                if log:
                    ax.set_xscale("log")
                    ax.xaxis.set_minor_formatter(NullFormatter())
                ax.yaxis.set_major_locator(MaxNLocator(integer=True))
                if row == len(controllers) - 1:
                    ax.set_xlabel(label)
                if col == 0:
                    ax.set_ylabel(f"{controller}\nconfigurations")
        handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in STATUS_COLORS.values()]
        fig.legend(
            handles, list(STATUS_COLORS), loc="upper center", ncol=4, bbox_to_anchor=(0.5, 1.0), frameon=False
        )
        fig.tight_layout(rect=(0, 0, 1, 0.96))
        save_figure(fig, path)


# One colour per controller in the linearity figure, in the scenario's order.
CONTROLLER_COLORS = ("#1f4e9c", "#d9730d", "#2e8b57", "#8e44ad", "#b03a2e", "#5d6d7e")


def linearity_figure(linearity: dict[str, Any], controllers: list[str], path: Path) -> None:
    """Relative error of the linear a-priori prediction against the exact one, against |f|.

    Args:
        linearity: ``summary.json``'s ``linearity``: ``tolerance``, ``quantile`` and per
            controller ``forces_n`` [N], ``median`` and ``p95`` (relative errors, None where no
            episode).
        controllers: the lines, in order.
        path: where to write the PNG.
    """
    tolerance = float(linearity["tolerance"])
    with styled():
        fig, ax = plt.subplots(figsize=(7.2, 4.6))
        values = [tolerance]
        forces_all: list[float] = []
        for i, controller in enumerate(controllers):
            entry = linearity["controllers"].get(controller)
            if entry is None:
                continue
            color = CONTROLLER_COLORS[i % len(CONTROLLER_COLORS)]
            forces = np.asarray(entry["forces_n"], dtype=float)
            for key, ls, marker, label in (
                ("median", "-", "o", "median"),
                ("p95", "--", "^", f"{linearity['quantile']}th percentile"),
            ):
                series = np.array([np.nan if v is None else v for v in entry[key]], dtype=float)
                shown = np.isfinite(series) & (series > 0)
                ax.plot(
                    forces[shown],
                    series[shown],
                    color=color,
                    ls=ls,
                    marker=marker,
                    ms=4,
                    lw=1.6,
                    label=f"{controller}, {label}",
                )
                values += list(series[shown])
            forces_all += list(forces)
        ax.axhline(tolerance, color="0.45", ls=":", lw=1.2)
        ax.annotate(
            f"{tolerance * 100:g} %",
            (0.01, tolerance),
            xycoords=("axes fraction", "data"),
            xytext=(0, 3),
            textcoords="offset points",
            color="0.35",
            fontsize=9,
        )
        ax.set_xscale("log")
        ax.set_yscale("log")
        if forces_all:
            lo, hi = min(forces_all), max(forces_all)
            ax.set_xlim(lo / 1.3, hi * 1.3)
        positive = [v for v in values if v > 0]
        ax.set_ylim(min(positive) / 3, max(positive) * 3)
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.set_xlabel("force |f| at the tool point [N] (log scale)")
        ax.set_ylabel("‖ε̂_linear − ε̂_exact‖ / ‖ε̂_exact‖ (log scale)")
        ax.set_title("the paper's linear a-priori prediction against the exact equilibrium")
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
        fig.tight_layout()
        save_figure(fig, path)
