"""How still an episode is over its settle window: the spread of the tool's positions and their
least-squares drift with its standard error, the measures of the settling check of
:func:`harness.simulation.lockstep.run_lockstep`."""

from __future__ import annotations

import numpy as np


def window_spread(window_p: np.ndarray) -> np.ndarray:
    """Largest displacement between two instants of each window: the norm of the per-axis
    range of positions (k, window, 3) [m] -> (k,)."""
    return np.linalg.norm(window_p.max(axis=1) - window_p.min(axis=1), axis=1)


def window_drift(window_p: np.ndarray, age: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The least-squares drift of positions over a window and its standard error [m], (k,) each.

    Args:
        window_p: positions over the window, by ring slot [m], (k, w, 3).
        age: steps since each slot was written, (w,) (0: the newest).

    Per axis, the slope b of p = a + b t fitted over the window, times its span (w − 1 steps),
    and the standard error of that product from the fit's residuals (w − 2 degrees of
    freedom); both reported as norms over the axes.
    """
    t = -age.astype(float)
    t -= t.mean()
    sxx = t @ t
    mean = window_p.mean(axis=1, keepdims=True)
    slope = np.einsum("kwa,w->ka", window_p - mean, t) / sxx
    residual = window_p - mean - slope[:, None, :] * t[None, :, None]
    dof = max(1, window_p.shape[1] - 2)
    se = np.sqrt((residual**2).sum(axis=1) / dof / sxx)
    span = window_p.shape[1] - 1
    return np.linalg.norm(slope, axis=1) * span, np.linalg.norm(se, axis=1) * span
