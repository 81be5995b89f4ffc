"""Pictures of deviation polytopes (eq. 19), in the report's style.

- :func:`polytope_grid_figure`: a grid of 3-D polytopes, axes in metres, each panel titled and
  annotated with its volume and largest deviation (the paper's Fig. 1, ``deviation-polytope
  --plot``, the report's predicted polytope with the simulated deviations in it);
- :func:`signed_distance_figure`: the distribution of the simulated deviations' signed
  distances to their polytopes, a priori and online, one panel per controller, in mm on a log
  axis (outside and inside drawn apart).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from harness.analysis import figures
from harness.prediction.polytopes import Zonotopes

POLYTOPE_COLOR = "#3b6fc4"  # the paper's Fig. 1 blue
VERTEX_COLOR = "#1f4e9c"
MAX_COLOR = "#c0392b"
SIM_VERTEX_COLOR = "#d9730d"
SIM_INTERIOR_COLOR = "#2e8b57"


@dataclass(frozen=True)
class Panel:
    """One 3-D panel: a polytope and what to write and draw with it.

    Attributes:
        polytopes: the batch holding it.
        index: its position in the batch.
        title: the panel's title.
        points: deviations to draw in it [m], (p, 3), e.g. simulated ones.
        point_labels: a label per point group, with the slice of ``points`` it covers.
    """

    polytopes: Zonotopes
    index: int
    title: str
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    point_labels: tuple[tuple[str, slice], ...] = ()


def _equal_box(ax, corners: np.ndarray) -> None:
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-300)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))


def _metres(ax) -> None:
    for axis, name in ((ax.xaxis, "x"), (ax.yaxis, "y"), (ax.zaxis, "z")):
        axis.set_major_locator(MaxNLocator(5))
        axis.get_major_formatter().set_useOffset(False)
        axis.set_label_text(f"{name} [m]")
    ax.ticklabel_format(style="sci", scilimits=(-2, 3))


def draw_panel(ax, panel: Panel) -> None:
    """Draw one polytope (faces, vertices, the largest deviation) and its points into a 3-D axes."""
    P, i = panel.polytopes, panel.index
    facets = P.facets(i)
    if facets:
        ax.add_collection3d(
            Poly3DCollection(facets, facecolor=POLYTOPE_COLOR, edgecolor=VERTEX_COLOR, alpha=0.28, lw=0.8)
        )
    vertices = P.vertices(i)
    ax.scatter(*vertices.T, color=VERTEX_COLOR, s=9, depthshade=False)
    norm, vertex, _ = P.max_deviation()
    ax.plot(*np.stack([np.zeros(3), vertex[i]]).T, color=MAX_COLOR, lw=1.6)
    ax.scatter(*vertex[i], color=MAX_COLOR, s=22, depthshade=False, label="largest deviation")
    colors = (SIM_VERTEX_COLOR, SIM_INTERIOR_COLOR, "0.3")
    for (label, where), color in zip(panel.point_labels, colors, strict=False):
        pts = panel.points[where]
        if len(pts):
            ax.scatter(*pts.T, color=color, s=14, marker="x", depthshade=False, label=label)
    corners = np.vstack([vertices, panel.points, np.zeros((1, 3))])
    _equal_box(ax, corners)
    _metres(ax)
    ax.set_title(panel.title, pad=2)
    ax.text2D(
        0.02,
        0.98,
        f"volume {P.volume[i]:.3g} m³\nmax ‖ε̂‖ {figures.si_length(float(norm[i]))}",
        transform=ax.transAxes,
        va="top",
        fontsize=9,
    )
    if panel.point_labels:
        ax.legend(loc="upper right", fontsize=7.5, frameon=False, bbox_to_anchor=(1.0, 1.02))


def polytope_grid_figure(
    panels: Sequence[Sequence[Panel]], path: Path, suptitle: str | None = None, panel_size: float = 4.2
) -> None:
    """A grid of 3-D polytope panels (rows × columns), written to ``path`` (PNG)."""
    rows, cols = len(panels), max(len(r) for r in panels)
    with figures.styled():
        fig = plt.figure(figsize=(panel_size * cols, panel_size * rows + (0.4 if suptitle else 0)))
        for r, row in enumerate(panels):
            for c, panel in enumerate(row):
                ax = fig.add_subplot(rows, cols, r * cols + c + 1, projection="3d")
                draw_panel(ax, panel)
        if suptitle:
            fig.suptitle(suptitle)
        fig.tight_layout()
        figures.save_figure(fig, path)


def signed_distance_figure(distances: dict[str, dict[str, np.ndarray]], tol_m: float, path: Path) -> None:
    """Histograms of signed distances [m] in mm on a log axis, one panel per controller.

    Args:
        distances: controller -> {"apriori": values, "online": values} [m].
        tol_m: the inside tolerance [m], drawn as a line.
        path: the PNG to write.
    """
    controllers = list(distances)
    with figures.styled():
        fig, axes = plt.subplots(1, max(1, len(controllers)), figsize=(4.6 * max(1, len(controllers)), 3.6))
        axes = np.atleast_1d(axes)
        every = np.concatenate([np.abs(v) for d in distances.values() for v in d.values()] or [np.ones(1)])
        every = every[np.isfinite(every) & (every > 0)]
        lo = float(every.min()) if len(every) else 1e-12
        hi = float(every.max()) if len(every) else 1e-3
        lo, hi = min(lo, tol_m) * 0.7, max(hi, tol_m) * 1.4
        bins = np.geomspace(lo * 1e3, hi * 1e3, 50)
        for ax, controller in zip(axes, controllers, strict=False):
            for kind, color in (("apriori", figures.APRIORI_COLOR), ("online", figures.ONLINE_COLOR)):
                values = distances[controller].get(kind, np.zeros(0))
                values = values[np.isfinite(values)]
                outside = values[values > tol_m] * 1e3
                inside = -values[values <= 0] * 1e3
                inside = inside[inside > 0]
                share = (values <= tol_m).mean() if len(values) else math.nan
                ax.hist(
                    outside, bins=bins, color=color, alpha=0.75, label=f"{kind} outside ({1 - share:.1%})"
                )
                ax.hist(
                    inside,
                    bins=bins,
                    histtype="step",
                    color=color,
                    lw=1.3,
                    ls="--",
                    label=f"{kind} inside, depth ({share:.1%})",
                )
            ax.axvline(tol_m * 1e3, color="0.3", lw=0.8, ls=":")
            ax.set_xscale("log")
            ax.set_xlabel("|signed distance| [mm]")
            ax.set_ylabel("deviations")
            ax.set_title(controller)
            ax.legend(fontsize=8, frameon=False)
        fig.tight_layout()
        figures.save_figure(fig, path)
