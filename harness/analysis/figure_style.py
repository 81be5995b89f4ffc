"""The style every report figure shares: matplotlib's settings, the colours, lengths shown with
an SI prefix chosen for their size, log axes of lengths, and how a figure is drawn and saved."""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

STYLE: dict[str, Any] = {
    "figure.dpi": 100,
    "savefig.dpi": 110,
    "font.size": 10.5,
    "axes.titlesize": 11,
    "axes.labelsize": 10.5,
    "legend.fontsize": 9.5,
    "xtick.labelsize": 9.5,
    "ytick.labelsize": 9.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "grid.color": "0.9",
    "grid.linewidth": 0.8,
    "axes.axisbelow": True,
}

# The paper's Fig. 2 colours: solid blue median, blue IQR, light blue 5-95 %, purple onset.
MEDIAN_COLOR = "#1f4e9c"
IQR_COLOR = "#7ea6dc"
P90_COLOR = "#d3e2f4"
ONSET_COLOR = "#8e44ad"
RELEASE_COLOR = "0.45"
ONLINE_COLOR = "#1f4e9c"
APRIORI_COLOR = "#d9730d"

# (scale [m], unit), largest first.
_PREFIXES = ((1.0, "m"), (1e-3, "mm"), (1e-6, "µm"), (1e-9, "nm"), (1e-12, "pm"), (1e-15, "fm"))
# Fractions of the force phase: the inset shows its last quarter, its height fitted to the
# bands over the last tenth, where the error has settled; it is drawn above 35-98 % of it.
INSET_WINDOW = (0.75, 1.0)
INSET_FIT = (0.9, 1.0)
INSET_PLACE = (0.35, 0.98)


def length_unit(magnitude_m: float) -> tuple[float, str]:
    """The SI-prefixed unit (scale [m], name) in which ``magnitude_m`` [m] reads 1 to 999."""
    for scale, unit in _PREFIXES:
        if magnitude_m >= scale:
            return scale, unit
    return _PREFIXES[-1]


def si_length(value_m: float, digits: int = 3, trailing_zeros: bool = False) -> str:
    """A length [m] with ``digits`` significant digits and an SI prefix: ``-6.3 µm``, ``583 µm``.

    With ``trailing_zeros`` every digit is written (``3.80 mm``, for tables). NaN reads as an
    em dash and zero as ``0``.
    """
    if not math.isfinite(value_m):
        return "—"
    rounded = float(f"{value_m:.{digits}g}")
    if rounded == 0:
        return "0"
    scale, unit = length_unit(abs(rounded))
    number = (
        f"{rounded / scale:#.{digits}g}".rstrip(".") if trailing_zeros else f"{rounded / scale:.{digits}g}"
    )
    return f"{number} {unit}".replace("-", "−")


@contextmanager
def styled() -> Iterator[None]:
    """Draw the figures inside it in the reports' style."""
    with plt.style.context(STYLE):
        yield


def save_figure(fig: Figure, path: Path) -> None:
    """Write ``fig`` to ``path`` (its folder made if missing) and close it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


def log_length_axis(axis, lo_m: float, hi_m: float) -> None:
    """A log axis of lengths [m] labelled with SI prefixes: every decade, or every third
    (1 pm, 1 nm, 1 µm...) when the range spans more than four."""
    decades = math.log10(hi_m / lo_m)
    base = 1000.0 if decades > 4 else 10.0
    axis.set_major_locator(LogLocator(base=base, numticks=40))
    axis.set_major_formatter(FuncFormatter(lambda v, _: si_length(v)))
    axis.set_minor_locator(LogLocator(base=10.0, subs=(1.0,) if base > 10 else "auto", numticks=40))
    axis.set_minor_formatter(NullFormatter())
