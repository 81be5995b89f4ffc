"""The steps grouped as Table I groups them: into configurations, world axes and nominal forces."""

from __future__ import annotations

import numpy as np

from harness.recording.config import RecordingSpec
from harness.scenario.model import AXES

AXIS_COS = float(np.cos(np.radians(10.0)))  # a force within 10° of a world axis is along it
VECTOR = "vector"  # the axis of a step whose force is along no world axis


def configurations(spec: RecordingSpec, q_rest: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each step's configuration id and commanded configuration: the nearest commanded one
    within ``config_tol_rad`` of its rest, else a group of rests within it of each other."""
    tol = spec.segmentation.config_tol_rad
    centres = [np.asarray(q) for q in spec.configurations or ()]
    commanded = len(centres)
    ids = np.zeros(len(q_rest), dtype=np.int64)
    q_star = q_rest.copy()
    for k, q in enumerate(q_rest):
        if not np.isfinite(q).all():
            ids[k] = -1
            continue
        gaps = [float(np.abs(q - c).max()) for c in centres]
        best = int(np.argmin(gaps)) if gaps else -1
        if best >= 0 and gaps[best] <= tol:
            ids[k] = best
            if best < commanded:
                q_star[k] = centres[best]
        else:
            ids[k] = len(centres)
            centres.append(q)
    return ids, q_star


def world_axes(force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each step's world axis (``x``, ``y``, ``z``, or ``vector``) and its force's signed
    component along it (its norm for ``vector``) [N], for forces [N] (n, 3)."""
    norm = np.linalg.norm(force, axis=1)
    axis = np.full(len(force), VECTOR, dtype=object)
    force_n = norm.copy()
    with np.errstate(invalid="ignore", divide="ignore"):
        along = np.abs(force) / norm[:, None]
    for k in range(len(force)):
        if np.isfinite(along[k]).all() and along[k].max() >= AXIS_COS:
            i = int(np.argmax(along[k]))
            axis[k], force_n[k] = AXES[i], force[k, i]
    return axis, force_n


def nominal_forces(spec: RecordingSpec, force_n: np.ndarray) -> np.ndarray:
    """Each step's nominal magnitude: the nearest of ``steps.magnitudes_n`` within 20 % of it,
    else the measured one rounded to 1 N."""
    out = np.round(force_n)
    if spec.magnitudes_n is None:
        return out
    nominal = np.asarray(spec.magnitudes_n)
    for k, f in enumerate(force_n):
        if not np.isfinite(f):
            continue
        best = nominal[np.argmin(np.abs(nominal - f))]
        if abs(best - f) <= 0.2 * abs(best):
            out[k] = best
    return out
